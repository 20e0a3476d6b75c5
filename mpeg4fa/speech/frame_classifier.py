"""Frame-level viseme correction of recognised (audio-only) lip sync.

The phone recogniser's errors on unusual voices are systematic: which viseme it emits
next to which, and how the spectrum looks where it goes wrong, repeat across voices. A
softmax (multinomial logistic) classifier per 10 ms frame reads the recognised viseme at
frames −6, −3, 0, +3, +6 around the frame (one-hot), the log band energies of
:func:`~mpeg4fa.speech.boundaries.log_bands` at frames −2 … +2 (less their mean over the
utterance, like cepstral-mean normalisation) and the frame's level below the loudest one,
and gives the frame's viseme. It is fitted on training voices' recognised segments against
their true visemes (``benchmarks/lipsync.py --fit``) and is on only where the
leave-one-voice-out evaluation keeps it (``enabled`` ``"classifier"`` of the recognised
kind; our choice, not the standard's). Offline only: a stream has no utterance mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from io import BytesIO

import numpy as np

from mpeg4fa.errors import ParameterError, UnknownNameError
from mpeg4fa.speech.boundaries import FLUX_BANDS
from mpeg4fa.speech.boundary_model import AudioFeatures
from mpeg4fa.speech.coarticulation import VisemeSegment

__all__ = ["BAND_OFFSETS", "CLASSIFIER_FILE", "FRAME", "GATE", "LABEL_OFFSETS", "N_FEATURES",
           "FrameClassifier", "classify_frames", "fit_frame_classifier", "frame_classifier",
           "frame_features", "segment_labels"]

#: The fitted classifier (``benchmarks/lipsync.py --fit`` writes it).
CLASSIFIER_FILE = "data/lipsync/frames-recognised.npz"
#: The classifier overrules the recognised viseme of a frame only where its own
#: probability is at least this (0: everywhere). Our choice, by the leave-one-voice-out
#: run (docs/benchmarks.md, lipsync-voices: configurations "gated classifier").
GATE = 0.0
#: Frame length (s) of the classified grid (the scoring's 100 Hz).
FRAME = 0.01
#: Frames around the classified one whose recognised viseme is read / whose bands are read.
LABEL_OFFSETS = (-6, -3, 0, 3, 6)
BAND_OFFSETS = (-2, -1, 0, 1, 2)
N_VISEMES = 15
#: Features: one-hot visemes, band energies, level, constant.
N_FEATURES = N_VISEMES * len(LABEL_OFFSETS) + FLUX_BANDS * len(BAND_OFFSETS) + 2


@dataclass
class FrameClassifier:
    """Softmax weights ``(N_FEATURES, 15)`` over :func:`frame_features`."""

    weights: np.ndarray

    def predict(self, features: np.ndarray) -> np.ndarray:
        """The most probable viseme of each feature row."""
        return np.argmax(features @ self.weights, axis=1)

    def confidence(self, features: np.ndarray) -> np.ndarray:
        """The softmax probability of each row's most probable viseme."""
        z = features @ self.weights
        z = np.exp(z - z.max(axis=1, keepdims=True))
        return z.max(axis=1) / z.sum(axis=1)

    def to_bytes(self) -> bytes:
        buf = BytesIO()
        np.savez_compressed(buf, weights=self.weights.astype(np.float32))
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> FrameClassifier:
        with np.load(BytesIO(data)) as z:
            weights = z["weights"].astype(np.float64)
        if weights.shape != (N_FEATURES, N_VISEMES):
            raise ParameterError(f"frame classifier has shape {weights.shape}, this version "
                                 f"uses {(N_FEATURES, N_VISEMES)}")
        return cls(weights)


@cache
def frame_classifier() -> FrameClassifier:
    """The shipped classifier of the recognised kind."""
    try:
        data = resources.files("mpeg4fa").joinpath(CLASSIFIER_FILE).read_bytes()
    except FileNotFoundError:
        raise UnknownNameError(f"no frame classifier ({CLASSIFIER_FILE})") from None
    return FrameClassifier.from_bytes(data)


