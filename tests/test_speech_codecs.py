"""Speech codecs through PyAV: G.723.1 with silence detection (SID + untransmitted frames)
and Opus with dropped pauses; both must decode to the original duration."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.errors import SpeechCodecError
from mpeg4fa.packet import Packet
from mpeg4fa.speech.audio import save_wav
from mpeg4fa.speech.codecs import (
    decode_speech,
    encode_speech,
    encode_speech_file,
    make_sid,
    opus_preskip,
    sid_gain_for_level,
)
from mpeg4fa.speech.silence import detect_voice, speech_like_signal
from mpeg4fa.speech.track import (
    G723_UNTRANSMITTED,
    SpeechTrack,
    g723_frame_size,
    g723_slot_stream,
    split_g723,
)


def talk(seconds: float = 3.0, rate: int = 16000, pause: tuple[float, float] = (1.2, 1.9)
         ) -> np.ndarray:
    """A voiced, speech-like signal with one digital-silence pause."""
    return speech_like_signal(seconds, rate, (pause,))


def test_silence_detector_marks_the_pause():
    x = talk(rate=8000)
    voiced = detect_voice(x, 8000, 30)
    assert len(voiced) == 100
    # 1.2 s .. 1.9 s is frames 40..63; hangover keeps a few frames after 40 and before 63.
    assert voiced[:38].all() and voiced[66:].all()
    assert not voiced[48:60].any()


def test_g723_with_silence_sends_sid_then_nothing():
    track = encode_speech(talk(), 16000, "g723_1")
    assert track.sample_rate == 8000 and track.frame_ms == 30 and track.num_slots == 100
    kinds = {f.index: g723_frame_size(f.data[0]) for f in track.frames}
    assert all(len(f.data) == kinds[f.index] for f in track.frames)
    sids = [i for i, n in kinds.items() if n == 4]
    assert sids, "the pause must start with a SID frame"
    missing = set(range(100)) - set(kinds)
    assert len(missing) >= 10
    assert min(missing) > sids[0]
    # Bit rate falls below the 6.4 kbit/s of continuous 24-byte frames.
    assert track.payload_bitrate() < 6400 * 0.9
    y = decode_speech(track)
    assert len(y) == track.num_samples == 24000
    speech_rms = np.sqrt(np.mean(y[:8000] ** 2))
    pause_rms = np.sqrt(np.mean(y[int(1.4 * 8000):int(1.8 * 8000)] ** 2))
    assert speech_rms > 0.03 and pause_rms < 0.1 * speech_rms


def test_g723_without_silence_detection_is_continuous_6k4():
    track = encode_speech(talk(), 16000, "g723_1", silence=False)
    assert [f.index for f in track.frames] == list(range(100))
    assert {len(f.data) for f in track.frames} == {24}
    assert track.payload_bitrate() == pytest.approx(6400.0)


def test_slot_stream_fills_gaps_with_untransmitted_frames():
    track = SpeechTrack("g723_1", 8000, 30, 240 * 4, 6300,
                        [Packet(0, bytes(24)), Packet(2, make_sid(bytes(24), 5))])
    slots = g723_slot_stream(track)
    assert slots[1] == slots[3] == G723_UNTRANSMITTED and len(slots[2]) == 4
    assert split_g723(b"".join(slots)) == slots


def test_sid_frame_layout():
    active = bytes([0b1010_1100, 0x12, 0x34, 0x56]) + bytes(20)
    sid = make_sid(active, 37)
    word = int.from_bytes(sid, "little")
    assert word & 3 == 2
    assert (word >> 2) & 0xFFFFFF == (int.from_bytes(active[:4], "little") >> 2) & 0xFFFFFF
    assert word >> 26 == 37
    with pytest.raises(SpeechCodecError):
        make_sid(active, 64)
    # Louder targets need larger gain indices.
    assert sid_gain_for_level(-60.0) < sid_gain_for_level(-40.0)


def test_opus_drops_pauses_and_keeps_duration():
    x = talk()
    full = encode_speech(x, 16000, "opus", silence=False)
    dtx = encode_speech(x, 16000, "opus")
    assert full.frame_ms == 40 and opus_preskip(full.config) == 312
    assert len(dtx.frames) < len(full.frames) - 8  # the 0.7 s pause is 17 frames
    assert dtx.payload_bitrate() < full.payload_bitrate()
    assert 4000 < full.payload_bitrate() < 8000
    for track in (full, dtx):
        y = decode_speech(track)
        assert len(y) == len(x) // 2
    y = decode_speech(dtx)
    assert np.sqrt(np.mean(y[int(1.4 * 8000):int(1.8 * 8000)] ** 2)) < 1e-3
    assert np.sqrt(np.mean(y[:8000] ** 2)) > 0.03


def test_opus_frame_duration_and_bitrate():
    track = encode_speech(talk(), 16000, "opus", bitrate=8000, frame_ms=60, silence=False)
    assert track.frame_ms == 60 and track.bitrate == 8000
    assert len(decode_speech(track)) == 24000
    with pytest.raises(SpeechCodecError):
        encode_speech(talk(), 16000, "opus", frame_ms=25)


def test_encode_any_audio_file(tmp_path):
    path = tmp_path / "talk.wav"
    save_wav(path, talk(rate=22050), 22050)
    track = encode_speech_file(path, "g723_1")
    assert track.num_samples == 24000


def test_bad_codec_and_bad_frames():
    with pytest.raises(SpeechCodecError):
        encode_speech(talk(), 16000, "amr")
    with pytest.raises(SpeechCodecError):
        encode_speech(talk(), 16000, "g723_1", bitrate=5300)
    with pytest.raises(SpeechCodecError):
        split_g723(bytes(10))
    bad = SpeechTrack("g723_1", 8000, 30, 480, 6300, [Packet(0, bytes(20))])
    with pytest.raises(SpeechCodecError, match="slot 0"):
        decode_speech(bad)
    beyond = SpeechTrack("g723_1", 8000, 30, 480, 6300, [Packet(5, bytes(24))])
    with pytest.raises(SpeechCodecError, match="beyond"):
        decode_speech(beyond)


def test_real_synthetic_speech_from_espeak(tmp_path):
    """espeak-ng speech with a 900 ms break: the break becomes SID + untransmitted slots."""
    import subprocess

    path = tmp_path / "espeak.wav"
    subprocess.run(["espeak-ng", "-m", "-w", str(path),
                    '<speak>The synthetic head talks. <break time="900ms"/> Then it stops.'
                    "</speak>"], check=True, capture_output=True)
    track = encode_speech_file(path, "g723_1")
    sizes = [len(f.data) for f in track.frames]
    assert 4 in sizes and track.num_slots - len(track.frames) >= 15
    assert track.payload_bitrate() < 6000
    assert len(decode_speech(track)) == track.num_samples
    opus = encode_speech_file(path, "opus")
    assert len(opus.frames) < opus.num_slots - 10
    assert len(decode_speech(opus)) == opus.num_samples
