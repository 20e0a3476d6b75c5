"""Learned boundary timing: small neural networks move each viseme boundary from where
the recogniser or aligner put it to where the phones really change.

pocketsphinx places boundaries on a 10 ms grid with every phone at least 30 ms long (three
HMM states), and its models were trained on other voices; what is left after the per-pair
bias (:func:`~mpeg4fa.speech.boundaries.shift_boundaries`) is jitter that the acoustics
around the boundary explain. For each boundary between touching viseme segments,
:func:`boundary_features` describes the audio around it (spectral-flux profile and log band
energies on a 5 ms grid, normalised over the surrounding :data:`NORM_RADIUS` seconds, so a
stream sees the same numbers as a whole file), the two visemes and the neighbours'
durations; with an English transcript (:data:`FEATURE_SETS`, :func:`feature_set`) also the
same audio normalised over the whole utterance (cepstral-style mean and variance per band,
energy relative to the utterance's loud frames) and where the spectrum changes most near
the boundary and, as a median, near all of the utterance's boundaries (a per-utterance bias
read from the audio);
an ensemble of one-hidden-layer networks predicts the offset (s), limited to
±:data:`MAX_MOVE`. The networks are fitted on a training set of other espeak-ng voices and
sentences than the test set's (``benchmarks/lipsync.py --fit``, :func:`fit_boundary_model`);
they encode how that kind of speech is timed, so speech of another kind wants its own fit
(our choice, not the standard's: docs/conformance.md, lip sync).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from io import BytesIO

import numpy as np
from scipy.optimize import minimize

from mpeg4fa.errors import ParameterError, UnknownNameError
from mpeg4fa.speech.boundaries import (
    FLUX_BANDS,
    FLUX_HOP,
    band_flux,
    enabled_steps,
    log_bands,
    shift_boundaries,
    timing_table,
)
from mpeg4fa.speech.coarticulation import VisemeSegment

__all__ = ["BAND_STEPS", "CHANGE_STEPS", "CONTEXT", "ENERGY_STEPS", "FEATURE_SETS", "FLUX_STEPS",
           "LANGUAGE_FEATURES", "MAX_DURATION", "MAX_MOVE", "MIN_SEGMENT", "MODEL_FILE",
           "NORM_RADIUS", "N_FEATURES", "SAMPLE_RATE", "STEP", "AudioFeatures", "BoundaryModel",
           "boundary_features", "boundary_model", "correct_timing", "feature_count",
           "feature_set", "fit_boundary_model", "model_file", "move_boundaries"]

SAMPLE_RATE = 16000
#: Grid of the features (s): one spectral-flux and log-band frame every 5 ms.
STEP = FLUX_HOP / SAMPLE_RATE
#: Flux values taken at −8 … +8 steps around the boundary, log bands at these steps.
FLUX_STEPS = np.arange(-8, 9)
BAND_STEPS = np.array([-8, -4, 0, 4, 8])
#: Features are normalised over ±this many seconds around the boundary.
NORM_RADIUS = 0.2
#: Largest move (s) of a boundary (the fit uses targets up to twice this).
MAX_MOVE = 0.05
#: Shortest segment (s) a move may leave.
MIN_SEGMENT = 0.01
#: Neighbour durations are capped at this (s) before they enter the features.
MAX_DURATION = 0.3
#: Audio (s) a boundary's features need on either side (for streams).
CONTEXT = NORM_RADIUS + STEP
#: Model files in the package, by kind (``"recognised"``, ``"aligned"``) for the kind's
#: :data:`FEATURE_SETS`; a kind's model on another feature set is ``boundary-KIND-SET.npz``.
MODEL_FILE = "data/lipsync/boundary-{kind}.npz"
#: Length of a ``"local"`` feature vector: flux profile, log bands, two one-hot visemes,
#: two durations.
N_FEATURES = len(FLUX_STEPS) + FLUX_BANDS * len(BAND_STEPS) + 30 + 2
#: Energy (relative to the utterance) at these steps, in the ``"utterance"`` features.
ENERGY_STEPS = np.arange(-8, 9, 2)
#: The spectral change nearest a boundary is looked for within ±this many steps (±30 ms).
CHANGE_STEPS = 6
#: Feature set of each kind for English, the language of the fit: ``"local"`` (audio within
#: :data:`NORM_RADIUS`, so a stream sees the numbers a file does: the recognised kind
#: streams) or ``"utterance"`` (adds features normalised over the whole utterance:
#: +1.3 … +2.6 points on six held-out English voices with the aligned kind; our choice,
#: docs/lipsync-languages.md).
FEATURE_SETS = {"recognised": "local", "aligned": "utterance"}
#: The aligned kind's feature set in the other languages (our choice, the better one on each
#: language's tuning sentences, docs/lipsync-languages.md: utterance − local = de +0.8,
#: es +1.6, fr +2.7, zh −0.2 points).
LANGUAGE_FEATURES = {"de": "utterance", "es": "utterance", "fr": "utterance", "zh": "local"}
_UTTERANCE_EXTRA = len(FLUX_STEPS) + FLUX_BANDS * len(BAND_STEPS) + len(ENERGY_STEPS) + 4


def feature_count(features: str) -> int:
    """Length of a feature vector of the set ``features`` (``"local"``/``"utterance"``)."""
    if features not in ("local", "utterance"):
        raise UnknownNameError(f"no boundary feature set {features!r}")
    return N_FEATURES + (_UTTERANCE_EXTRA if features == "utterance" else 0)
#: The networks are fitted on offsets in units of 10 ms (targets of order 1).
_OUTPUT_UNIT = 0.01


@dataclass(frozen=True)
class BoundaryModel:
    """Feature standardisation and an ensemble of tanh networks (output in seconds)."""

    mean: np.ndarray   # (d,)
    scale: np.ndarray  # (d,)
    w1: np.ndarray     # (m, d, h)
    b1: np.ndarray     # (m, h)
    w2: np.ndarray     # (m, h)
    b2: np.ndarray     # (m,)

    @property
    def features(self) -> str:
        """The feature set the model reads (told by its input size)."""
        return "utterance" if self.mean.shape[0] == feature_count("utterance") else "local"

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Offsets (s) for ``(n, d)`` features: the ensemble mean, limited to ±MAX_MOVE."""
        x = (np.asarray(features, dtype=np.float64) - self.mean) / self.scale
        hidden = np.tanh(np.einsum("nd,mdh->mnh", x, self.w1) + self.b1[:, None, :])
        out = np.einsum("mnh,mh->mn", hidden, self.w2) + self.b2[:, None]
        return np.clip(out.mean(axis=0) * _OUTPUT_UNIT, -MAX_MOVE, MAX_MOVE)

    def to_bytes(self) -> bytes:
        """The model as ``.npz`` bytes (float32 weights)."""
        buf = BytesIO()
        np.savez_compressed(buf, **{k: getattr(self, k).astype(np.float32)
                                    for k in ("mean", "scale", "w1", "b1", "w2", "b2")})
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> BoundaryModel:
        with np.load(BytesIO(data)) as z:
            model = cls(**{k: z[k].astype(np.float64)
                           for k in ("mean", "scale", "w1", "b1", "w2", "b2")})
        d = model.mean.shape[0]
        sizes = (N_FEATURES, feature_count("utterance"))
        if d not in sizes or model.w1.shape[1] != d:
            raise ParameterError(f"boundary model has {d} features, this version uses one of "
                                 f"{list(sizes)}")
        return model


