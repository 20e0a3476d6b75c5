"""The learned boundary model: features, fitting, moving boundaries, the shipped models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpeg4fa.speech.boundary_model import (
    FEATURE_SETS,
    LANGUAGE_FEATURES,
    MAX_MOVE,
    MIN_SEGMENT,
    MODEL_FILE,
    N_FEATURES,
    AudioFeatures,
    BoundaryModel,
    boundary_features,
    boundary_model,
    feature_count,
    feature_set,
    fit_boundary_model,
    model_file,
    move_boundaries,
)
from mpeg4fa.speech.coarticulation import VisemeSegment

SR = 16000


def _tone_then_noise(change: float, rng: np.random.Generator, length: float = 0.8
                     ) -> np.ndarray:
    """A tone until ``change`` seconds, white noise after it."""
    t = np.arange(int(length * SR)) / SR
    tone = 0.5 * np.sin(2 * np.pi * rng.uniform(150, 400) * t)
    noise = 0.2 * rng.standard_normal(len(t))
    return np.where(t < change, tone, noise).astype(np.float32)


def _examples(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boundaries placed up to ±30 ms off a tone → noise change, and the true offsets."""
    rng = np.random.default_rng(seed)
    rows, targets = [], []
    for _ in range(n):
        change = rng.uniform(0.3, 0.5)
        guess = change + rng.uniform(-0.03, 0.03)
        segs = [VisemeSegment(10, 0.0, guess), VisemeSegment(7, guess, 0.8)]
        x, index = boundary_features(segs, AudioFeatures.of(_tone_then_noise(change, rng)))
        assert index == [1]
        rows.append(x[0])
        targets.append(change - guess)
    return np.array(rows), np.array(targets)


def test_fit_learns_where_the_change_is():
    x, y = _examples(300, seed=1)
    model = fit_boundary_model(x, y, hidden=8, members=2, max_iter=300)
    x_test, y_test = _examples(100, seed=2)
    before = np.mean(np.abs(y_test))
    after = np.mean(np.abs(y_test - model.predict(x_test)))
    assert before > 0.012 and after < before / 3
    again = fit_boundary_model(x, y, hidden=8, members=2, max_iter=300)
    assert np.array_equal(again.predict(x_test), model.predict(x_test))  # deterministic


def test_fit_rejects_bad_shapes():
    with pytest.raises(ValueError, match="features"):
        fit_boundary_model(np.zeros((5, 3)), np.zeros(5))
    with pytest.raises(ValueError, match="features"):
        fit_boundary_model(np.zeros((5, N_FEATURES)), np.zeros(4))


def test_model_bytes_round_trip_and_limits():
    rng = np.random.default_rng(3)
    d, h, m = N_FEATURES, 4, 2
    model = BoundaryModel(rng.normal(size=d), rng.uniform(0.5, 2, d),
                          rng.normal(size=(m, d, h)), rng.normal(size=(m, h)),
                          50 * rng.normal(size=(m, h)), rng.normal(size=m))
    x = rng.normal(size=(20, d))
    out = model.predict(x)
    assert out.shape == (20,) and np.all(np.abs(out) <= MAX_MOVE)
    assert np.any(np.abs(out) == MAX_MOVE)  # large weights: limited
    back = BoundaryModel.from_bytes(model.to_bytes())
    assert np.allclose(back.predict(x), out, atol=1e-4)
    small = dataclasses.replace(model, mean=model.mean[:5])
    with pytest.raises(ValueError, match="features"):
        BoundaryModel.from_bytes(small.to_bytes())


def test_move_boundaries_keeps_segments_and_skips_outside():
    rng = np.random.default_rng(4)
    audio = AudioFeatures.of(_tone_then_noise(0.4, rng))
    d = N_FEATURES
    push = BoundaryModel(np.zeros(d), np.ones(d), np.zeros((1, d, 1)), np.zeros((1, 1)),
                         np.zeros((1, 1)), np.array([100.0]))  # always +MAX_MOVE
    segs = [VisemeSegment(10, 0.0, 0.40), VisemeSegment(1, 0.40, 0.42),
            VisemeSegment(7, 0.42, 0.8), VisemeSegment(0, 0.9, 1.5),
            VisemeSegment(5, 1.5, 1.6)]
    out = move_boundaries(segs, audio, push)
    assert out[0].end == pytest.approx(0.42 - MIN_SEGMENT)  # clamped by the short segment
    assert out[1].start == out[0].end
    assert out[2].start == pytest.approx(0.47)
    assert out[3:] == segs[3:]  # a gap before 0.9 s, and 1.5 s lies beyond the audio
    assert all(s.end - s.start >= MIN_SEGMENT - 1e-12 for s in out)


def test_features_are_local_so_streams_match_files():
    rng = np.random.default_rng(5)
    x = np.concatenate([_tone_then_noise(0.4, rng), _tone_then_noise(0.3, rng)])
    segs = [VisemeSegment(10, 0.0, 0.4), VisemeSegment(7, 0.4, 0.8)]
    whole, _ = boundary_features(segs, AudioFeatures.of(x))
    cut = 80 * 20  # a stream that kept audio from 0.1 s on
    part, _ = boundary_features(segs, AudioFeatures.of(x[cut:], cut / SR))
    assert np.allclose(part, whole, atol=1e-6)


def test_utterance_features_add_the_change_near_each_boundary():
    # every boundary placed 20 ms before the tone → noise change: the flux peak nearest it
    # lies 20 ms later, and so does the utterance's median (the per-utterance bias)
    rng = np.random.default_rng(7)
    x = np.concatenate([_tone_then_noise(0.4, rng), _tone_then_noise(0.4, rng)])
    segs = [VisemeSegment(10, 0.0, 0.38), VisemeSegment(7, 0.38, 0.8),
            VisemeSegment(10, 0.8, 1.18), VisemeSegment(7, 1.18, 1.6)]
    audio = AudioFeatures.of(x)
    local, index = boundary_features(segs, audio)
    both, again = boundary_features(segs, audio, "utterance")
    assert again == index and both.shape == (len(index), feature_count("utterance"))
    assert np.array_equal(both[:, :N_FEATURES], local)
    offset, _, median, mean = both[[0, 2], -4:].T
    assert np.allclose(offset, 0.02, atol=0.0051) and np.allclose(median, 0.02, atol=0.0051)
    with pytest.raises(KeyError, match="global"):
        boundary_features(segs, audio, "global")


def test_shipped_models():
    for kind in ("recognised", "aligned"):
        model = boundary_model(kind)
        d = feature_count(FEATURE_SETS[kind])
        assert model.features == FEATURE_SETS[kind]
        assert model.mean.shape == (d,) and model.w1.shape[1] == d
        assert np.all(np.abs(model.predict(np.tile(model.mean, (3, 1)))) <= MAX_MOVE)
    with pytest.raises(KeyError, match="nosuch"):
        boundary_model("nosuch")


def test_feature_set_per_language():
    """English transcripts read the whole utterance; the other languages' aligned speech
    gets the network on the features their tuning sentences measured best (shipped too)."""
    assert feature_set("aligned") == FEATURE_SETS["aligned"] == "utterance"
    assert feature_set("recognised", "fr") == feature_set("recognised") == "local"
    for language, features in LANGUAGE_FEATURES.items():
        assert feature_set("aligned", language) == features
        assert boundary_model("aligned", features).features == features
    assert model_file("aligned", "utterance") == MODEL_FILE.format(kind="aligned")
    assert model_file("aligned", "local") == "data/lipsync/boundary-aligned-local.npz"
