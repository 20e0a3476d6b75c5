"""The main job end to end on a 3-second clip: lip sync → FAP stream → VRT, ASF, MP4."""

from __future__ import annotations

import json
import subprocess

import av
import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.container.files import read_talk
from mpeg4fa.container.mp4.fba import FBA_HANDLER
from mpeg4fa.container.mp4.file import parse_mp4
from mpeg4fa.container.payloads import fap_sequence, fap_stream_bytes
from mpeg4fa.errors import TalkError
from mpeg4fa.fap.codecs import decode_any
from mpeg4fa.fap.fba.rate_control import hold_skipped, shown
from mpeg4fa.fap.tables import QP
from mpeg4fa.pipeline import demo_speech, paper_faps, talk
from mpeg4fa.speech.audio import load_audio, save_wav

SECONDS = 3.0


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    speech, _ = demo_speech()
    samples = load_audio(speech, 16000)[: int(SECONDS * 16000)]
    path = tmp_path_factory.mktemp("talk") / "clip.wav"
    save_wav(path, samples, 16000)
    return path


@pytest.fixture(scope="module")
def result(clip):
    out = clip.parent
    return talk(clip, [out / "t.vrt", out / "t.asf", out / "t.mp4"],
                text="Hello. I am a synthetic head", size=96)


def test_fap_stream_has_the_papers_nine_faps(result):
    seq = result.sequence
    assert len(seq) == round(SECONDS * 30)
    assert seq.faps_used() == [1, 19, 20, 21, 22, 48, 49, 50]
    visemes = set(seq.viseme[:, 0].tolist())
    assert len(visemes) >= 4  # the mouth moves through several visemes
    assert 0 in visemes  # and rests in the leading silence


def test_containers_carry_the_talk_bit_exactly(result, clip):
    for name in ("t.vrt", "t.asf"):
        carried = read_talk(clip.parent / name)
        assert [u.data for u in carried.faps.units] == [u.data for u in result.container.faps.units]
        assert carried.speech.frames == result.container.speech.frames
        assert carried.head.model == result.container.head.model
    # the rate-controlled encoder (the default) skips frames where nothing moves beyond
    # its budget and leaves out FAPs that hold: compare what the face shows, frame by frame
    assert_within_budget(fap_sequence(result.container.faps), result.sequence)


def assert_within_budget(decoded, seq):
    """What the face shows from ``decoded`` (skipped frames held) is ``seq`` within the rate
    control's budget: selects exact, blend within 1, low-level FAPs within one QP step."""
    face = shown(hold_skipped(decoded, seq.frame_numbers))
    # FAP 1 is shown wherever it is sent; a low-level FAP never sent shows 0 (neutral)
    assert np.all(face.mask[:, :2] | ~seq.mask[:, :2])
    assert np.array_equal(face.viseme[:, :2], seq.viseme[:, :2])
    assert np.all(np.abs(face.viseme[:, 2] - seq.viseme[:, 2]) <= 1)
    low = seq.mask[:, 2:]
    assert np.all((np.abs(face.values[:, 2:] - seq.values[:, 2:]) <= QP[2:])[low])


def test_talk_codes_faps_with_rate_control_by_default(result, clip):
    """Fewer bytes than the plain encoder (``max_error=None``: fap_quant 2, an intra frame
    every 25 frames) on the same clip; the last frame is coded so the track lasts."""
    units = result.container.faps.units
    assert units[-1].index == len(result.sequence) - 1
    plain = talk(clip, [clip.parent / "plain.vrt"], text="Hello. I am a synthetic head",
                 max_error=None)
    assert len(plain.container.faps.units) == len(plain.sequence)
    assert result.container.faps.payload_bytes < plain.container.faps.payload_bytes


def test_rates_and_sizes_beat_the_paper(result):
    r = result.report
    assert r["duration"] == pytest.approx(SECONDS, abs=0.05)
    assert r["speech_kbits"] + r["fap_kbits"] < r["paper"]["total_kbits"]
    assert r["header_bytes"] < 30_000 < r["paper"]["header_kb"] * 1000
    # the report's header is the VRT file's (version 3: head model and previews), the full
    # images follow it
    vrt = next(v for k, v in r["files"].items() if k.endswith(".vrt"))
    assert r["header_bytes"] == vrt["header_bytes"] < 6000 < 15_000 < r["head_bytes"]