def feature_set(kind: str, language: str = "en") -> str:
    """The boundary feature set of ``kind`` for speech in ``language`` (ISO 639 code as
    :func:`~mpeg4fa.speech.languages.check_language` returns it)."""
    if kind == "aligned" and language != "en":
        return LANGUAGE_FEATURES.get(language, "local")
    return FEATURE_SETS[kind]


def model_file(kind: str, features: str) -> str:
    """Package path of ``kind``'s boundary model on the feature set ``features``."""
    if features == FEATURE_SETS.get(kind):
        return MODEL_FILE.format(kind=kind)
    return MODEL_FILE.format(kind=f"{kind}-{features}")


@cache
def boundary_model(kind: str, features: str | None = None) -> BoundaryModel:
    """The shipped model for ``kind`` ``"recognised"`` or ``"aligned"`` on the feature set
    ``features`` (default: the kind's :data:`FEATURE_SETS`)."""
    path = model_file(kind, features or FEATURE_SETS.get(kind, "local"))
    try:
        data = resources.files("mpeg4fa").joinpath(path).read_bytes()
    except FileNotFoundError:
        raise UnknownNameError(f"no boundary model {kind!r} ({path})") from None
    return BoundaryModel.from_bytes(data)


@dataclass(frozen=True)
class AudioFeatures:
    """Per-5-ms spectral flux and log band energies of a stretch of audio that starts
    ``start`` seconds into the stream."""

    flux: np.ndarray   # (n,)
    bands: np.ndarray  # (n, FLUX_BANDS)
    start: float = 0.0

    @classmethod
    def of(cls, samples: np.ndarray, start: float = 0.0) -> AudioFeatures:
        bands = log_bands(samples)
        return cls(band_flux(bands), bands, start)


