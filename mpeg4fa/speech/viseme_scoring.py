"""Frame-level scoring of a viseme track against phone timings
(``shared/spec/viseme-scoring.md``).

Frames are 10 ms; frame ``i`` is labelled by the segment covering its centre
``(i + 0.5)`` × 10 ms, silence (0) outside every segment. A predicted frame's viseme is the
dominant one of FAP 1 (``viseme_select1`` when ``viseme_blend`` ≥ 32, else
``viseme_select2``); a frame without FAP 1 is viseme 0.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech.viseme_map import VisemeTable, viseme_table

__all__ = ["CLOSED_GAP", "MATCH_WINDOW", "SCORE_RATE", "VisemeScore", "bilabial_segments",
           "boundary_errors", "closure_hits", "dominant_visemes", "frame_labels", "lip_gap",
           "score"]

SCORE_RATE = 100.0
#: Largest distance (s) at which a predicted viseme change matches a true one (our choice;
#: the scoring note does not fix it).
MATCH_WINDOW = 0.1


@dataclass(frozen=True)
class VisemeScore:
    """Accuracies in [0, 1]; ``boundary_error_ms`` is the mean absolute timing error over
    matched changes, ``boundary_bias_ms`` the mean signed one (positive: predicted late)."""

    frames: int
    accuracy: float
    speech_accuracy: float
    speech_silence_accuracy: float
    boundary_error_ms: float
    boundary_bias_ms: float
    matched_boundaries: int
    true_boundaries: int


def frame_labels(segments: Iterable[tuple[str, float, float]], n_frames: int,
                 table: VisemeTable | None = None) -> np.ndarray:
    """Viseme per 10 ms frame from ``(phone, start_s, end_s)`` segments."""
    table = table or viseme_table("en")
    labels = np.zeros(n_frames, dtype=np.int32)
    centres = (np.arange(n_frames) + 0.5) / SCORE_RATE
    for phone, start, end in segments:
        labels[(centres >= start) & (centres < end)] = table.viseme(phone)
    return labels


def dominant_visemes(seq: FapSequence) -> np.ndarray:
    """The dominant viseme of every frame of ``seq`` (0 where FAP 1 is not transmitted)."""
    v = seq.viseme
    dom = np.where(v[:, 2] >= 32, v[:, 0], v[:, 1])
    return np.where(seq.mask[:, 0], dom, 0).astype(np.int32)


def _changes(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices where the label changes, and the label entered there."""
    idx = np.flatnonzero(np.diff(labels)) + 1
    return idx, labels[idx]


def boundary_errors(pred: np.ndarray, truth: np.ndarray, window: float = MATCH_WINDOW,
                    pairs: bool = False) -> np.ndarray:
    """Timing errors (s) of true viseme changes matched by a predicted change into the same
    viseme within ``window`` (nearest one; each predicted change used once).

    With ``pairs=True`` returns ``(m, 3)``: the true viseme left, the one entered, the error.
    """
    t_idx, t_to = _changes(truth)
    p_idx, p_to = _changes(pred)
    used = np.zeros(len(p_idx), dtype=bool)
    errors = []
    limit = window * SCORE_RATE
    for i, to in zip(t_idx, t_to, strict=True):
        cand = np.flatnonzero((p_to == to) & ~used & (np.abs(p_idx - i) <= limit))
        if cand.size:
            j = cand[np.argmin(np.abs(p_idx[cand] - i))]
            used[j] = True
            errors.append((truth[i - 1], to, (p_idx[j] - i) / SCORE_RATE))
    table = np.asarray(errors, dtype=np.float64).reshape(-1, 3)
    return table if pairs else table[:, 2]


def score(pred: np.ndarray, truth: np.ndarray) -> VisemeScore:
    """Compare two 100 Hz viseme label arrays (``pred`` padded with silence or cut)."""
    truth = np.asarray(truth, dtype=np.int32)
    pred = np.asarray(pred, dtype=np.int32)[:len(truth)]
    pred = np.concatenate([pred, np.zeros(len(truth) - len(pred), dtype=np.int32)])
    speech = truth != 0
    errors = boundary_errors(pred, truth)
    n_true = len(_changes(truth)[0])
    return VisemeScore(
        frames=len(truth),
        accuracy=float(np.mean(pred == truth)) if len(truth) else 0.0,
        speech_accuracy=float(np.mean(pred[speech] == truth[speech])) if speech.any() else 0.0,
        speech_silence_accuracy=float(np.mean((pred != 0) == speech)) if len(truth) else 0.0,
        boundary_error_ms=float(np.mean(np.abs(errors)) * 1000) if errors.size else 0.0,
        boundary_bias_ms=float(np.mean(errors) * 1000) if errors.size else 0.0,
        matched_boundaries=int(errors.size),
        true_boundaries=n_true,
    )


#: Inner-lip gap (MNS FAPU) at or below which a frame's mouth counts as closed (our choice:
#: 1/32 of the mouth–nose separation, about 1 mm on an adult face; the scoring note only
#: scores visemes).
CLOSED_GAP = 32


def lip_gap(seq: FapSequence) -> np.ndarray:
    """Inner-lip opening of every frame (MNS FAPU) from the low-level FAPs: ``open_jaw``
    (FAP 3, the lower lip rides with the jaw) − ``lower_t_midlip`` (FAP 4, positive down)
    − ``raise_b_midlip`` (FAP 5, positive up); 0 is the neutral face, whose lips touch
    (§ neutral face). FAPs not transmitted count as 0."""
    v = np.where(seq.mask[:, 2:5], seq.values[:, 2:5], 0).astype(np.int64)
    return v[:, 0] - v[:, 1] - v[:, 2]


def bilabial_segments(segments: Iterable[tuple[str, float, float]],
                      table: VisemeTable | None = None) -> list[tuple[float, float]]:
    """``(start, end)`` of the bilabial closures (viseme 1: p, b, m) in phone segments;
    touching bilabials (the /mp/ of "jump") are one closure."""
    table = table or viseme_table("en")
    out: list[tuple[float, float]] = []
    for phone, start, end in segments:
        if table.viseme(phone) != 1:
            continue
        if out and abs(out[-1][1] - start) < 1e-6:
            out[-1] = (out[-1][0], end)
        else:
            out.append((start, end))
    return out


def closure_hits(seq: FapSequence, closures: Iterable[tuple[float, float]],
                 closed_gap: int = CLOSED_GAP) -> np.ndarray:
    """Per closure ``(start, end)`` (s): whether some frame of ``seq`` whose interval
    ``[i/fps, (i+1)/fps)`` overlaps it has a :func:`lip_gap` ≤ ``closed_gap``."""
    gap = lip_gap(seq)
    fps = seq.frame_rate
    hits = []
    for start, end in closures:
        lo = max(0, int(np.floor(start * fps)))
        hi = min(len(gap), int(np.ceil(end * fps)))
        hits.append(bool(hi > lo and np.any(gap[lo:hi] <= closed_gap)))
    return np.asarray(hits, dtype=bool)