def test_mp4_plays_with_speech_and_moving_lips(result, clip):
    from mpeg4fa.container.mp4.talk import read_talk_mp4

    carried = read_talk_mp4(clip.parent / "t.mp4")  # the FBA stream as its own track
    # in an MP4 every frame is coded (a skip would cost a sample-table entry, more than the
    # frame): the VRT's stream skips frames, the MP4's does not, both within the budget
    assert carried.fba_bytes() != fap_stream_bytes(result.container.faps)
    in_mp4 = decode_any(carried.fba_bytes())
    assert len(in_mp4) == len(result.sequence) > len(result.container.faps.units)
    assert_within_budget(in_mp4, result.sequence)
    fba_track = next(t for t in parse_mp4((clip.parent / "t.mp4").read_bytes()).tracks
                     if t.handler == FBA_HANDLER)
    assert len({s.duration for s in fba_track.samples}) == 1  # one stts entry
    # real readers: ffprobe opens it without a message, MediaInfo counts the FBA samples
    probe = subprocess.run(["ffprobe", "-v", "error", "-show_streams", str(clip.parent /
                                                                         "t.mp4")],
                           capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0 and probe.stderr == ""
    info = subprocess.run(["mediainfo", "--Inform=Other;%FrameCount%", str(clip.parent /
                                                                           "t.mp4")],
                          capture_output=True, text=True, timeout=60)
    assert int(info.stdout) == len(result.sequence)  # one FBA sample per frame
    with av.open(str(clip.parent / "t.mp4")) as container:
        video, audio = container.streams.video[0], container.streams.audio[0]
        assert (video.codec_context.name, audio.codec_context.name) == ("h264", "opus")
        audio_seconds = float(audio.duration * audio.time_base)
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video)]
    assert len(frames) == len(result.sequence)
    assert audio_seconds == pytest.approx(SECONDS, abs=0.1)
    # The mouth region changes between a silent frame and the most open viseme frame.
    seq = result.sequence
    open_frame = int(np.flatnonzero(np.isin(seq.viseme[:, 0], [10, 11, 13]))[0])
    h = frames[0].shape[0]
    mouth = (slice(int(0.55 * h), int(0.8 * h)), slice(int(0.3 * h), int(0.7 * h)))
    diff = np.abs(frames[open_frame][mouth].astype(int) - frames[0][mouth].astype(int))
    assert diff.mean() > 3


def test_paper_faps_keeps_high_level_and_adds_idle_motion(result):
    seq = result.sequence.copy()
    seq.mask[:, 2] = True  # a low-level FAP the lip sync might send
    again = paper_faps(seq)
    assert not again.mask[:, 2].any()
    assert again.mask[:, 18].all() and again.values[:, 18].max() > 500  # a blink
    assert np.abs(again.values[:, 48]).max() > 1000  # head yaw sway


def test_bad_requests_are_clear(clip, tmp_path):
    with pytest.raises(TalkError, match="must end in"):
        talk(clip, [tmp_path / "x.avi"])
    with pytest.raises(TalkError, match="needs its feature-point file"):
        talk(clip, [tmp_path / "x.vrt"], portrait=clip)


def test_cli_talk_json(clip, tmp_path, capsys):
    out = tmp_path / "cli.vrt"
    assert main(["talk", str(clip), "-o", str(out), "--json", "--mode", "raw",
                 "--speech-codec", "opus"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["fap_mode"] == "raw" and report["speech_codec"] == "opus"
    assert report["files"][str(out)]["bytes"] == out.stat().st_size
    assert read_talk(out).speech.codec == "opus"


def test_demo_writes_the_three_files(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path), "--size", "64", "--quiet", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for name in ("demo.vrt", "demo.asf", "demo.mp4"):
        assert (tmp_path / name).stat().st_size == report["files"][str(tmp_path / name)]["bytes"]
    assert report["duration"] == pytest.approx(5.1, abs=0.1)


@pytest.mark.parametrize("mode", ["dct", "raw"])
def test_other_fap_modes(clip, tmp_path, mode):
    res = talk(clip, [tmp_path / "m.vrt"], mode=mode)
    carried = read_talk(tmp_path / "m.vrt").faps
    assert carried.codec == mode
    decoded = fap_sequence(carried)
    assert len(decoded) == len(res.sequence)
    assert (decoded.viseme[:, 0] == res.sequence.viseme[:, 0]).mean() > 0.9
