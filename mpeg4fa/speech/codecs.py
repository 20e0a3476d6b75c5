"""Speech codecs through PyAV/FFmpeg: G.723.1 (6.3 kbit/s, with silence detection → SID and
untransmitted frames) and Opus (libopus, VBR, pauses dropped as timestamp gaps).

A coded talk is a :class:`SpeechTrack`: codec frames on a fixed slot grid (30 ms for G.723.1,
``frame_ms`` for Opus). Frame ``k`` of the grid starts at ``k * frame_ms`` milliseconds; a slot
with no :class:`Packet` was not transmitted. For G.723.1 this is the "untransmitted"
frame type (bits 11), which a container may either drop (VRT does) or store as the 1-byte
frame ``0x03`` (ASF does, so that FFmpeg's decoder produces comfort noise for the slot and
the decoded duration stays right); for Opus it is a gap that the decoder fills with silence.

Facts used (``shared/spec/asf-and-speech-facts.md``): FFmpeg's G.723.1 encoder only writes
24-byte 6.3 kbit/s frames and has no VAD (§2.6); its decoder takes 24/20/4/1-byte frames,
the frame type being the 2 least significant bits of the first byte (§5); a SID frame is the
2 type bits ``10``, the three 8-bit LSP VQ indices and a 6-bit gain index, read LSB-first.
"""

from __future__ import annotations

from functools import lru_cache
from math import gcd
from pathlib import Path

import av
import numpy as np
from scipy.signal import resample_poly

from mpeg4fa.errors import SpeechCodecError
from mpeg4fa.packet import Packet
from mpeg4fa.speech.audio import load_audio
from mpeg4fa.speech.silence import detect_voice, frame_levels
from mpeg4fa.speech.track import (
    G723_FRAME,
    G723_RATE,
    G723_UNTRANSMITTED,
    SPEECH_CODECS,
    SpeechTrack,
    g723_frame_size,
    g723_slot_stream,
)

__all__ = ["OPUS_BITRATES", "OPUS_DECODE_RATE", "OPUS_DEFAULT_FRAME_MS", "OPUS_FRAME_MS",
           "OPUS_RATE", "SID_GAIN_STEP", "codec_sample_rate", "decode_speech", "default_bitrate",
           "encode_speech", "encode_speech_file", "make_sid", "opus_preskip", "sid_gain_for_level"]

#: Opus works at 48 kHz internally; the native FFmpeg decoder always outputs 48 kHz.
OPUS_RATE = 8000
OPUS_DECODE_RATE = 48000
#: Frame durations libopus accepts that make sense for speech (ms).
OPUS_FRAME_MS = (20, 40, 60)
#: Our default: 40 ms frames halve the per-frame container cost of 20 ms frames at a
#: negligible rate cost (facts §2.5: CBR 6000 → 6.08 instead of 6.04 kbit/s).
OPUS_DEFAULT_FRAME_MS = 40

#: A new SID frame is sent when the comfort-noise gain index moves this far from the last
#: one sent (our choice: Annex A's SID update rule is not available).
SID_GAIN_STEP = 3


def _s16(samples: np.ndarray) -> np.ndarray:
    return np.round(np.clip(samples, -1.0, 1.0) * 32767.0).astype(np.int16)


def _encoder(name: str, rate: int, bitrate: int, options: dict[str, str]) -> av.CodecContext:
    ctx = av.CodecContext.create(name, "w")
    ctx.sample_rate = rate
    ctx.layout = "mono"
    ctx.format = "s16"
    ctx.bit_rate = bitrate
    ctx.options = options
    try:
        ctx.open()
    except av.error.FFmpegError as exc:
        raise SpeechCodecError(f"cannot open the {name} encoder at {bitrate} bit/s: {exc}") \
            from None
    return ctx


