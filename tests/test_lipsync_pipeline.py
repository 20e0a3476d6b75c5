"""Lip sync end to end on the committed espeak-ng test set: recogniser, aligner, FAP output,
CLI, streaming."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.errors import AudioError
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech.boundaries import enabled_steps
from mpeg4fa.speech.coarticulation import RAMP, EmotionSpan, to_visemes
from mpeg4fa.speech.lipsync import (
    as_samples,
    default_recognizer,
    lipsync,
    speech_phones,
    visemes_to_sequence,
)
from mpeg4fa.speech.streaming import StreamingLipSync
from mpeg4fa.speech.viseme_map import viseme_table
from mpeg4fa.speech.viseme_scoring import SCORE_RATE, dominant_visemes, frame_labels, score

DATA = Path(__file__).resolve().parent / "data" / "lipsync"
TRUTH = json.loads((DATA / "truth.json").read_text())
UTTS = {u["name"]: u for u in TRUTH["utterances"]}
#: Lower bounds for the slice of test_accuracy_on_a_slice_of_the_test_set, below what the
#: shipped fit measures there (docs/benchmarks.md, lipsync-voices: held-out formant voices
#: ~83 % with the network, ~80 % without the fitted steps).
ALIGNED_MIN, GAIN_MIN = 0.8, 0.01


def truth_labels(u: dict) -> np.ndarray:
    n = math.ceil(u["duration"] * SCORE_RATE - 1e-9)
    return frame_labels([(p[0], p[2], p[3]) for p in u["phones"]], n)


@pytest.fixture(scope="module")
def rec():
    return default_recognizer()


def test_test_set_is_complete():
    utts = TRUTH["utterances"]
    voices = {(u["voice"], u["wpm"]) for u in utts}
    assert len(voices) >= 2 and len({u["text"] for u in utts}) >= 20
    table = viseme_table("en")
    for u in utts:
        assert (DATA / u["file"]).is_file()
        starts = [p[2] for p in u["phones"]]
        assert starts == sorted(starts)
        assert all(p[3] > p[2] for p in u["phones"])
        assert u["phones"][-1][3] <= u["duration"] + 1e-6
        for p in u["phones"]:
            table.viseme(p[0])  # every ground-truth phone has a viseme
    u = UTTS["us_m_165_00"]
    assert len(as_samples(DATA / u["file"])) / 16000 == pytest.approx(u["duration"], abs=0.01)


@pytest.mark.parametrize("name", ["us_m_165_03", "us_f3_140_07"])
def test_alignment_and_recognition_accuracy(rec, name):
    u = UTTS[name]
    x = as_samples(DATA / u["file"])
    truth = truth_labels(u)
    aligned = score(dominant_visemes(lipsync(x, u["text"], fps=100, recognizer=rec)), truth)
    heard = score(dominant_visemes(lipsync(x, fps=100, recognizer=rec)), truth)
    assert aligned.accuracy > 0.7
    assert heard.accuracy > 0.3
    assert aligned.accuracy > heard.accuracy
    assert aligned.speech_silence_accuracy > 0.9


def test_accuracy_on_a_slice_of_the_test_set(rec):
    """Every 8th utterance (all four voices, none of them in the voice set the timing steps
    are fitted on): the shipped steps, chosen on held-out voices (benchmarks/lipsync.py
    --part voices), lift the aligned track above the same pipeline without them."""
    utts = TRUTH["utterances"][::8]
    assert len({u["voice"] for u in utts}) == 4
    aligned, heard, unfitted = [], [], []
    for u in utts:
        x = as_samples(DATA / u["file"])
        truth = truth_labels(u)
        aligned.append(score(dominant_visemes(lipsync(x, u["text"], fps=100, recognizer=rec)),
                             truth).accuracy)
        heard.append(score(dominant_visemes(lipsync(x, fps=100, recognizer=rec)),
                           truth).accuracy)
        segs = to_visemes(speech_phones(x, u["text"], recognizer=rec))
        unfitted.append(score(dominant_visemes(visemes_to_sequence(segs, x, fps=100)),
                              truth).accuracy)
    assert enabled_steps("aligned")
    assert np.mean(aligned) > ALIGNED_MIN
    assert np.mean(aligned) > np.mean(unfitted) + GAIN_MIN
    assert np.mean(heard) > 0.45


def test_sequence_layout_at_any_frame_rate(rec):
    u = UTTS["us_m3_200_05"]
    x = as_samples(DATA / u["file"])
    for fps in (100.0, 30.0, 12.5):
        seq = lipsync(x, u["text"], fps=fps, emotion=EmotionSpan(1, 30), recognizer=rec)
        assert len(seq) == math.ceil(len(x) / 16000 * fps - 1e-9)
        assert seq.frame_rate == fps
        seq.validate()
        assert seq.mask[:, 0].all() and seq.mask[:, 1].all() and seq.mask[:, 2].all()
        assert np.all(seq.expression[:, :2] == [1, 30])
        # the jaw is open while speaking and closing in the final silence (espeak-ng leaves
        # 5 ms after the last phone, less than the 40 ms cross-fade)
        assert seq.values[:, 2].max() > 100
        if fps == 100.0:
            assert seq.viseme[-1, 0] == 0
            assert 0 <= seq.values[-1, 2] < seq.values[-4, 2] < seq.values[:, 2].max() / 2
    assert {v for v, _, _ in seq.meta["visemes"]} >= {0, 1, 10}


def test_fap_and_fba_round_trip(rec, tmp_path):
    u = UTTS["us_m_165_00"]
    seq = lipsync(as_samples(DATA / u["file"]), u["text"], fps=25, recognizer=rec)
    fap = tmp_path / "a.fap"
    assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--fps", "25",
                 "-o", str(fap)]) == 0
    back = read_fap(fap)
    assert back.equals(seq, frame_numbers=False)
    fba = tmp_path / "a.fba"
    text = tmp_path / "t.txt"
    text.write_text(u["text"])
    assert main(["lipsync", str(DATA / u["file"]), "--text-file", str(text), "--fps", "25",
                 "--emotion", "joy:20@0.5-1.5", "-o", str(fba)]) == 0
    decoded = decode_fba(fba.read_bytes()).sequence
    assert isinstance(decoded, FapSequence) and len(decoded) == len(seq)
    assert np.array_equal(decoded.viseme[:, :2], seq.viseme[:, :2])
    assert np.abs(decoded.viseme[:, 2] - seq.viseme[:, 2]).max() <= 1  # blend is quantised
    assert decoded.expression[40, 0] == 1 and decoded.expression[0, 1] == 0


def test_cli_errors(tmp_path, capsys):
    speech = str(DATA / "us_m_165_00.flac")
    assert main(["lipsync", speech, "-o", str(tmp_path / "x.txt")]) == 2
    assert main(["lipsync", speech, "--emotion", "glee:3", "-o", str(tmp_path / "x.fap")]) == 2
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"RIFF\0\0\0\0WAVEjunk")
    assert main(["lipsync", str(bad), "-o", str(tmp_path / "x.fap")]) == 2
    err = capsys.readouterr().err
    assert "extension" in err and "glee" in err and "bad.wav" in err
    with pytest.raises(AudioError):
        lipsync(bad)


def test_streaming_matches_offline_layout_and_bounds_latency(rec):
    u = UTTS["us_f3_140_02"]
    x = as_samples(DATA / u["file"])
    chunk = 480  # 30 ms
    stream = StreamingLipSync(fps=100, recognizer=rec)
    frames, fed = [], 0
    for i in range(0, len(x), chunk):
        out = stream.feed(x[i:i + chunk])
        fed += len(x[i:i + chunk])
        for f in out:  # a frame is only emitted once its whole span has been fed
            assert (f.frame_number + 1) / 100 <= fed / 16000
        frames += out
    frames += stream.flush()
    assert stream.flush() == []
    assert [f.frame_number for f in frames] == list(range(len(frames)))
    offline = lipsync(x, fps=100, recognizer=rec)
    assert len(frames) == len(offline)
    seq = FapSequence.from_frames(frames, 100)
    seq.validate()
    mean, worst = stream.latency()
    assert worst <= stream.lookahead + RAMP + 0.02 + chunk / 16000 + 1e-9
    assert mean > stream.lookahead
    acc = score(dominant_visemes(seq), truth_labels(u)).accuracy
    assert acc > 0.3
    with pytest.raises(RuntimeError):
        stream.feed(x[:100])
    # the next stream reuses the decoder given back at flush, with no state carried over
    again = StreamingLipSync(fps=100, recognizer=rec)
    assert again._dec is stream._dec
    frames2 = [f for i in range(0, len(x), chunk) for f in again.feed(x[i:i + chunk])]
    frames2 += again.flush()
    assert FapSequence.from_frames(frames2, 100).equals(seq)


def test_long_stream_restarts_utterances_and_stays_bounded(rec):
    names = ["us_m_165_01", "us_m_165_02", "us_m_165_04", "us_m_165_06"]
    gap = np.zeros(8000, dtype=np.float32)
    parts, phones, t = [], [], 0.0
    for name in names:
        u = UTTS[name]
        x = as_samples(DATA / u["file"])
        phones += [(p[0], p[2] + t, p[3] + t) for p in u["phones"]]
        parts += [x, gap]
        t += (len(x) + len(gap)) / 16000
    audio = np.concatenate(parts)
    stream = StreamingLipSync(fps=50, recognizer=rec)
    frames = []
    for i in range(0, len(audio), 640):
        frames += stream.feed(audio[i:i + 640])
        assert len(stream._audio) < 8000  # bounded buffers
        assert len(stream._energy) < 300
    frames += stream.flush()
    assert stream._utt_start > 6.0  # the decoder restarted at the pauses
    assert [f.frame_number for f in frames] == list(range(len(frames)))
    seq = FapSequence.from_frames(frames, 50)
    labels = frame_labels(phones, math.ceil(len(audio) / 160))
    pred = np.repeat(dominant_visemes(seq), 2)
    assert score(pred, labels).accuracy > 0.3


def test_cli_prints_timed_phones(tmp_path, capsys):
    u = UTTS["us_f3_140_09"]
    out = tmp_path / "p.fap"
    assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--fps", "100",
                 "--phones", "-o", str(out)]) == 0
    timed = json.loads(capsys.readouterr().out)
    seq = read_fap(out)
    assert timed["visemes"][-1][2] <= len(seq) / 100 + 0.05
    table = viseme_table("en")
    spoken = [table.viseme(p) for p, _, _ in timed["phones"] if p != "SIL"]
    assert spoken[:3] == [10, 9, 8]  # "Our new ...": AW, R or ER, N
    starts = [s for _, s, _ in timed["visemes"]]
    assert starts == sorted(starts)
