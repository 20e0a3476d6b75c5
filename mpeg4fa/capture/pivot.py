"""The rotation pivot of the head (the paper's eq. 4, our reconstruction; see
``docs/capture.md``).

Model: a reference marker with head-frame position ``q_i`` (the reference frame's pose)
appears in frame ``k`` at ``p_ki = R_k (q_i - c) + c + T_k``: a rotation about the pivot
``c`` plus a small translation ``T_k``. Given the per-frame rotations, the pivot minimises

    E(c) = 1/S Σ_k Σ_i w_ki [ w1 · l_i² · θ_ki² + w2 · (|p_ki - c| - l_i)² ] + w3 · C · |c - o|²

with ``l_i = |q_i - c|`` (edge length from the pivot), ``θ_ki`` the angle between the edge
``p_ki - c`` seen in frame ``k`` and the rotated reference edge ``R_k (q_i - c)`` (angle
variation, weighted by ``l`` so that it is an arc length in mm), ``|p_ki - c| - l_i`` the
edge-length variation, ``o`` the origin of the pull (the pivot guess) and ``S = Σ w``.
Both data terms vanish at the true pivot when ``T_k = 0``; the pull only decides the
direction the data leave free (rotation about a single axis).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PivotWeights:
    """Weights of eq. 4: ``w1`` angle term, ``w2`` edge-length term, ``w3`` pull; ``C``
    scales the pull (1/mm²·mm² = dimensionless per mm² of offset)."""

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0
    C: float = 1e-6


@dataclass
class PivotResult:
    pivot: np.ndarray          # (3,) mm, capture coordinates
    cost: float                # E at the pivot, mm²
    iterations: int
    converged: bool


def _cost_grad_py(c, q, p, r, w, w1, w2, pull, origin):  # pragma: no cover - compiled
    n, m = w.shape
    total = 0.0
    g = np.zeros(3)
    s_w = 0.0
    for i in range(m):
        a0 = q[i, 0] - c[0]
        a1 = q[i, 1] - c[1]
        a2 = q[i, 2] - c[2]
        l2 = a0 * a0 + a1 * a1 + a2 * a2
        li = np.sqrt(l2)
        if li < 1e-12:
            continue
        for k in range(n):
            wk = w[k, i]
            if wk <= 0.0:
                continue
            s_w += wk
            b0 = p[k, i, 0] - c[0]
            b1 = p[k, i, 1] - c[1]
            b2 = p[k, i, 2] - c[2]
            bl = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            if bl < 1e-12:
                continue
            rr = r[k]
            r0 = rr[0, 0] * a0 + rr[0, 1] * a1 + rr[0, 2] * a2
            r1 = rr[1, 0] * a0 + rr[1, 1] * a1 + rr[1, 2] * a2
            r2 = rr[2, 0] * a0 + rr[2, 1] * a1 + rr[2, 2] * a2
            bh0, bh1, bh2 = b0 / bl, b1 / bl, b2 / bl
            rh0, rh1, rh2 = r0 / li, r1 / li, r2 / li
            cos_t = bh0 * rh0 + bh1 * rh1 + bh2 * rh2
            x0 = bh1 * rh2 - bh2 * rh1
            x1 = bh2 * rh0 - bh0 * rh2
            x2 = bh0 * rh1 - bh1 * rh0
            sin_t = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            theta = np.arctan2(sin_t, cos_t)
            s = theta / sin_t if sin_t > 1e-12 else 1.0
            e = bl - li
            total += wk * (w1 * l2 * theta * theta + w2 * e * e)
            # θ∇θ = s [(r̂ - cosθ b̂)/|b| + Rᵀ (b̂ - cosθ r̂)/|r|]
            u0 = (rh0 - cos_t * bh0) / bl
            u1 = (rh1 - cos_t * bh1) / bl
            u2 = (rh2 - cos_t * bh2) / bl
            v0 = (bh0 - cos_t * rh0) / li
            v1 = (bh1 - cos_t * rh1) / li
            v2 = (bh2 - cos_t * rh2) / li
            tg0 = s * (u0 + rr[0, 0] * v0 + rr[1, 0] * v1 + rr[2, 0] * v2)
            tg1 = s * (u1 + rr[0, 1] * v0 + rr[1, 1] * v1 + rr[2, 1] * v2)
            tg2 = s * (u2 + rr[0, 2] * v0 + rr[1, 2] * v1 + rr[2, 2] * v2)
            th2 = theta * theta
            g[0] += wk * (w1 * (-2.0 * th2 * a0 + 2.0 * l2 * tg0) + w2 * 2.0 * e * (a0 / li - bh0))
            g[1] += wk * (w1 * (-2.0 * th2 * a1 + 2.0 * l2 * tg1) + w2 * 2.0 * e * (a1 / li - bh1))
            g[2] += wk * (w1 * (-2.0 * th2 * a2 + 2.0 * l2 * tg2) + w2 * 2.0 * e * (a2 / li - bh2))
    if s_w > 0.0:
        total /= s_w
        g /= s_w
    d0, d1, d2 = c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]
    total += pull * (d0 * d0 + d1 * d1 + d2 * d2)
    g[0] += 2.0 * pull * d0
    g[1] += 2.0 * pull * d1
    g[2] += 2.0 * pull * d2
    return total, g


@functools.cache
def _kernel():
    """eq. 4's cost and gradient compiled by numba (imported here, not at module top, so
    that the CLI starts without it)."""
    import numba

    return numba.njit(cache=True)(_cost_grad_py)


def _cost_grad(c, q, p, r, w, w1, w2, pull, origin):
    return _kernel()(c, q, p, r, w, w1, w2, pull, origin)


def pivot_cost(c: np.ndarray, q: np.ndarray, p: np.ndarray, r: np.ndarray, w: np.ndarray,
               origin: np.ndarray, weights: PivotWeights = PivotWeights()
               ) -> tuple[float, np.ndarray]:
    """Eq. 4 and its gradient at ``c``: ``q`` ``(m, 3)`` reference-pose markers, ``p``
    ``(n, m, 3)`` observed (NaN allowed where ``w`` is 0), ``r`` ``(n, 3, 3)``, ``w``
    ``(n, m)``."""
    p = np.nan_to_num(np.ascontiguousarray(p, dtype=np.float64))
    cost, grad = _cost_grad(np.asarray(c, dtype=np.float64), np.ascontiguousarray(q, float),
                            p, np.ascontiguousarray(r, float),
                            np.ascontiguousarray(w, float), weights.w1, weights.w2,
                            weights.w3 * weights.C, np.asarray(origin, dtype=np.float64))
    return float(cost), grad


def estimate_pivot(q: np.ndarray, p: np.ndarray, r: np.ndarray, w: np.ndarray,
                   origin: np.ndarray, start: np.ndarray | None = None,
                   weights: PivotWeights = PivotWeights(), *, optimizer: str = "gd",
                   tol: float = 1e-6, gtol: float = 1e-6, max_iter: int = 5000) -> PivotResult:
    """Minimise eq. 4 from ``start`` (default ``origin``).

    ``optimizer="gd"``: gradient descent with Barzilai–Borwein steps and Armijo
    backtracking, stopping when a step moves the pivot by less than ``tol`` mm and the
    gradient norm is below ``gtol`` (mm); a small step alone is no proof of convergence
    along the flat directions of eq. 4;
    ``"scipy"``: ``scipy.optimize.minimize`` (L-BFGS-B) with the same cost and gradient.
    """
    p = np.nan_to_num(np.ascontiguousarray(p, dtype=np.float64))
    q = np.ascontiguousarray(q, dtype=np.float64)
    r = np.ascontiguousarray(r, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64)
    pull = weights.w3 * weights.C

    def f(c: np.ndarray) -> tuple[float, np.ndarray]:
        return _cost_grad(c, q, p, r, w, weights.w1, weights.w2, pull, origin)

    c = np.array(origin if start is None else start, dtype=np.float64)
    if optimizer == "scipy":
        from scipy.optimize import minimize

        res = minimize(f, c, jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "ftol": 1e-15, "gtol": 1e-12})
        return PivotResult(np.asarray(res.x), float(res.fun), int(res.nit), bool(res.success))
    if optimizer != "gd":
        raise ValueError(f"optimizer must be 'gd' or 'scipy', not {optimizer!r}")
    cost, g = f(c)
    step = 1.0
    for it in range(1, max_iter + 1):
        gg = float(g @ g)
        if gg == 0.0:
            return PivotResult(c, cost, it - 1, True)
        while True:   # Armijo backtracking on the BB step
            c_new = c - step * g
            cost_new, g_new = f(c_new)
            if cost_new <= cost - 1e-4 * step * gg:
                break
            step *= 0.5
            if step < 1e-14:    # no descent left at floating-point precision: stationary
                return PivotResult(c, float(cost), it, True)
        dc, dg = c_new - c, g_new - g
        moved = float(np.sqrt(dc @ dc))
        c, cost, g = c_new, cost_new, g_new
        if moved < tol and float(np.sqrt(g @ g)) < gtol:
            return PivotResult(c, float(cost), it, True)
        curv = float(dc @ dg)
        step = float(dc @ dc) / curv if curv > 0 else step * 2.0
    return PivotResult(c, float(cost), max_iter, False)
