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
            cos_t, sin_t, theta = _unit_angle(bh0, bh1, bh2, rh0, rh1, rh2)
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


@numba.njit(cache=True)
def _paper(c, q, p, w, w1l, w2, pull, eps_a, eps_l, origin):  # pragma: no cover - compiled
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
            g_l[0] += dd * (ub[j, 0] - ua[j, 0])
            g_l[1] += dd * (ub[j, 1] - ua[j, 1])
            g_l[2] += dd * (ub[j, 2] - ua[j, 2])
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
            g_a[0] += dd * (k0 - h[j, 0])
            g_a[1] += dd * (k1 - h[j, 1])
            g_a[2] += dd * (k2 - h[j, 2])
    total = 0.0
    g = np.zeros(3)
    if s_l > 0.0:
        total += w2 * lng / s_l
        g += w2 * g_l / s_l
    if s_a > 0.0:
        total += w1l * ang / s_a
        g += w1l * g_a / s_a
    d0, d1, d2 = c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]
    dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2 + eps_l * eps_l)
    total += pull * dn
    g[0] += pull * d0 / dn
    g[1] += pull * d1 / dn
    g[2] += pull * d2 / dn
    return total, g
