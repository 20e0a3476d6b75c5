"""The 16-point DCT of the FAP DCT mode, its quantiser and the exact integer inverse.

Facts §5: a segment is 16 frames; each parameter's 16 values get a DCT; the DC coefficient
is quantised with step Q and the AC coefficients with Q/3. The transform's scaling, the
rounding and the inverse are NOT FOUND; our choices (docs/formats/fap-dct.md §3):

* forward: the orthonormal DCT-II, ``X[k] = s(k) · Σ_n x[n] · cos(π(2n+1)k / 32)``,
  ``s(0) = 1/4``, ``s(k>0) = √2/4`` — quantisation error in the coefficients then equals the
  error in the FAP values (Parseval), so a step maps directly to an RMS error in FAPU;
* quantiser (encoder only, not normative): DC ``level = round(X[0] / Q)``, AC
  ``level = round(3·X[k] / Q)`` with rounding half away from zero and an optional dead zone;
* inverse (normative, bit exact): the basis rounded to 14 fractional bits
  (:data:`INT_BASIS`) and integer arithmetic only, so every decoder gets the same values.
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.errors import ParameterError

__all__ = ["AC_DIVISOR", "BASIS_BITS", "FLOAT_BASIS", "INT_BASIS", "SEGMENT_LENGTH", "forward",
           "pad_segment", "quantise", "reconstruct"]

#: Frames per DCT segment (facts §5, ``SEG_LENGTH``).
SEGMENT_LENGTH = 16
#: Fractional bits of :data:`INT_BASIS`.
BASIS_BITS = 14
#: AC steps are Q / AC_DIVISOR (facts §5: "AC step = Q/3").
AC_DIVISOR = 3


def _float_basis() -> np.ndarray:
    n = np.arange(SEGMENT_LENGTH)
    k = n[:, None]
    basis = np.cos(np.pi * (2 * n[None, :] + 1) * k / (2 * SEGMENT_LENGTH))
    scale = np.full(SEGMENT_LENGTH, np.sqrt(2.0 / SEGMENT_LENGTH))
    scale[0] = np.sqrt(1.0 / SEGMENT_LENGTH)
    return basis * scale[:, None]


#: Orthonormal DCT-II matrix, ``FLOAT_BASIS[k, n]`` (coefficient k, frame n).
FLOAT_BASIS: np.ndarray = _float_basis()
FLOAT_BASIS.setflags(write=False)
#: ``round(FLOAT_BASIS · 2^14)`` as int64: the normative inverse transform's matrix.
INT_BASIS: np.ndarray = np.round(FLOAT_BASIS * (1 << BASIS_BITS)).astype(np.int64)
INT_BASIS.setflags(write=False)


def pad_segment(values: np.ndarray) -> np.ndarray:
    """Extend ``(m, L)`` trajectories (L ≤ 16 frames) to 16 by holding the last value, as the
    encoder does for a short segment (the decoder drops the padded frames)."""
    values = np.asarray(values, dtype=np.float64)
    length = values.shape[-1]
    if not 1 <= length <= SEGMENT_LENGTH:
        raise ParameterError(f"segment length {length} outside 1..{SEGMENT_LENGTH}")
    if length == SEGMENT_LENGTH:
        return values
    tail = np.repeat(values[..., -1:], SEGMENT_LENGTH - length, axis=-1)
    return np.concatenate([values, tail], axis=-1)


def forward(values: np.ndarray) -> np.ndarray:
    """Orthonormal DCT-II of ``(m, 16)`` trajectories (FAPU) → ``(m, 16)`` coefficients."""
    return np.asarray(values, dtype=np.float64) @ FLOAT_BASIS.T


def _round_away(x: np.ndarray, dead_zone: float) -> np.ndarray:
    mag = np.floor(np.abs(x) + 0.5 - dead_zone)
    return (np.sign(x) * np.maximum(mag, 0.0)).astype(np.int64)


def quantise(coeffs: np.ndarray, steps: np.ndarray, *, ac_dead_zone: float = 0.0) -> np.ndarray:
    """Levels of ``(m, 16)`` coefficients for per-row DC steps ``steps`` (Q, FAPU).

    ``ac_dead_zone`` (0 ≤ dz < 0.5) widens the zero bin of the AC quantiser: a coefficient
    becomes ±1 only from ``(0.5 + dz)`` steps on (an encoder choice, not normative).
    """
    steps = np.asarray(steps, dtype=np.float64).reshape(-1, 1)
    coeffs = np.asarray(coeffs, dtype=np.float64)
    levels = np.empty(coeffs.shape, dtype=np.int64)
    levels[:, 0] = _round_away(coeffs[:, 0] / steps[:, 0], 0.0)
    levels[:, 1:] = _round_away(coeffs[:, 1:] * AC_DIVISOR / steps, ac_dead_zone)
    return levels


def reconstruct(levels: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The normative inverse: ``(m, 16)`` levels and per-row steps Q (positive integers) →
    ``(m, 16)`` int64 FAP values.

    ``E[0] = 3·level[0]·Q`` and ``E[k] = level[k]·Q`` are the dequantised coefficients times
    3; ``x[n] = ⌊(Σ_k E[k]·INT_BASIS[k, n] + 3·2^13) / (3·2^14)⌋`` (rounding half up).
    """
    levels = np.asarray(levels, dtype=np.int64)
    steps = np.asarray(steps, dtype=np.int64).reshape(-1, 1)
    scaled = levels * steps
    scaled[:, 0] *= AC_DIVISOR
    total = scaled @ INT_BASIS
    denom = AC_DIVISOR << BASIS_BITS
    return (total + denom // 2) // denom