def _encode_all(ctx: av.CodecContext, pcm: np.ndarray) -> list[av.Packet]:
    """Feed ``pcm`` (s16, a multiple of the frame size) frame by frame; flush."""
    size = ctx.frame_size
    packets: list[av.Packet] = []
    for start in range(0, len(pcm), size):
        frame = av.AudioFrame.from_ndarray(pcm[start:start + size].reshape(1, -1),
                                           format="s16", layout="mono")
        frame.sample_rate = ctx.sample_rate
        frame.pts = start
        packets.extend(ctx.encode(frame))
    packets.extend(ctx.encode(None))
    return packets


# -- G.723.1 ------------------------------------------------------------------------------

def make_sid(active_frame: bytes, gain_index: int) -> bytes:
    """A 4-byte SID frame with the LSP indices of ``active_frame`` and ``gain_index`` (0..63).

    Bit layout, LSB first (§5): 2 type bits (``10``), LSP band 2, 1, 0 (8 bits each, the
    same bits 2..25 as in an active frame), 6-bit gain index.
    """
    if not 0 <= gain_index <= 63:
        raise SpeechCodecError(f"SID gain index {gain_index} outside 0..63")
    word = int.from_bytes(active_frame[:4], "little")
    lsp = (word >> 2) & 0xFFFFFF
    return (2 | (lsp << 2) | (gain_index << 26)).to_bytes(4, "little")


@lru_cache(maxsize=1)
def _sid_gain_levels() -> np.ndarray:
    """Steady comfort-noise level (dBFS) FFmpeg's decoder makes for each SID gain index.

    Measured once: a SID frame followed by 30 untransmitted frames, level of the last 10
    (the decoder ramps the noise up over the first frames).
    """
    levels = np.empty(64)
    lsp_frame = bytes(4)
    for gain in range(64):
        ctx = _g723_decoder()
        out = []
        for data in [make_sid(lsp_frame, gain)] + [G723_UNTRANSMITTED] * 30:
            out.extend(f.to_ndarray().reshape(-1) for f in ctx.decode(av.Packet(data)))
        tail = np.concatenate(out)[-10 * G723_FRAME:].astype(np.float64) / 32768.0
        levels[gain] = 20.0 * np.log10(max(float(np.sqrt(np.mean(tail ** 2))), 1e-7))
    return levels


def sid_gain_for_level(level_db: float) -> int:
    """The SID gain index whose comfort noise is closest to ``level_db`` (dBFS)."""
    return int(np.argmin(np.abs(_sid_gain_levels() - level_db)))


