"""The numba kernels of eq. 4 (``capture.pivot``): imported only when a pivot is estimated,
so that the command line starts without numba."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _unit_angle(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """cos, sin and angle between two unit vectors (atan2 form: accurate near 0 and π)."""
    cos_t = a0 * b0 + a1 * b1 + a2 * b2
    x0 = a1 * b2 - a2 * b1
    x1 = a2 * b0 - a0 * b2
    x2 = a0 * b1 - a1 * b0
    sin_t = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    return cos_t, sin_t, np.arctan2(sin_t, cos_t)


@numba.njit(cache=True)
def _cost_grad(c, q, p, r, w, w1, w2, pull, origin):  # pragma: no cover - compiled
    """Our eq. 4, its gradient and its Gauss–Newton matrix ``2 Σ w ∇ρ ∇ρᵀ`` (the residuals
    ``ρ = l θ`` and ``|p − c| − l``), for the Newton-type search."""
    n, m = w.shape
    total = 0.0
    g = np.zeros(3)
    h = np.zeros((3, 3))
    s_w = 0.0
    a = np.empty((m, 3))           # reference edges q_i − c and their lengths, once per call
    la = np.empty(m)
    for i in range(m):
        a[i, 0], a[i, 1], a[i, 2] = q[i, 0] - c[0], q[i, 1] - c[1], q[i, 2] - c[2]
        la[i] = np.sqrt(a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2])
    for k in range(n):             # frame by frame: p[k] and r[k] are contiguous
        rr = r[k]
        for i in range(m):
            wk = w[k, i]
            li = la[i]
            if wk <= 0.0 or li < 1e-12:
                continue
            s_w += wk
            a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
            b0 = p[k, i, 0] - c[0]
            b1 = p[k, i, 1] - c[1]
            b2 = p[k, i, 2] - c[2]
            bl = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            if bl < 1e-12:
                continue
            r0 = rr[0, 0] * a0 + rr[0, 1] * a1 + rr[0, 2] * a2
            r1 = rr[1, 0] * a0 + rr[1, 1] * a1 + rr[1, 2] * a2
            r2 = rr[2, 0] * a0 + rr[2, 1] * a1 + rr[2, 2] * a2
            bh0, bh1, bh2 = b0 / bl, b1 / bl, b2 / bl
            rh0, rh1, rh2 = r0 / li, r1 / li, r2 / li
            cos_t, sin_t, theta = _unit_angle(bh0, bh1, bh2, rh0, rh1, rh2)
            e = bl - li
            total += wk * (w1 * li * li * theta * theta + w2 * e * e)
            # ∇θ = [(r̂ − cosθ b̂)/|b| + Rᵀ (b̂ − cosθ r̂)/|r|] / sinθ (taken as 0 where θ = 0,
            # where θ² has no slope), ∇l = −a/l, ∇e = a/l − b̂
            u0 = (rh0 - cos_t * bh0) / bl
            u1 = (rh1 - cos_t * bh1) / bl
            u2 = (rh2 - cos_t * bh2) / bl
            v0 = (bh0 - cos_t * rh0) / li
            v1 = (bh1 - cos_t * rh1) / li
            v2 = (bh2 - cos_t * rh2) / li
            s = 1.0 / sin_t if sin_t > 1e-12 else 0.0
            t0 = s * (u0 + rr[0, 0] * v0 + rr[1, 0] * v1 + rr[2, 0] * v2)
            t1 = s * (u1 + rr[0, 1] * v0 + rr[1, 1] * v1 + rr[2, 1] * v2)
            t2 = s * (u2 + rr[0, 2] * v0 + rr[1, 2] * v1 + rr[2, 2] * v2)
            # ρ1 = l θ: ∇ρ1 = θ ∇l + l ∇θ; ρ2 = e
            j0 = -theta * a0 / li + li * t0
            j1 = -theta * a1 / li + li * t1
            j2 = -theta * a2 / li + li * t2
            e0, e1, e2 = a0 / li - bh0, a1 / li - bh1, a2 / li - bh2
            f1 = 2.0 * wk * w1
            f2 = 2.0 * wk * w2
            rho = li * theta
            g[0] += f1 * rho * j0 + f2 * e * e0
            g[1] += f1 * rho * j1 + f2 * e * e1
            g[2] += f1 * rho * j2 + f2 * e * e2
            h[0, 0] += f1 * j0 * j0 + f2 * e0 * e0
            h[0, 1] += f1 * j0 * j1 + f2 * e0 * e1
            h[0, 2] += f1 * j0 * j2 + f2 * e0 * e2
            h[1, 1] += f1 * j1 * j1 + f2 * e1 * e1
            h[1, 2] += f1 * j1 * j2 + f2 * e1 * e2
            h[2, 2] += f1 * j2 * j2 + f2 * e2 * e2
    if s_w > 0.0:
        total /= s_w
        g /= s_w
        h /= s_w
    h[1, 0], h[2, 0], h[2, 1] = h[0, 1], h[0, 2], h[1, 2]
    d0, d1, d2 = c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]
    total += pull * (d0 * d0 + d1 * d1 + d2 * d2)
    g[0] += 2.0 * pull * d0
    g[1] += 2.0 * pull * d1
    g[2] += 2.0 * pull * d2
    for i in range(3):
        h[i, i] += 2.0 * pull
    return total, g, h


@numba.njit(cache=True, inline="always")
def _angle_grad(ah0, ah1, ah2, la, bh0, bh1, bh2, lb):  # pragma: no cover - compiled
    """Angle between ``a`` and ``b`` (given as unit vectors and lengths) and the sum of its
    gradients with respect to ``a`` and ``b`` (scalars: no allocation in the inner loop)."""
    cos_t, sin_t, theta = _unit_angle(ah0, ah1, ah2, bh0, bh1, bh2)
    s = 1.0 / max(sin_t, 1e-12)
    # dθ/da = −(b̂ − cosθ â) / (|a| sinθ), dθ/db = −(â − cosθ b̂) / (|b| sinθ)
    g0 = -s * ((bh0 - cos_t * ah0) / la + (ah0 - cos_t * bh0) / lb)
    g1 = -s * ((bh1 - cos_t * ah1) / la + (ah1 - cos_t * bh1) / lb)
    g2 = -s * ((bh2 - cos_t * ah2) / la + (ah2 - cos_t * bh2) / lb)
    return theta, g0, g1, g2


@numba.njit(cache=True)
def _edges(x, c, unit, length):  # pragma: no cover - compiled
    """Unit vectors ``(x_j − c)/|x_j − c|`` and lengths of the edges from the pivot, once per
    frame: each serves the length term and two angles."""
    for j in range(x.shape[0]):
        e0, e1, e2 = x[j, 0] - c[0], x[j, 1] - c[1], x[j, 2] - c[2]
        lj = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        length[j] = lj
        unit[j, 0], unit[j, 1], unit[j, 2] = e0 / lj, e1 / lj, e2 / lj


@numba.njit(cache=True, inline="always")
def _outer(h, f, x0, x1, x2):  # pragma: no cover - compiled
    """``h += f · x xᵀ`` on the upper triangle (the caller mirrors it)."""
    h[0, 0] += f * x0 * x0
    h[0, 1] += f * x0 * x1
    h[0, 2] += f * x0 * x2
    h[1, 1] += f * x1 * x1
    h[1, 2] += f * x1 * x2
    h[2, 2] += f * x2 * x2


@numba.njit(cache=True)
def _paper(c, q, p, w, w1l, w2, pull, eps_a, eps_l, origin):  # pragma: no cover - compiled
    """The paper's eq. 4 (smoothed |·|), its gradient and its IRLS matrix
    ``Σ w ∇d ∇dᵀ / sqrt(d² + ε²)`` (the curvature of the quadratic that majorises each
    smoothed |d| at the current point, as in Weiszfeld's algorithm), for the Newton-type
    search."""
    n, m = w.shape
    # the reference frame's edges, angles and angle gradients (fixed for this c)
    ua = np.empty((m, 3))
    l0 = np.empty(m)
    _edges(q, c, ua, l0)
    th0 = np.empty(m)
    h = np.empty((m, 3))
    for j in range(m):
        j2 = (j + 1) % m
        th0[j], h[j, 0], h[j, 1], h[j, 2] = _angle_grad(
            ua[j, 0], ua[j, 1], ua[j, 2], l0[j], ua[j2, 0], ua[j2, 1], ua[j2, 2], l0[j2])
    ub = np.empty((m, 3))
    lb = np.empty(m)
    g_a = np.zeros(3)
    g_l = np.zeros(3)
    h_a = np.zeros((3, 3))
    h_l = np.zeros((3, 3))
    ang = 0.0
    lng = 0.0
    s_a = 0.0
    s_l = 0.0
    for i in range(n):      # frame by frame: p[i] is contiguous
        _edges(p[i], c, ub, lb)
        for j in range(m):
            wj = w[i, j]
            if wj <= 0.0:
                continue
            # edge-length term |l_j⁰ − l_jⁱ|; d|P − c|/dc = −(P − c)/|P − c|
            d = l0[j] - lb[j]
            rd = np.sqrt(d * d + eps_l * eps_l)
            dd = wj * d / rd
            lng += wj * rd
            s_l += wj
            x0, x1, x2 = ub[j, 0] - ua[j, 0], ub[j, 1] - ua[j, 1], ub[j, 2] - ua[j, 2]
            g_l[0] += dd * x0
            g_l[1] += dd * x1
            g_l[2] += dd * x2
            _outer(h_l, wj / rd, x0, x1, x2)
            j2 = (j + 1) % m
            if m < 3 or w[i, j2] <= 0.0:
                continue
            th, k0, k1, k2 = _angle_grad(ub[j, 0], ub[j, 1], ub[j, 2], lb[j],
                                         ub[j2, 0], ub[j2, 1], ub[j2, 2], lb[j2])
            d = th0[j] - th
            ww = np.sqrt(wj * w[i, j2])
            rd = np.sqrt(d * d + eps_a * eps_a)
            ang += ww * rd
            s_a += ww
            # every vector OP depends on c with d(P − c)/dc = −I
            dd = ww * d / rd
            x0, x1, x2 = k0 - h[j, 0], k1 - h[j, 1], k2 - h[j, 2]
            g_a[0] += dd * x0
            g_a[1] += dd * x1
            g_a[2] += dd * x2
            _outer(h_a, ww / rd, x0, x1, x2)
    total = 0.0
    g = np.zeros(3)
    hess = np.zeros((3, 3))
    if s_l > 0.0:
        total += w2 * lng / s_l
        g += w2 * g_l / s_l
        hess += w2 * h_l / s_l
    if s_a > 0.0:
        total += w1l * ang / s_a
        g += w1l * g_a / s_a
        hess += w1l * h_a / s_a
    d0, d1, d2 = c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]
    dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2 + eps_l * eps_l)
    total += pull * dn
    g[0] += pull * d0 / dn
    g[1] += pull * d1 / dn
    g[2] += pull * d2 / dn
    for k in range(3):      # the pull's majoriser (Weiszfeld): pull · |x|² / (2 |x₀|)
        hess[k, k] += pull / dn
    for k in range(3):
        for k2 in range(k):
            hess[k, k2] = hess[k2, k]
    return total, g, hess
