"""The frame classifier of audio-only lip sync (mpeg4fa/speech/frame_classifier.py): frame
labels of segments, features, a fit that recovers a known rule, the shipped file."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.errors import ParameterError
from mpeg4fa.speech.boundaries import FLUX_BANDS
from mpeg4fa.speech.boundary_model import AudioFeatures
from mpeg4fa.speech.coarticulation import VisemeSegment
from mpeg4fa.speech.frame_classifier import (
    LABEL_OFFSETS,
    N_FEATURES,
    N_VISEMES,
    FrameClassifier,
    classify_frames,
    fit_frame_classifier,
    frame_features,
    segment_labels,
)


def audio_of(n_frames: int, seed: int = 0) -> AudioFeatures:
    bands = np.random.default_rng(seed).normal(size=(2 * n_frames, FLUX_BANDS))
    return AudioFeatures(np.zeros(2 * n_frames), bands)


def copy_of(offset: int) -> FrameClassifier:
    """Weights that give the recognised viseme at ``offset`` frames."""
    w = np.zeros((N_FEATURES, N_VISEMES))
    k = LABEL_OFFSETS.index(offset)
    w[k * N_VISEMES:(k + 1) * N_VISEMES] = 10 * np.eye(N_VISEMES)
    return FrameClassifier(w)


def test_segment_labels_take_the_segment_over_each_frame_centre():
    segs = [VisemeSegment(0, 0.0, 0.023), VisemeSegment(7, 0.023, 0.051),
            VisemeSegment(10, 0.06, 0.08)]
    # centres 5, 15, 25, 35, 45, 55 (gap: silence), 65, 75, 85 (after the end: silence) ms
    assert segment_labels(segs, 9).tolist() == [0, 0, 7, 7, 7, 0, 10, 10, 0]


def test_features_have_the_documented_layout():
    labels = np.array([1, 1, 2, 2, 2, 3, 3, 3, 3, 4])
    x = frame_features(labels, audio_of(10))
    assert x.shape == (10, N_FEATURES)
    middle = LABEL_OFFSETS.index(0)
    # the one-hot block of offset 0 is the frame's own viseme; +3 is three frames on (clipped)
    assert x[:, middle * 15:(middle + 1) * 15].argmax(axis=1).tolist() == labels.tolist()
    plus3 = LABEL_OFFSETS.index(3)
    assert x[0, plus3 * 15:(plus3 + 1) * 15].argmax() == labels[3]
    assert x[9, plus3 * 15:(plus3 + 1) * 15].argmax() == labels[9]
    assert np.all(x[:, -1] == 1) and x[:, -2].max() == 0  # level re the loudest frame


def test_identity_weights_keep_the_segments_on_the_10_ms_grid():
    segs = [VisemeSegment(0, 0.0, 0.05), VisemeSegment(1, 0.05, 0.12),
            VisemeSegment(10, 0.12, 0.3), VisemeSegment(0, 0.3, 0.4031)]
    out = classify_frames(segs, audio_of(41), copy_of(0))
    assert [(s.viseme, round(s.start, 6), round(s.end, 6)) for s in out] == [
        (0, 0.0, 0.05), (1, 0.05, 0.12), (10, 0.12, 0.3), (0, 0.3, 0.4031)]
    # reading 3 frames ahead moves every change 30 ms earlier
    early = classify_frames(segs, audio_of(41), copy_of(3))
    assert [round(s.start, 6) for s in early] == [0.0, 0.02, 0.09, 0.27]


def test_a_gate_keeps_the_recognised_viseme_where_the_classifier_is_unsure():
    segs = [VisemeSegment(0, 0.0, 0.05), VisemeSegment(1, 0.05, 0.12),
            VisemeSegment(10, 0.12, 0.3), VisemeSegment(0, 0.3, 0.4031)]
    sure, unsure = copy_of(3), FrameClassifier(copy_of(3).weights / 40)
    features = frame_features(segment_labels(segs, 41), audio_of(41))
    # weights 10: the copied viseme has p ≈ 1; 0.25: p = e^0.25 / (e^0.25 + 14) ≈ 0.084
    assert np.all(sure.confidence(features) > 0.99)
    assert np.allclose(unsure.confidence(features), np.exp(0.25) / (np.exp(0.25) + 14))
    moved = [round(s.start, 6) for s in classify_frames(segs, audio_of(41), sure, gate=0.5)]
    assert moved == [0.0, 0.02, 0.09, 0.27]
    kept = classify_frames(segs, audio_of(41), unsure, gate=0.5)
    assert [(s.viseme, round(s.start, 6)) for s in kept] == [(0, 0.0), (1, 0.05), (10, 0.12),
                                                             (0, 0.3)]
    # no gate: the unsure classifier still decides every frame
    assert [round(s.start, 6) for s in classify_frames(segs, audio_of(41), unsure,
                                                       gate=0.0)] == moved


def test_fit_recovers_a_rule_it_was_not_told():
    rng = np.random.default_rng(1)

    def utterance(seed: int) -> tuple[np.ndarray, np.ndarray, AudioFeatures]:
        runs = rng.integers(0, 15, size=30)
        labels = np.repeat(runs, rng.integers(3, 12, size=30))
        truth = np.concatenate([labels[3:], labels[-1:].repeat(3)])  # recognised 30 ms late
        return labels, truth, audio_of(len(labels), seed)
    train = [utterance(k) for k in range(12)]
    model = fit_frame_classifier([frame_features(lab, a) for lab, _, a in train],
                                 [t for _, t, _ in train])
    labels, truth, audio = utterance(99)
    assert np.mean(model.predict(frame_features(labels, audio)) == truth) > 0.95
    assert np.mean(labels == truth) < 0.8  # the rule is not the identity


def test_classifier_bytes_round_trip_and_bad_shapes_are_refused():
    model = copy_of(0)
    again = FrameClassifier.from_bytes(model.to_bytes())
    assert np.array_equal(again.weights, model.weights)
    with pytest.raises(ParameterError, match="shape"):
        FrameClassifier.from_bytes(FrameClassifier(np.zeros((3, 15))).to_bytes())
    with pytest.raises(ParameterError, match="features"):
        fit_frame_classifier([np.zeros((4, 3))], [np.zeros(4, dtype=int)])
