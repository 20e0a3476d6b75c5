"""Streaming lip sync starts pocketsphinx's live cepstral-mean normalisation from a mean
fitted on the voice set (issue 17: close the gap to offline audio-only lip sync), measured
on the committed formant test set, whose voices and sentences the fit never saw."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech import streaming
from mpeg4fa.speech.lipsync import as_samples, default_recognizer
from mpeg4fa.speech.streaming import StreamingLipSync, initial_cmn, mean_utterance_cmn
from mpeg4fa.speech.viseme_scoring import SCORE_RATE, dominant_visemes, frame_labels, score

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "lipsync"
TRUTH = json.loads((DATA / "truth.json").read_text())
#: One utterance of each test-set voice (other voices and sentences than the fit's).
NAMES = ("us_m_165_03", "us_f3_140_07", "us_m3_200_11", "rp_m_170_14")


def stream_accuracy(name: str, cmn: str | None = None) -> float:
    u = next(u for u in TRUTH["utterances"] if u["name"] == name)
    x = as_samples(DATA / u["file"])
    s = StreamingLipSync(fps=SCORE_RATE, recognizer=default_recognizer(), cmn=cmn)
    frames = [f for i in range(0, len(x), 320) for f in s.feed(x[i:i + 320])] + s.flush()
    n = math.ceil(u["duration"] * SCORE_RATE - 1e-9)
    truth = frame_labels([(p[0], p[2], p[3]) for p in u["phones"]], n)
    return score(dominant_visemes(FapSequence.from_frames(frames, SCORE_RATE))[:n],
                 truth).accuracy


def test_fitted_mean_is_the_voice_sets_and_a_stream_starts_from_it():
    data = json.loads((ROOT / "mpeg4fa" / streaming.CMN_FILE).read_text())
    assert data["training_set"]["source"] == "scripts/make_lipsync_testset.py --set voices"
    # the committed test set's voices are outside the fit
    assert not {u["voice"] for u in TRUTH["utterances"]} & set(data["training_set"]["voices"])
    values = [float(v) for v in initial_cmn().split(",")]
    assert len(values) == 13 and 40 < values[0] < 80  # c0 of 16-bit speech, not the model's 40
    s = StreamingLipSync(recognizer=default_recognizer())
    started = np.array([float(v) for v in s._dec.get_cmn().split(",")])
    assert started == pytest.approx(values, abs=0.01)


def test_fitted_mean_beats_the_models_initial_mean_on_held_out_voices():
    fitted = [stream_accuracy(n) for n in NAMES]
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import lipsync as bench

    model_mean = bench.model_cmn(default_recognizer())  # pocketsphinx's 40,3,-1,0,…
    assert model_mean.startswith("40,3,-1")
    model = [stream_accuracy(n, model_mean) for n in NAMES]
    # the shipped steps on 40 test-set utterances: 41.2 → 47.9 % (docs/benchmarks.md)
    assert np.mean(fitted) > np.mean(model) + 0.03
    assert min(fitted) > 0.4


def test_fit_writes_the_mean_of_the_utterance_means(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import lipsync as bench

    utts = [{"samples": as_samples(DATA / f"{n}.flac")} for n in NAMES[:2]]
    bench.fit_stream_cmn(utts, tmp_path, {"utterances": 2})
    written = json.loads((tmp_path / "streaming.json").read_text())["initial_cmn"]
    # the default recogniser's decoders have streamed above: the fit decodes in batch anyway
    means = [mean_utterance_cmn([u["samples"]]) for u in utts]
    assert written == pytest.approx(np.mean(means, axis=0), abs=0.006)
    assert written == pytest.approx(mean_utterance_cmn(u["samples"] for u in utts), abs=0.006)
    # each utterance has its own mean: the fit averages different vectors
    assert np.abs(means[0] - means[1]).max() > 0.5
