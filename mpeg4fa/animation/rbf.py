"""Radial-basis-function interpolation with an affine term (the paper's eq. 7).

Given n centres c_i (control points) with values d_i, the interpolant is

    f(x) = Σ_i w_i φ(‖x − c_i‖) + a_0 + a·x,        φ(r) = exp(−r / 64)   (r in mm)

with the n + d + 1 unknowns fixed by f(c_i) = d_i and the side conditions Σ w_i = 0,
Σ w_i c_i = 0 — for 3-D points the (n + 4) × (n + 4) linear system of eq. 7:

    [ Φ   P ] [w]   [d]
    [ Pᵀ  0 ] [a] = [0],      Φ_ij = φ(‖c_i − c_j‖),  P_i = [1, c_i].

The matrix depends only on the centres, so it is LU-factorised once (scipy.linalg) and the
map from control values to the values at a fixed set of evaluation points collapses into one
(m × n) matrix ``B``: per frame the work is the product ``B @ D``. ``B`` is rounded to a
2⁻³⁰ grid so that last-bit differences between LAPACK builds almost never reach the result,
and :func:`apply` multiplies in a fixed summation order (numba), so a frame is reproducible
bit for bit on every machine (docs/conformance.md, animation section).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg

from mpeg4fa.errors import AnimationError

__all__ = ["PHI_RADIUS", "RbfSystem", "apply", "phi", "warp"]

#: The radius of φ(r) = exp(−r / PHI_RADIUS), mm (the paper's constant).
PHI_RADIUS = 64.0
_B_GRID = 2.0**30


def phi(r: np.ndarray) -> np.ndarray:
    """The basis function φ(r) = e^(−r/64), r in mm."""
    return np.exp(-np.asarray(r, dtype=np.float64) / PHI_RADIUS)


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    diff = a[:, None, :] - b[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _affine(points: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones(len(points)), points])


@dataclass
class RbfSystem:
    """The factorised system of eq. 7 for one set of centres (n, d)."""

    centres: np.ndarray
    lu: np.ndarray
    piv: np.ndarray

    @classmethod
    def fit(cls, centres: np.ndarray) -> RbfSystem:
        """Build and LU-factorise the (n + d + 1) system; ValueError if it is singular
        (e.g. two coincident centres)."""
        c = np.asarray(centres, dtype=np.float64)
        n, d = c.shape
        a = np.zeros((n + d + 1, n + d + 1))
        a[:n, :n] = phi(_distances(c, c))
        p = _affine(c)
        a[:n, n:] = p
        a[n:, :n] = p.T
        lu, piv = scipy.linalg.lu_factor(a, check_finite=True)
        diag = np.abs(np.diag(lu))
        if not diag.min() > 1e-10 * diag.max():
            raise AnimationError("RBF system is singular: coincident or degenerate centres")
        return cls(c, lu, piv)

    @property
    def size(self) -> int:
        return len(self.lu)

    def coefficients(self, values: np.ndarray) -> np.ndarray:
        """(n + d + 1, k) weights w and affine part a for values (n, k) at the centres."""
        v = np.asarray(values, dtype=np.float64)
        rhs = np.zeros((self.size, v.shape[1]))
        rhs[:len(self.centres)] = v
        return scipy.linalg.lu_solve((self.lu, self.piv), rhs)

    def evaluate(self, coefficients: np.ndarray, points: np.ndarray) -> np.ndarray:
        """f at ``points`` (m, d) for :meth:`coefficients` output."""
        p = np.asarray(points, dtype=np.float64)
        e = np.hstack([phi(_distances(p, self.centres)), _affine(p)])
        return e @ coefficients

    def influence(self, points: np.ndarray) -> np.ndarray:
        """(m, n) matrix B with f(points) = B @ values for any values at the centres."""
        p = np.asarray(points, dtype=np.float64)
        e = np.hstack([phi(_distances(p, self.centres)), _affine(p)])
        # the system matrix is symmetric, so (E A⁻¹)ᵀ = A⁻¹ Eᵀ
        b = scipy.linalg.lu_solve((self.lu, self.piv), e.T)[:len(self.centres)].T
        return np.rint(b * _B_GRID) / _B_GRID


@numba.njit(cache=True)
def apply(b: np.ndarray, values: np.ndarray) -> np.ndarray:
    """B @ values in a fixed summation order (float64, j ascending), the per-frame product."""
    m, n = b.shape
    k = values.shape[1]
    vt = np.ascontiguousarray(values.T)
    out = np.empty((m, k))
    for i in range(m):
        for c in range(k):
            acc = 0.0
            for j in range(n):
                acc += b[i, j] * vt[c, j]
            out[i, c] = acc
    return out


def warp(source: np.ndarray, target: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Move ``points`` by the RBF interpolant of the displacements source → target."""
    s = np.asarray(source, dtype=np.float64)
    system = RbfSystem.fit(s)
    coeff = system.coefficients(np.asarray(target, dtype=np.float64) - s)
    p = np.asarray(points, dtype=np.float64)
    return p + system.evaluate(coeff, p)
