"""Rate–distortion choice of a DCT segment's levels (encoder only, not normative).

The syntax (``dct.codec``) fixes the steps (DC ``Q``, AC ``Q/3``, ``Q = QP · fap_quant``)
but not which level the encoder sends for a coefficient: any level decodes. This module
picks, for every track, the levels minimising ``J = D + λ·R`` with the real code lengths
of ``dct.tables``:

* ``D`` is the squared error of the coefficients (FAPU²; the transform is orthonormal, so it
  is the squared error of the track's 16 values, Parseval);
* ``R`` is the bits of the track: DC (size coded in an intra segment, a ``DC_DIFF`` code
  against the previous segment's DC otherwise) and AC (``(run, level)`` codes, signs,
  escapes, end of block);
* the AC levels are chosen jointly by a trellis over the position of the last non-zero
  level (runs of zeros are what the code makes cheap), each non-zero level among the
  magnitudes from its rounded value down to 1; the DC among the rounded value, the values
  towards the prediction and the prediction itself.

One ``λ`` (FAPU² per bit) for all low-level FAPs minimises the bits at a given RMS over
them (the RMS of ``benchmarks/fap_rd.py``): bits go where they buy the most squared error.
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.fap.dct.tables import AC, DC_DIFF, END_OF_BLOCK, ESCAPE, ESCAPE_RUN_BITS, INTRA_DC
from mpeg4fa.fap.dct.transform import AC_DIVISOR, SEGMENT_LENGTH, reconstruct

__all__ = ["ac_bits", "choose_ac", "choose_dc", "choose_track", "dc_bits", "sized_bits"]

_AC_COUNT = SEGMENT_LENGTH - 1
_SIZE_LENGTH = np.array([INTRA_DC.code(c)[1] + c for c in range(len(INTRA_DC.symbols))],
                        dtype=np.int64)
_AC_ESCAPE = AC.code(ESCAPE)[1] + ESCAPE_RUN_BITS
_AC_EOB = AC.code(END_OF_BLOCK)[1]
_DC_ESCAPE = DC_DIFF.code(ESCAPE)[1]
#: Magnitudes with a precomputed cost row (larger ones are always escaped: MAX_DIRECT 31).
_TABLE_MAX = 64
#: Halvings of λ tried before plain rounding when a track misses its error bound.
_HALVINGS = 4


def sized_bits(value: int) -> int:
    """Bits of ``value`` size coded (INTRA_DC category and mantissa)."""
    return int(_SIZE_LENGTH[abs(int(value)).bit_length()])


def _ac_cost_table() -> np.ndarray:
    """``[run, m]``: bits of a non-zero AC level of magnitude ``m`` (0 < m < _TABLE_MAX)
    after ``run`` zeros, sign or escape included."""
    table = np.zeros((_AC_COUNT, _TABLE_MAX), dtype=np.int64)
    for run in range(_AC_COUNT):
        for m in range(1, _TABLE_MAX):
            code = AC.codes.get((run, m))
            table[run, m] = code[1] + 1 if code else _AC_ESCAPE + sized_bits(m)
    return table


_AC_COST = _ac_cost_table()


def _level_bits(runs: int, m: np.ndarray) -> np.ndarray:
    """``[run, i]``: bits of magnitudes ``m`` (≥ 1) after 0 .. ``runs`` - 1 zeros."""
    out = np.empty((runs, m.size), dtype=np.int64)
    small = m < _TABLE_MAX
    out[:, small] = _AC_COST[:runs, m[small]]
    big = m[~small]
    if big.size:  # always escaped: the cost does not depend on the run
        out[:, ~small] = _AC_ESCAPE + _SIZE_LENGTH[np.floor(np.log2(big)).astype(np.int64) + 1]
    return out


def ac_bits(ac_levels: np.ndarray) -> int:
    """Bits of one track's 15 AC levels in this syntax (codes, signs, escapes, EOB)."""
    levels = np.asarray(ac_levels, dtype=np.int64)
    nz = np.flatnonzero(levels)
    total, last = 0, -1
    for k in nz:
        run = int(k - last - 1)
        total += int(_level_bits(run + 1, np.array([abs(levels[k])]))[run, 0])
        last = int(k)
    return total if last == _AC_COUNT - 1 else total + _AC_EOB


def dc_bits(dc: int, previous: int | None) -> int:
    """Bits of a DC level: size coded in an intra segment (``previous`` None), else the
    difference to ``previous`` as a ``DC_DIFF`` code (and sign) or escaped."""
    if previous is None:
        return sized_bits(dc)
    diff = abs(int(dc) - int(previous))
    if diff in DC_DIFF:
        return DC_DIFF.code(diff)[1] + (1 if diff else 0)
    return _DC_ESCAPE + sized_bits(diff)