def _encode_g723(x: np.ndarray, bitrate: int, silence: bool) -> SpeechTrack:
    if bitrate != 6300:
        raise SpeechCodecError(f"G.723.1: FFmpeg's encoder only writes 6300 bit/s, not "
                               f"{bitrate}")
    n_slots = max(1, -(-len(x) // G723_FRAME))
    pcm = np.zeros(n_slots * G723_FRAME, dtype=np.int16)
    pcm[:len(x)] = _s16(x)
    ctx = _encoder("g723_1", G723_RATE, bitrate, {})
    active: dict[int, bytes] = {}
    for packet in _encode_all(ctx, pcm):
        index = int(packet.pts) // G723_FRAME
        if 0 <= index < n_slots:
            active[index] = bytes(packet)
    if len(active) != n_slots:
        raise SpeechCodecError(f"G.723.1 encoder returned {len(active)} of {n_slots} frames")
    voiced = detect_voice(x, G723_RATE, 30) if silence else np.ones(n_slots, dtype=bool)
    levels = frame_levels(x, G723_FRAME)
    frames: list[Packet] = []
    last_gain: int | None = None
    for k in range(n_slots):
        if voiced[k]:
            frames.append(Packet(k, active[k]))
            last_gain = None
            continue
        gain = sid_gain_for_level(float(levels[k]))
        if last_gain is None or abs(gain - last_gain) >= SID_GAIN_STEP:
            frames.append(Packet(k, make_sid(active[k], gain)))
            last_gain = gain
    return SpeechTrack("g723_1", G723_RATE, 30, len(x), bitrate, frames)


def _g723_decoder() -> av.CodecContext:
    ctx = av.CodecContext.create("g723_1", "r")
    ctx.sample_rate = G723_RATE
    ctx.layout = "mono"
    return ctx


def _decode_g723(track: SpeechTrack) -> np.ndarray:
    ctx = _g723_decoder()
    out = np.zeros(track.num_slots * G723_FRAME, dtype=np.float32)
    for k, data in enumerate(g723_slot_stream(track)):
        if len(data) != g723_frame_size(data[0]):
            raise SpeechCodecError(f"G.723.1 frame at slot {k} is {len(data)} bytes, its "
                                   f"type says {g723_frame_size(data[0])}")
        try:
            pcm = [f.to_ndarray().reshape(-1) for f in ctx.decode(av.Packet(data))]
        except av.error.FFmpegError as exc:
            raise SpeechCodecError(f"G.723.1 frame at slot {k}: {exc}") from None
        if pcm:
            chunk = np.concatenate(pcm)[:G723_FRAME].astype(np.float32) / 32768.0
            out[k * G723_FRAME:k * G723_FRAME + len(chunk)] = chunk
    return out[:track.num_samples]


# -- Opus ---------------------------------------------------------------------------------

#: The bit rates libopus accepts (bit/s; RFC 6716 §2.1.1 names 6..510 kbit/s as the useful
#: range, the library takes 500..512000).
OPUS_BITRATES = (500, 512000)


def _encode_opus(x: np.ndarray, rate: int, bitrate: int, silence: bool,
                 frame_ms: int) -> SpeechTrack:
    if frame_ms not in OPUS_FRAME_MS:
        raise SpeechCodecError(f"Opus frame duration {frame_ms} ms not in {OPUS_FRAME_MS}")
    if not OPUS_BITRATES[0] <= bitrate <= OPUS_BITRATES[1]:
        raise SpeechCodecError(f"Opus bit rate {bitrate} bit/s outside what libopus encodes "
                               f"({OPUS_BITRATES[0]}..{OPUS_BITRATES[1]})")
    size = rate * frame_ms // 1000
    n_slots = max(1, -(-len(x) // size))
    # One more frame of input so that the encoder's look-ahead (pre-skip) is flushed out.
    pcm = np.zeros((n_slots + 1) * size, dtype=np.int16)
    pcm[:len(x)] = _s16(x)
    ctx = _encoder("libopus", rate, bitrate, {"application": "voip", "vbr": "on",
                                              "frame_duration": str(frame_ms)})
    config = bytes(ctx.extradata or b"")
    packets = _encode_all(ctx, pcm)
    voiced = detect_voice(x, rate, frame_ms) if silence else np.ones(n_slots, dtype=bool)
    frames: list[Packet] = []
    for packet in packets:
        # Packet pts are shifted back by the pre-skip: packet k starts at k*size - pre-skip.
        index = -(-int(packet.pts) // size) if packet.pts is not None else len(frames)
        if not 0 <= index <= n_slots:
            continue
        # A packet also carries the start of the next slot (look-ahead): keep it if either
        # slot holds speech.
        near = voiced[max(0, index - 1):min(n_slots, index + 1)]
        if near.any():
            frames.append(Packet(index, bytes(packet)))
    return SpeechTrack("opus", rate, frame_ms, len(x), bitrate, frames, config)


def opus_preskip(config: bytes) -> int:
    """Pre-skip in 48 kHz samples from an ``OpusHead`` (RFC 7845 §5.1), 0 if absent."""
    if len(config) >= 12 and config[:8] == b"OpusHead":
        return int.from_bytes(config[10:12], "little")
    return 0


def _decode_opus(track: SpeechTrack) -> np.ndarray:
    ctx = av.CodecContext.create("opus", "r")
    ctx.sample_rate = OPUS_DECODE_RATE
    ctx.layout = "mono"
    per = OPUS_DECODE_RATE * track.frame_ms // 1000
    out = np.zeros((track.num_slots + 2) * per, dtype=np.float32)
    for frame in track.frames:
        if frame.index > track.num_slots:
            raise SpeechCodecError(f"Opus frame at slot {frame.index} beyond the "
                                   f"{track.num_slots} slots of the track")
        try:
            pcm = [f.to_ndarray().reshape(-1) for f in ctx.decode(av.Packet(frame.data))]
        except av.error.FFmpegError as exc:
            raise SpeechCodecError(f"Opus frame at slot {frame.index}: {exc}") from None
        if pcm:
            chunk = np.concatenate(pcm)[:per]
            out[frame.index * per:frame.index * per + len(chunk)] = chunk
    skip = opus_preskip(track.config)
    ratio = OPUS_DECODE_RATE // track.sample_rate
    y = resample_poly(out[skip:], 1, ratio).astype(np.float32)
    return _fit(y, track.num_samples)


def _fit(y: np.ndarray, n: int) -> np.ndarray:
    if len(y) >= n:
        return y[:n]
    return np.concatenate([y, np.zeros(n - len(y), dtype=np.float32)])


# -- public -------------------------------------------------------------------------------

def codec_sample_rate(codec: str) -> int:
    """The rate (Hz) audio is resampled to before ``codec`` encodes it."""
    if codec == "g723_1":
        return G723_RATE
    if codec == "opus":
        return OPUS_RATE
    raise SpeechCodecError(f"unknown speech codec {codec!r}; use one of {SPEECH_CODECS}")


def default_bitrate(codec: str) -> int:
    """Nominal bit rate (bit/s) used when none is given: G.723.1 6300, Opus 6000 VBR."""
    codec_sample_rate(codec)
    return 6300 if codec == "g723_1" else 6000


def encode_speech(samples: np.ndarray, sample_rate: int, codec: str = "g723_1", *,
                  bitrate: int | None = None, silence: bool = True,
                  frame_ms: int = OPUS_DEFAULT_FRAME_MS) -> SpeechTrack:
    """Encode mono float samples (full scale 1.0) at ``sample_rate`` Hz with ``codec``.

    The audio is resampled to the codec's rate. ``silence`` turns on silence detection:
    G.723.1 pauses become one SID frame (re-sent when the noise level changes) followed by
    untransmitted slots; Opus frames in pauses are dropped. ``frame_ms`` is Opus's frame
    duration, 20, 40 (default) or 60 ms (G.723.1 is always 30 ms).
    """
    rate = codec_sample_rate(codec)
    bitrate = default_bitrate(codec) if bitrate is None else int(bitrate)
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if sample_rate != rate:
        g = gcd(int(sample_rate), rate)
        x = resample_poly(x, rate // g, int(sample_rate) // g)
    if codec == "g723_1":
        return _encode_g723(x, bitrate, silence)
    return _encode_opus(x, rate, bitrate, silence, frame_ms)


def encode_speech_file(path: str | Path, codec: str = "g723_1", **kwargs) -> SpeechTrack:
    """Encode the first audio stream of any file PyAV opens (resampled to the codec's rate)."""
    rate = codec_sample_rate(codec)
    return encode_speech(load_audio(path, sample_rate=rate), rate, codec, **kwargs)


def decode_speech(track: SpeechTrack) -> np.ndarray:
    """Decode ``track`` to float32 mono samples at ``track.sample_rate``, exactly
    ``track.num_samples`` long (untransmitted slots become comfort noise or silence)."""
    if track.codec == "g723_1":
        return _decode_g723(track)
    if track.codec == "opus":
        return _decode_opus(track)
    raise SpeechCodecError(f"unknown speech codec {track.codec!r}")