def segment_labels(segs: Sequence[VisemeSegment], n: int) -> np.ndarray:
    """Viseme of each of ``n`` frames: the segment covering its centre, else 0 (silence)."""
    labels = np.zeros(n, dtype=np.int64)
    centres = (np.arange(n) + 0.5) * FRAME
    for s in segs:
        labels[(centres >= s.start) & (centres < s.end)] = s.viseme
    return labels


def frame_features(labels: np.ndarray, audio: AudioFeatures) -> np.ndarray:
    """Features ``(len(labels), N_FEATURES)`` of frames with recognised visemes ``labels``
    over ``audio`` (a whole utterance from 0 s)."""
    n = len(labels)
    frames = np.arange(n)
    bands = audio.bands
    if not len(bands):
        bands = np.zeros((1, FLUX_BANDS))
    # log_bands windows are centred at k × 5 ms; frame i's centre is at (2i + 1) × 5 ms
    at = bands[np.clip(2 * frames + 1, 0, len(bands) - 1)]
    centred = at - at.mean(axis=0)
    cols = [np.eye(N_VISEMES)[labels[np.clip(frames + o, 0, n - 1)]] for o in LABEL_OFFSETS]
    cols += [centred[np.clip(frames + o, 0, n - 1)] for o in BAND_OFFSETS]
    level = at.max(axis=1)
    cols += [((level - level.max()) / 3.0)[:, None], np.ones((n, 1))]
    return np.hstack(cols)


def fit_frame_classifier(features: Sequence[np.ndarray], truths: Sequence[np.ndarray], *,
                         l2: float = 1e-3, max_iter: int = 300) -> FrameClassifier:
    """Fit the softmax weights by L-BFGS (cross-entropy + L2 on all but the constant) on
    utterances' :func:`frame_features` and true frame visemes; deterministic."""
    from scipy.optimize import minimize
    from scipy.special import logsumexp

    x = np.vstack(features)
    y = np.concatenate(truths)
    if x.shape[1:] != (N_FEATURES,) or len(x) != len(y) or len(y) < 2:
        raise ParameterError(f"need (n, {N_FEATURES}) features and n ≥ 2 labels, "
                             f"got {x.shape} and {y.shape}")
    onehot = np.eye(N_VISEMES)[y]

    def loss(w: np.ndarray) -> tuple[float, np.ndarray]:
        weights = w.reshape(N_FEATURES, N_VISEMES)
        z = x @ weights
        lz = logsumexp(z, axis=1)
        value = -(np.sum(z * onehot) - lz.sum()) / len(y) + l2 * np.sum(weights[:-1] ** 2)
        grad = x.T @ (np.exp(z - lz[:, None]) - onehot) / len(y)
        grad[:-1] += 2 * l2 * weights[:-1]
        return float(value), grad.ravel()

    res = minimize(loss, np.zeros(N_FEATURES * N_VISEMES), jac=True, method="L-BFGS-B",
                   options={"maxiter": max_iter})
    return FrameClassifier(res.x.reshape(N_FEATURES, N_VISEMES))


def classify_frames(segs: Sequence[VisemeSegment], audio: AudioFeatures,
                    model: FrameClassifier, gate: float | None = None) -> list[VisemeSegment]:
    """``segs`` (of a whole utterance) replaced by the classifier's visemes, one run of
    equal frames per segment on the 10 ms grid; a frame whose most probable viseme has a
    probability below ``gate`` (default :data:`GATE`) keeps the recognised one."""
    n = (len(audio.bands) + 1) // 2
    if n == 0 or not segs:
        return list(segs)
    recognised = segment_labels(segs, n)
    features = frame_features(recognised, audio)
    labels = model.predict(features)
    gate = GATE if gate is None else gate
    if gate > 0:
        labels = np.where(model.confidence(features) >= gate, labels, recognised)
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [n]])
    end = segs[-1].end  # the recognised end (the grid may run up to 5 ms past the audio)
    out = [VisemeSegment(int(labels[a]), a * FRAME, b * FRAME)
           for a, b in zip(starts, ends, strict=True) if a * FRAME < end]
    out[-1] = VisemeSegment(out[-1].viseme, out[-1].start, end)
    return out
