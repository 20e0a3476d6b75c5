"""Timing corrections of viseme segments after recognition or alignment.

pocketsphinx places boundaries on a 10 ms grid, every phone lasts at least three frames
(one per HMM state) and its models are trained on other voices, so boundaries come out
biased per class and jittered by a frame or two. Two corrections, both our choice
(measured in ``benchmarks/lipsync.py``):

* :func:`shift_boundaries` — a constant shift per entered viseme (systematic bias);
* :func:`refine_boundaries` — each boundary moves to the largest spectral change
  (:func:`spectral_flux`) within ±20 ms (at most a third of either neighbour), the classic
  post-alignment boundary refinement.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mpeg4fa.speech.coarticulation import VisemeSegment

#: Spectral-flux analysis: 20 ms Hann windows every 5 ms, 24 linear bands, at 16 kHz.
FLUX_HOP, FLUX_WINDOW, FLUX_BANDS = 80, 320, 24
#: Band energies are floored 60 dB below the loudest band, so that leakage at a window's
#: tapered edge does not count as a change.
FLUX_FLOOR = 1e-6
#: Largest distance (s) a boundary moves in :func:`refine_boundaries`.
REFINE_WINDOW = 0.02


def shift_boundaries(segs: Sequence[VisemeSegment], shift: Sequence[float],
                     min_duration: float = 0.01) -> list[VisemeSegment]:
    """Move every boundary between touching segments by ``shift[v]`` seconds, ``v`` being
    the viseme entered there (positive: later), keeping each segment ≥ ``min_duration``.

    The tables used by the pipeline are :data:`mpeg4fa.speech.lipsync.RECOGNISED_SHIFT` and
    :data:`~mpeg4fa.speech.lipsync.ALIGNED_SHIFT`.
    """
    out = list(segs)
    for k in range(1, len(out)):
        prev, cur = out[k - 1], out[k]
        if abs(cur.start - prev.end) > 1e-6:
            continue
        b = cur.start + shift[cur.viseme]
        b = min(max(b, prev.start + min_duration), cur.end - min_duration)
        if b <= prev.start or b >= cur.end:
            continue
        out[k - 1] = VisemeSegment(prev.viseme, prev.start, b)
        out[k] = VisemeSegment(cur.viseme, b, cur.end)
    return out


def spectral_flux(samples: np.ndarray) -> np.ndarray:
    """Spectral change at ``i × 5 ms`` of 16 kHz samples: the distance between the log band
    energies of the windows centred 5 ms before and 5 ms after (one value per hop)."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x) // FLUX_HOP
    if n < 3:
        return np.zeros(n)
    padded = np.concatenate([np.zeros(FLUX_WINDOW // 2), x, np.zeros(FLUX_WINDOW)])
    frames = np.lib.stride_tricks.sliding_window_view(padded, FLUX_WINDOW)[::FLUX_HOP][:n]
    power = np.abs(np.fft.rfft(frames * np.hanning(FLUX_WINDOW), axis=1)) ** 2
    edges = np.linspace(1, power.shape[1], FLUX_BANDS + 1).astype(int)
    bands = np.add.reduceat(power, edges[:-1], axis=1)
    logs = np.log10(bands + FLUX_FLOOR * bands.max() + 1e-12)
    flux = np.zeros(n)
    flux[1:-1] = np.sqrt(np.sum((logs[2:] - logs[:-2]) ** 2, axis=1))
    return flux


def refine_boundaries(segs: Sequence[VisemeSegment], flux: np.ndarray, *,
                      flux_start: float = 0.0, window: float = REFINE_WINDOW,
                      sample_rate: int = 16000) -> list[VisemeSegment]:
    """Move each boundary between touching segments to the peak of ``flux`` (from
    :func:`spectral_flux`; ``flux[0]`` at ``flux_start`` s) within ±``window`` s, at most a
    third of either neighbour's duration; boundaries outside the flux range stay."""
    out = list(segs)
    step = FLUX_HOP / sample_rate
    for k in range(1, len(out)):
        prev, cur = out[k - 1], out[k]
        if abs(cur.start - prev.end) > 1e-6:
            continue
        w = min(window, (prev.end - prev.start) / 3, (cur.end - cur.start) / 3)
        lo = int(np.ceil((cur.start - w - flux_start) / step))
        hi = int(np.floor((cur.start + w - flux_start) / step))
        if lo < 0 or hi >= len(flux) or hi <= lo:
            continue
        b = flux_start + (lo + int(np.argmax(flux[lo:hi + 1]))) * step
        out[k - 1] = VisemeSegment(prev.viseme, prev.start, b)
        out[k] = VisemeSegment(cur.viseme, b, cur.end)
    return out