def _candidates(x: float) -> np.ndarray:
    """Magnitudes worth trying for a coefficient of ``|x|`` steps: every one from the
    rounded value down to 1 (at most the 24 largest, and below them the last magnitude of
    each escape size category: fewer bits, the error grows)."""
    top = int(np.floor(abs(x) + 0.5))
    if top == 0:
        return np.zeros(0, dtype=np.int64)
    near = np.arange(top, max(top - 24, 0), -1)
    cats = (1 << np.arange(top.bit_length())) - 1
    return np.unique(np.concatenate([near, cats[(cats > 0) & (cats < near[-1])]]))


def choose_ac(coeffs: np.ndarray, step: float, lam: float) -> np.ndarray:
    """The 15 AC levels of one track minimising ``Σ (c - level·step)² + lam · bits``.

    ``coeffs`` are the AC coefficients (FAPU), ``step`` the AC step (``Q/3``), ``lam`` in
    FAPU² per bit; ``lam`` = 0 gives plain rounding (half away from zero).
    """
    c = np.asarray(coeffs, dtype=np.float64)
    x = c / step
    if lam <= 0:
        return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)
    zero_d = c * c
    # zcum[i] = squared error of zeroing coefficients 0 .. i-1
    zcum = np.concatenate([[0.0], np.cumsum(zero_d)])
    cands = [_candidates(v) for v in x]
    dists = [(np.abs(c[k]) - m * step) ** 2 for k, m in enumerate(cands)]
    # best[j + 1]: least J of coefficients 0..j with j the last non-zero one (best[0]: none)
    best = np.full(_AC_COUNT + 1, np.inf)
    best[0] = 0.0
    back: list[tuple[int, int]] = [(-1, 0)] * (_AC_COUNT + 1)
    for k in range(_AC_COUNT):
        if not cands[k].size:
            continue
        # row r: the previous non-zero level at k - 1 - r (r zeros between), r = 0 .. k
        costs = dists[k][None, :] + lam * _level_bits(k + 1, cands[k])
        pick = np.argmin(costs, axis=1)
        prev = best[k::-1]  # best[k - r]
        totals = prev + zcum[k] - zcum[k::-1] + costs[np.arange(k + 1), pick]
        r = int(np.argmin(totals))
        if np.isfinite(totals[r]):
            best[k + 1] = totals[r]
            back[k + 1] = (k - 1 - r, int(cands[k][pick[r]]))
    ends = best + (zcum[-1] - zcum) + lam * _AC_EOB
    ends[-1] = best[-1]  # a last level at coefficient 15 needs no end of block
    levels = np.zeros(_AC_COUNT, dtype=np.int64)
    k = int(np.argmin(ends)) - 1
    while k >= 0:
        j, m = back[k + 1]
        levels[k] = m if c[k] >= 0 else -m
        k = j
    return levels


def choose_dc(coeff: float, step: float, lam: float, previous: int | None) -> int:
    """The DC level minimising ``(coeff - level·step)² + lam · dc_bits(level, previous)``
    (``previous``: the prediction in an inter segment, None in an intra segment)."""
    rounded = int(np.sign(coeff) * np.floor(abs(coeff) / step + 0.5))
    if lam <= 0:
        return rounded
    toward = rounded if previous is None else previous
    lo, hi = sorted((rounded, toward))
    span = range(lo, hi + 1) if hi - lo <= 40 else (*range(lo, lo + 20), *range(hi - 19, hi + 1))
    cands = {rounded - 1, rounded, rounded + 1, *span}
    if previous is None:
        cands |= {0}
    return min(sorted(cands), key=lambda v: (coeff - v * step) ** 2 + lam * dc_bits(v, previous))



def choose_track(values: np.ndarray, coeffs: np.ndarray, step: int, lam: float,
                 previous: int | None, max_error: float) -> np.ndarray:
    """The 16 levels of one track: DC and AC by ``lam`` (:func:`choose_dc`,
    :func:`choose_ac`), with ``lam`` halved until the decoded values are within
    ``max_error`` (FAPU, or units for blend/intensities) of ``values`` (the segment's
    frames); plain rounding if no halving gets there within a few tries."""
    levels = np.zeros(SEGMENT_LENGTH, dtype=np.int64)
    n = len(values)
    for _ in range(_HALVINGS):
        levels[0] = choose_dc(coeffs[0], float(step), lam, previous)
        levels[1:] = choose_ac(coeffs[1:], step / AC_DIVISOR, lam)
        if lam <= 0:
            return levels
        decoded = reconstruct(levels[None, :], np.array([step]))[0, :n]
        if np.abs(decoded - values).max() <= max_error:
            return levels
        lam /= 2
    return choose_track(values, coeffs, step, 0.0, previous, max_error)