def boundary_features(segs: Sequence[VisemeSegment], audio: AudioFeatures,
                      features: str = "local") -> tuple[np.ndarray, list[int]]:
    """Features ``(n, feature_count(features))`` of the boundaries between touching segments
    that lie inside the audio, and the index ``k`` of the segment each one starts."""
    width = feature_count(features)
    n = len(audio.flux)
    rows, index = [], []
    radius = int(round(NORM_RADIUS / STEP))
    for k in range(1, len(segs)):
        prev, cur = segs[k - 1], segs[k]
        if abs(cur.start - prev.end) > 1e-6:
            continue
        c = int(round((cur.start - audio.start) / STEP))
        if not 0 <= c < n:
            continue
        lo, hi = max(0, c - radius), min(n, c + radius + 1)
        flux = audio.flux[lo:hi]
        positive = flux[flux > 0]
        flux_unit = float(np.median(positive)) if positive.size else 1.0
        band_mean = audio.bands[lo:hi].mean(axis=0)
        onehot = np.zeros(30)
        onehot[prev.viseme] = 1.0
        onehot[15 + cur.viseme] = 1.0
        rows.append(np.concatenate([
            audio.flux[np.clip(c + FLUX_STEPS, 0, n - 1)] / flux_unit,
            (audio.bands[np.clip(c + BAND_STEPS, 0, n - 1)] - band_mean).ravel(),
            onehot,
            [min(prev.end - prev.start, MAX_DURATION), min(cur.end - cur.start, MAX_DURATION)],
        ]))
        index.append(k)
    x = np.asarray(rows, dtype=np.float64).reshape(-1, N_FEATURES)
    if features == "utterance":
        x = np.hstack([x, _utterance_features(segs, index, audio)])
    return x.reshape(-1, width), index


def _utterance_features(segs: Sequence[VisemeSegment], index: list[int],
                        audio: AudioFeatures) -> np.ndarray:
    """The ``"utterance"`` additions for the boundaries starting segments ``index``: flux
    profile over the utterance's median flux, log bands minus the utterance's mean over its
    standard deviation per band, energy (log10) relative to the utterance's 95th percentile,
    the offset (s) and height of the largest flux within ±:data:`CHANGE_STEPS` and the
    median and mean of those offsets over the utterance."""
    n = len(audio.flux)
    if not index:
        return np.zeros((0, _UTTERANCE_EXTRA))
    positive = audio.flux[audio.flux > 0]
    flux_unit = float(np.median(positive)) if positive.size else 1.0
    band_mean, band_std = audio.bands.mean(axis=0), audio.bands.std(axis=0) + 1e-6
    energy = np.log10(np.sum(10.0 ** audio.bands, axis=1))
    loud = float(np.percentile(energy, 95))
    centres = [int(round((segs[k].start - audio.start) / STEP)) for k in index]
    window = np.arange(-CHANGE_STEPS, CHANGE_STEPS + 1)
    peaks = []
    for c in centres:
        near = audio.flux[np.clip(c + window, 0, n - 1)]
        peaks.append((window[int(np.argmax(near))] * STEP, float(near.max()) / flux_unit))
    offsets = np.array([p[0] for p in peaks])
    rows = []
    for c, (offset, height) in zip(centres, peaks, strict=True):
        rows.append(np.concatenate([
            audio.flux[np.clip(c + FLUX_STEPS, 0, n - 1)] / flux_unit,
            ((audio.bands[np.clip(c + BAND_STEPS, 0, n - 1)] - band_mean) / band_std).ravel(),
            energy[np.clip(c + ENERGY_STEPS, 0, n - 1)] - loud,
            [offset, height, float(np.median(offsets)), float(offsets.mean())]]))
    return np.asarray(rows)


