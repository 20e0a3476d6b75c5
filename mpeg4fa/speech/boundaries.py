"""Timing corrections of viseme segments after recognition or alignment.

pocketsphinx places boundaries on a 10 ms grid, every phone lasts at least three frames
(one per HMM state) and its models are trained on other voices, so boundaries come out
biased per class and jittered by a frame or two. :func:`shift_boundaries` removes the
systematic bias — a constant shift per pair of visemes, from the tables of
:func:`timing_table`, fitted on a training set of other espeak-ng voices and sentences than
the test set's (``benchmarks/lipsync.py --fit``; our choice, measured there); the jitter is
left to :mod:`mpeg4fa.speech.boundary_model`, which reads the acoustics this module
describes (:func:`log_bands`, :func:`spectral_flux`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import cache
from importlib import resources

import numpy as np

from mpeg4fa.errors import ParameterError, UnknownNameError
from mpeg4fa.speech.coarticulation import VisemeSegment

__all__ = ["FLUX_BANDS", "FLUX_FLOOR", "FLUX_HOP", "FLUX_WINDOW", "STEPS", "TIMING_FILE",
           "band_flux", "enabled_steps", "log_bands", "shift_boundaries", "spectral_flux",
           "timing_table"]

#: The fitted shift tables (``benchmarks/lipsync.py --fit`` writes it).
TIMING_FILE = "data/lipsync/timing.json"

#: Spectral-flux analysis: 20 ms Hann windows every 5 ms, 24 linear bands, at 16 kHz.
FLUX_HOP, FLUX_WINDOW, FLUX_BANDS = 80, 320, 24
#: Band energies are floored 60 dB below the loudest band, so that leakage at a window's
#: tapered edge does not count as a change.
FLUX_FLOOR = 1e-6


#: The timing steps, in the order they apply: the pair shift (:func:`shift_boundaries`),
#: then the boundary network (:mod:`mpeg4fa.speech.boundary_model`; fitted on what the
#: enabled shift, or no shift, leaves), then (recognised kind, offline) the frame classifier
#: (:mod:`mpeg4fa.speech.frame_classifier`; fitted on what the steps before it leave).
STEPS = ("shift", "network", "classifier")


@cache
def _timing_data() -> dict:
    return json.loads(resources.files("mpeg4fa").joinpath(TIMING_FILE).read_text())


def enabled_steps(kind: str) -> tuple[str, ...]:
    """The timing steps of :data:`STEPS` on for ``kind`` (``"recognised"``/``"aligned"``):
    those the leave-one-voice-out evaluation found to raise the accuracy on voices and
    sentences they were not fitted on (``enabled`` in the timing file; our choice,
    measured by ``benchmarks/lipsync.py --part voices``)."""
    try:
        steps = tuple(_timing_data()["enabled"][kind])
    except KeyError:
        raise UnknownNameError(f"no enabled timing steps {kind!r} in {TIMING_FILE}") from None
    if steps != tuple(step for step in STEPS if step in steps):
        raise ParameterError(f"{TIMING_FILE}: enabled steps {list(steps)} of {kind!r} are not "
                             f"some of {list(STEPS)} in that order")
    return steps


@cache
def timing_table(kind: str) -> np.ndarray:
    """The 15 × 15 boundary shifts (s) for ``kind`` ``"recognised"`` (phones from the audio
    alone) or ``"aligned"`` (forced alignment): row = viseme left, column = viseme entered."""
    try:
        table = np.asarray(_timing_data()["shift_ms"][kind], dtype=np.float64) / 1000.0
    except KeyError:
        raise UnknownNameError(f"no boundary-shift table {kind!r} in {TIMING_FILE}") from None
    if table.shape != (15, 15):
        raise ParameterError(f"{TIMING_FILE}: table {kind!r} has shape {table.shape}, not 15 × 15")
    table.flags.writeable = False
    return table


def shift_boundaries(segs: Sequence[VisemeSegment], shift: np.ndarray,
                     min_duration: float = 0.01) -> list[VisemeSegment]:
    """Move every boundary between touching segments by ``shift[u, v]`` seconds, ``u`` being
    the viseme left and ``v`` the one entered there (positive: later), keeping each segment
    ≥ ``min_duration``; ``shift`` as :func:`timing_table` gives it."""
    out = list(segs)
    for k in range(1, len(out)):
        prev, cur = out[k - 1], out[k]
        if abs(cur.start - prev.end) > 1e-6:
            continue
        b = cur.start + shift[prev.viseme, cur.viseme]
        b = min(max(b, prev.start + min_duration), cur.end - min_duration)
        if b <= prev.start or b >= cur.end:
            continue
        out[k - 1] = VisemeSegment(prev.viseme, prev.start, b)
        out[k] = VisemeSegment(cur.viseme, b, cur.end)
    return out


def log_bands(samples: np.ndarray) -> np.ndarray:
    """Log10 energies ``(n, FLUX_BANDS)`` of 20 ms Hann windows centred at ``i × 5 ms`` of
    16 kHz samples (floored :data:`FLUX_FLOOR` below the loudest band)."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x) // FLUX_HOP
    if n == 0:
        return np.zeros((0, FLUX_BANDS))
    padded = np.concatenate([np.zeros(FLUX_WINDOW // 2), x, np.zeros(FLUX_WINDOW)])
    frames = np.lib.stride_tricks.sliding_window_view(padded, FLUX_WINDOW)[::FLUX_HOP][:n]
    power = np.abs(np.fft.rfft(frames * np.hanning(FLUX_WINDOW), axis=1)) ** 2
    edges = np.linspace(1, power.shape[1], FLUX_BANDS + 1).astype(int)
    bands = np.add.reduceat(power, edges[:-1], axis=1)
    return np.log10(bands + FLUX_FLOOR * bands.max() + 1e-12)


def spectral_flux(samples: np.ndarray) -> np.ndarray:
    """Spectral change at ``i × 5 ms`` of 16 kHz samples (:func:`band_flux` of
    :func:`log_bands`)."""
    return band_flux(log_bands(samples))


def band_flux(logs: np.ndarray) -> np.ndarray:
    """Spectral change per row of :func:`log_bands` output: the distance between the log
    band energies of the windows 5 ms before and 5 ms after (0 at either end)."""
    n = len(logs)
    if n < 3:
        return np.zeros(n)
    flux = np.zeros(n)
    flux[1:-1] = np.sqrt(np.sum((logs[2:] - logs[:-2]) ** 2, axis=1))
    return flux
