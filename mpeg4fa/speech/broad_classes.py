"""Broad mouth classes: the language-independent audio-only fallback (issue 17, item 3).

Without a transcript in a language other than English, the English phone recogniser's
visemes are a guess at the other language's sounds; what it tells reliably is whether the
mouth is shut, open, rounded or spread. The fallback keeps that much: each recognised
viseme becomes its class (:data:`VISEME_CLASS`) and the class's representative viseme
(:data:`CLASS_VISEME`), so the face shows the broad shape without claiming a phoneme.
Our choices (``docs/lipsync-languages.md``): the classes by the lips' shape in the MPEG-4
viseme key frames — *closed* p b m and the lip-to-teeth f v; *rounded* the protruded or
rounded ch/sh, r, o and u; *spread* th, s z, e and i (teeth close, lips drawn back); *open*
t d, k g, n l and a (jaw open, lips neutral) — plus silence.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mpeg4fa.speech.coarticulation import VisemeSegment

__all__ = ["CLASSES", "CLASS_VISEME", "VISEME_CLASS", "broad_segments", "class_accuracy",
           "classes_of"]

#: Class names; a class is its index.
CLASSES = ("silence", "closed", "open", "rounded", "spread")

#: Viseme (0..14) → class index.
VISEME_CLASS = {0: 0, 1: 1, 2: 1, 4: 2, 5: 2, 8: 2, 10: 2, 6: 3, 9: 3, 13: 3, 14: 3,
                3: 4, 7: 4, 11: 4, 12: 4}

#: Class → the viseme shown for it (our choice: the class's most open, clearest shape —
#: p b m, a, u, i).
CLASS_VISEME = {0: 0, 1: 1, 2: 10, 3: 14, 4: 12}

_LOOKUP = np.array([VISEME_CLASS[v] for v in range(15)], dtype=np.int8)


def classes_of(visemes: np.ndarray) -> np.ndarray:
    """The class index of every viseme of an array."""
    return _LOOKUP[np.asarray(visemes, dtype=np.int64)]


def broad_segments(segs: Sequence[VisemeSegment]) -> list[VisemeSegment]:
    """Viseme segments as their classes' representative visemes, neighbours of one class
    merged."""
    out: list[VisemeSegment] = []
    for s in segs:
        v = CLASS_VISEME[VISEME_CLASS[s.viseme]]
        if out and out[-1].viseme == v and abs(out[-1].end - s.start) < 1e-9:
            out[-1] = VisemeSegment(v, out[-1].start, s.end)
        else:
            out.append(VisemeSegment(v, s.start, s.end))
    return out


def class_accuracy(predicted: np.ndarray, truth: np.ndarray) -> float:
    """Share of frames whose predicted viseme is in the true viseme's class (frames past the
    shorter of the two count as silence predicted, as in the viseme scoring)."""
    truth = np.asarray(truth)
    pred = np.zeros(len(truth), dtype=np.int64)
    n = min(len(truth), len(predicted))
    pred[:n] = np.asarray(predicted)[:n]
    if not len(truth):
        return 1.0
    return float(np.mean(classes_of(pred) == classes_of(truth)))