def move_boundaries(segs: Sequence[VisemeSegment], audio: AudioFeatures,
                    model: BoundaryModel) -> list[VisemeSegment]:
    """Move every boundary that lies inside the audio by the model's offset, keeping each
    segment at least :data:`MIN_SEGMENT` long."""
    out = list(segs)
    features, index = boundary_features(out, audio, model.features)
    if not index:
        return out
    for offset, k in zip(model.predict(features), index, strict=True):
        prev, cur = out[k - 1], out[k]
        b = min(max(cur.start + offset, prev.start + MIN_SEGMENT), cur.end - MIN_SEGMENT)
        if prev.start < b < cur.end:
            out[k - 1] = VisemeSegment(prev.viseme, prev.start, b)
            out[k] = VisemeSegment(cur.viseme, b, cur.end)
    return out


def correct_timing(segs: Sequence[VisemeSegment], audio: AudioFeatures, kind: str,
                   language: str = "en") -> list[VisemeSegment]:
    """The shipped timing corrections of ``kind`` (``"recognised"``/``"aligned"``) that are
    on (:func:`~mpeg4fa.speech.boundaries.enabled_steps`): the pair shift, then the
    network of the feature set for ``language`` (:func:`feature_set`)."""
    steps = enabled_steps(kind)
    out = list(segs)
    if "shift" in steps:
        out = shift_boundaries(out, timing_table(kind))
    if "network" in steps:
        out = move_boundaries(out, audio, boundary_model(kind, feature_set(kind, language)))
    return out


def fit_boundary_model(features: np.ndarray, targets: np.ndarray, *, hidden: int = 128,
                       members: int = 5, l2: float = 1e-3, max_iter: int = 400
                       ) -> BoundaryModel:
    """Fit an ensemble of ``members`` networks (seeds 0, 1, …) to ``targets`` (s) with a
    pseudo-Huber loss (δ = 10 ms) and L2 weight decay, by L-BFGS; deterministic.

    The defaults were chosen on two training voices held out of the fit (en-us+m7, en+f5;
    aligned boundaries, mean absolute error left): 64 units × 3 networks 4.41 ms, 32 × 3
    4.65, 128 × 3 4.18, 256 × 3 4.25, 64 × 5 4.24, 128 × 5 4.09; L2 10⁻² 5.65, 3·10⁻⁴ 4.46.
    """
    x = np.asarray(features, dtype=np.float64)
    y = np.asarray(targets, dtype=np.float64) / _OUTPUT_UNIT
    sizes = (N_FEATURES, feature_count("utterance"))
    if x.ndim != 2 or x.shape[1] not in sizes or len(x) != len(y) or len(y) < 2:
        raise ParameterError(f"need (n, d ∈ {list(sizes)}) features and n ≥ 2 targets, "
                             f"got {x.shape} and {y.shape}")
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-9] = 1.0
    a = (x - mean) / scale
    nets = [_fit_net(a, y, hidden, l2, max_iter, np.random.default_rng(seed))
            for seed in range(members)]
    return BoundaryModel(mean, scale, *(np.stack(p) for p in zip(*nets, strict=True)))


def _fit_net(a: np.ndarray, y: np.ndarray, hidden: int, l2: float, max_iter: int,
             rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    n, d = a.shape
    shapes = ((d, hidden), (hidden,), (hidden,), ())
    sizes = [int(np.prod(s)) for s in shapes]

    def unpack(theta: np.ndarray) -> list[np.ndarray]:
        parts = np.split(theta, np.cumsum(sizes)[:-1])
        return [p.reshape(s) for p, s in zip(parts, shapes, strict=True)]

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        w1, b1, w2, b2 = unpack(theta)
        h = np.tanh(a @ w1 + b1)
        r = h @ w2 + b2 - y
        s = np.sqrt(1.0 + r * r)
        g = r / s / n
        gh = np.outer(g, w2) * (1.0 - h * h)
        grad = [a.T @ gh + 2 * l2 * w1, gh.sum(axis=0), h.T @ g + 2 * l2 * w2,
                np.asarray(g.sum())]
        value = float(np.mean(s - 1.0) + l2 * (np.sum(w1 * w1) + np.sum(w2 * w2)))
        return value, np.concatenate([p.ravel() for p in grad])

    theta = np.concatenate([rng.normal(0, 1 / np.sqrt(d), d * hidden), np.zeros(hidden),
                            rng.normal(0, 1 / np.sqrt(hidden), hidden), np.zeros(1)])
    res = minimize(loss, theta, jac=True, method="L-BFGS-B", options={"maxiter": max_iter})
    return tuple(unpack(res.x))
