"""The deterministic triangle rasteriser: clipping, fixed-point edge functions, z-buffer,
perspective-correct bilinear texturing and integer alpha blending.

Why every machine produces the same bits (docs/conformance.md, render section):

* geometry is float64 with IEEE-754 ``+ − × ÷`` only, each expression written out in a fixed
  order; numba compiles without ``fastmath``, so LLVM neither reassociates nor contracts
  ``a*b + c`` into a fused multiply-add (tests/test_render_determinism.py checks the machine
  code for FMA instructions); no libm call is made in any kernel;
* screen positions are snapped to a fixed-point grid of 1/256 px and coverage is decided by
  exact int64 edge functions with the top-left fill rule: a pixel centre on an edge shared by
  two triangles belongs to exactly one of them (no cracks, no double blending);
* texture filtering and blending are integer: bilinear weights in 1/256 steps, colours
  combined with ``round((a·src + (255 − a)·dst) / 255)`` (:func:`blend`).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Sequence

import numba
import numpy as np

from mpeg4fa.errors import RenderError
from mpeg4fa.render.camera import Camera
from mpeg4fa.render.composite import Background, make_background
from mpeg4fa.render.mesh import TexturedMesh

__all__ = ["GUARD_PX", "MAX_SIZE", "SUBPIXEL_BITS", "RenderCache", "blend", "project_points",
           "render"]

#: Sub-pixel precision of the fixed-point screen grid (bits): positions are multiples of 1/256 px.
SUBPIXEL_BITS = 8
#: Guard band (px from the viewport centre): geometry beyond it is clipped away, which bounds
#: fixed-point coordinates by 2^28 and edge-function products by 2^58 (no int64 overflow).
GUARD_PX = float(1 << 19)
#: Largest width or height :func:`render` accepts.
MAX_SIZE = 16384

_ONE = 1 << SUBPIXEL_BITS
_HALF = _ONE >> 1

#: Sample positions of an edge pixel, 1/16 px from its centre: an N-rooks pattern (every
#: sixteenth of a row and of a column holds one sample), so a straight edge at any angle
#: splits the samples in proportion to the area it cuts off (± 1/16).
SAMPLES_X = np.array([1, -1, -3, 4, -5, 2, 5, 3, -2, 0, -4, -6, -8, 7, 6, -7], np.int64)
SAMPLES_Y = np.array([1, -3, 2, -1, -2, 5, 3, -5, 6, -7, -6, 4, 0, -4, 7, -8], np.int64)
N_SAMPLES = 16
#: A pixel is an edge pixel when a boundary edge passes within this margin (px) of its
#: square [i, i+1) × [j, j+1), where the samples lie (the margin covers the 1/256 px
#: snapping of the vertices).
EDGE_MARGIN_PX = 1.0 / 64.0
_SAMPLE_SCALE = _ONE // 16


@numba.njit(cache=True)
def _transform(points, vp):
    """Clip-space rows ``(hx, hy, hw, d)`` of ``points`` (N, 3) float64 for the camera ``vp``."""
    n = points.shape[0]
    out = np.empty((n, 4), dtype=np.float64)
    k = vp[12]
    persp = vp[13] != 0.0
    for i in range(n):
        qx = points[i, 0] - vp[9]
        qy = points[i, 1] - vp[10]
        qz = points[i, 2] - vp[11]
        x = vp[0] * qx + vp[1] * qy + vp[2] * qz
        y = vp[3] * qx + vp[4] * qy + vp[5] * qz
        d = vp[6] * qx + vp[7] * qy + vp[8] * qz
        out[i, 0] = k * x
        out[i, 1] = -(k * y)
        out[i, 2] = d if persp else 1.0
        out[i, 3] = d
    return out


@numba.njit(cache=True)
def project_points(points, vp, width, height):
    """``(sx, sy, d)`` per point: screen position in px (y down) and view depth in mm."""
    clip = _transform(points, vp)
    out = np.empty((points.shape[0], 3), dtype=np.float64)
    for i in range(points.shape[0]):
        out[i, 0] = width * 0.5 + clip[i, 0] / clip[i, 2]
        out[i, 1] = height * 0.5 + clip[i, 1] / clip[i, 2]
        out[i, 2] = clip[i, 3]
    return out


@numba.njit(cache=True)
def _screen_vertex(src, i, dst, j, cx, cy, persp):
    """Row ``j`` of ``dst`` ← screen form of clip row ``i`` of ``src`` (hx, hy, hw, d, u, v):
    fixed-point X, Y (integer-valued floats), 1/w, depth key (larger = nearer), u, v."""
    iw = 1.0 / src[i, 2]
    dst[j, 0] = np.floor((cx + src[i, 0] * iw) * _ONE + 0.5)
    dst[j, 1] = np.floor((cy + src[i, 1] * iw) * _ONE + 0.5)
    dst[j, 2] = iw
    dst[j, 3] = iw if persp else -src[i, 3]
    dst[j, 4] = src[i, 4]
    dst[j, 5] = src[i, 5]


@numba.njit(cache=True)
def _texel_grid(th, tw, u, v):
    """Bilinear footprint of (u, v) (v = 0 top row) in a ``th × tw`` texture: the two columns,
    two rows (clamp-to-edge) and the weights of the second ones in 1/256 steps."""
    # Clamp before the float→int conversion (out-of-range conversion is undefined in LLVM).
    u = min(max(u, -1.0), 2.0)
    v = min(max(v, -1.0), 2.0)
    # Texel-space position rounded to the nearest 1/256 (a 1:1 mapping reproduces texels).
    fx = np.int64(np.floor((u * tw - 0.5) * 256.0 + 0.5))
    fy = np.int64(np.floor((v * th - 0.5) * 256.0 + 0.5))
    x0 = fx >> 8
    y0 = fy >> 8
    x1 = min(max(x0 + 1, 0), tw - 1)
    y1 = min(max(y0 + 1, 0), th - 1)
    x0 = min(max(x0, 0), tw - 1)
    y0 = min(max(y0, 0), th - 1)
    return x0, x1, y0, y1, fx & 255, fy & 255


@numba.njit(cache=True)
def _bilerp(img, c, x0, x1, y0, y1, wx, wy):
    """Channel ``c`` of ``img`` (H, W, C) filtered over the footprint, rounded, 0..255."""
    top = np.int64(img[y0, x0, c]) * (256 - wx) + np.int64(img[y0, x1, c]) * wx
    bottom = np.int64(img[y1, x0, c]) * (256 - wx) + np.int64(img[y1, x1, c]) * wx
    return (top * (256 - wy) + bottom * wy + 32768) >> 16


@numba.njit(cache=True)
def blend(a, src, dst):
    """``round((a·src + (255 − a)·dst) / 255)`` for 0 ≤ a, src, dst ≤ 255, exactly, without a
    division (the quotient is never a tie: 2x = 255·odd has no integer solution)."""
    x = a * src + (255 - a) * dst + 128
    return (x + (x >> 8)) >> 8


@numba.njit(cache=True)
def _edge_bias(xa, ya, xb, yb):
    """0 for a top or left edge a→b (pixel centres on it are inside), −1 otherwise.

    With y down and the triangle ordered so that its signed area is positive, a top edge is
    horizontal with dx > 0 and a left edge has dy < 0.
    """
    dy = yb - ya
    if dy < 0 or (dy == 0 and xb - xa > 0):
        return 0
    return -1


@numba.njit(cache=True)
def _first_inside(r, step):
    """Smallest k ≥ 0 with r + k·step ≥ 0 for r < 0 < step: a float estimate (an int64
    division costs ten times more) corrected by the exact integer test, so the result is
    exact."""
    k = np.int64(np.float64(-r) / np.float64(step))
    while r + k * step < 0:
        k += 1
    while k > 0 and r + (k - 1) * step >= 0:
        k -= 1
    return k


@numba.njit(cache=True)
def _span(r, step, lo, hi):
    """Narrow ``lo..hi`` (pixel offsets along a row) to where ``r + k·step >= 0``, exactly."""
    if step > 0:
        if r < 0:
            lo = max(lo, _first_inside(r, step))
    elif step < 0:
        if r < 0:
            return 1, 0
        # last k with r + k·step ≥ 0 is one before the first k with (−r − 1) + k·(−step) ≥ 0
        hi = min(hi, _first_inside(-r - 1, -step) - 1)
    elif r < 0:
        return 1, 0
    return lo, hi


@numba.njit(cache=True)
def _edge_setup(x0, y0, x1, y1, x2, y2, b0, b1, b2, px, py):
    """Biased edge functions E0 (edge b→c), E1 (c→a), E2 (a→b) at the point (px, py) and
    their steps per pixel along a row (exact int64)."""
    return ((x2 - x1) * (py - y1) - (y2 - y1) * (px - x1) + b0,
            (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2) + b1,
            (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0) + b2,
            -(y2 - y1) * _ONE, -(y0 - y2) * _ONE, -(y1 - y0) * _ONE)


@numba.njit(cache=True)
def _shade(s_den, u_num, v_num, tex, alpha, has_alpha):
    """(alpha, R, G, B) of the bilinear texel at the perspective numerators."""
    s = 1.0 / s_den
    tx0, tx1, ty0, ty1, wx, wy = _texel_grid(tex.shape[0], tex.shape[1], u_num * s, v_num * s)
    op = _bilerp(alpha, 0, tx0, tx1, ty0, ty1, wx, wy) if has_alpha else 255
    return (op, _bilerp(tex, 0, tx0, tx1, ty0, ty1, wx, wy),
            _bilerp(tex, 1, tx0, tx1, ty0, ty1, wx, wy),
            _bilerp(tex, 2, tx0, tx1, ty0, ty1, wx, wy))


@numba.njit(cache=True)
def _blend_sample(scol, n, q, op, r, g, b):
    if op == 255:  # blend(255, src, dst) = src
        scol[n, q, 0] = r
        scol[n, q, 1] = g
        scol[n, q, 2] = b
        return
    scol[n, q, 0] = blend(op, r, np.int64(scol[n, q, 0]))
    scol[n, q, 1] = blend(op, g, np.int64(scol[n, q, 1]))
    scol[n, q, 2] = blend(op, b, np.int64(scol[n, q, 2]))


@numba.njit(cache=True)
def _whole_pixel(n, key, s_den, u_num, v_num, tex, alpha, has_alpha, scol, sdep):
    """A pixel-centre fragment given to every sample of edge pixel ``n`` it is nearer than
    (what a mesh without smooth edges does there; a fragment layer does the same)."""
    nearer = False
    for q in range(N_SAMPLES):
        if key > sdep[n, q]:
            nearer = True
            break
    if not nearer:  # hidden at every sample (e.g. the plane behind the lips): not textured
        return
    op, r, g, b = _shade(s_den, u_num, v_num, tex, alpha, has_alpha)
    if op > 0:
        for q in range(N_SAMPLES):
            if key > sdep[n, q]:
                sdep[n, q] = key
                _blend_sample(scol, n, q, op, r, g, b)


@numba.njit(cache=True)
def _sample_triangle(x0, y0, x1, y1, x2, y2, b0, b1, b2, inv_area, k0, k1, k2, w0, w1, w2,
                     u0, u1, u2, v0, v1, v2, tex, alpha, has_alpha, emap, scol, sdep, rows):
    """Cover the samples of the edge pixels the triangle reaches (exact integer edge
    functions with the top-left rule at every sample, so neighbouring triangles share the
    samples on their common edge without gap or overlap); each covered sample nearer than
    what it holds gets the triangle's texel, shaded once per pixel at the first such sample."""
    h = emap.shape[0]
    w = emap.shape[1]
    # pixels whose square [i, i+1) x [j, j+1) meets the triangle's bounding box
    i_lo = max(min(x0, x1, x2) >> SUBPIXEL_BITS, 0)
    i_hi = min(max(x0, x1, x2) >> SUBPIXEL_BITS, w - 1)
    j_lo = max(min(y0, y1, y2) >> SUBPIXEL_BITS, 0)
    j_hi = min(max(y0, y1, y2) >> SUBPIXEL_BITS, h - 1)
    if i_lo > i_hi or j_lo > j_hi:
        return
    # most triangles reach no edge pixel: the rows' column ranges of edge pixels say so
    reach = False
    for j in range(j_lo, j_hi + 1):
        if rows[j, 0] <= i_hi and rows[j, 1] >= i_lo:
            reach = True
            break
    if not reach:
        return
    # how far an edge function can rise from the pixel centre to a sample (offsets ≤ 1/2 px)
    r0 = (abs(y2 - y1) + abs(x2 - x1)) * _HALF
    r1 = (abs(y0 - y2) + abs(x0 - x2)) * _HALF
    r2 = (abs(y1 - y0) + abs(x1 - x0)) * _HALF
    op = r = g = b = 0
    px = i_lo * _ONE + _HALF
    py = j_lo * _ONE + _HALF
    e0_r, e1_r, e2_r, dx0, dx1, dx2 = _edge_setup(x0, y0, x1, y1, x2, y2, b0, b1, b2, px, py)
    n_cols = i_hi - i_lo
    for j in range(j_lo, j_hi + 1):
        # the pixels of the row some sample of which may lie inside (exact: each edge bound
        # is linear along the row)
        lo, hi = _span(e0_r + r0, dx0, 0, n_cols)
        lo, hi = _span(e1_r + r1, dx1, lo, hi)
        lo, hi = _span(e2_r + r2, dx2, lo, hi)
        for k in range(lo, hi + 1):
            n = emap[j, i_lo + k]
            if n < 0:
                continue
            c0 = e0_r + k * dx0
            c1 = e1_r + k * dx1
            c2 = e2_r + k * dx2
            shaded = False
            for q in range(N_SAMPLES):
                ox = SAMPLES_X[q] * _SAMPLE_SCALE
                oy = SAMPLES_Y[q] * _SAMPLE_SCALE
                e0 = c0 - (y2 - y1) * ox + (x2 - x1) * oy
                e1 = c1 - (y0 - y2) * ox + (x0 - x2) * oy
                e2 = c2 - (y1 - y0) * ox + (x1 - x0) * oy
                if e0 < 0 or e1 < 0 or e2 < 0:
                    continue
                f0 = np.float64(e0 - b0)
                f1 = np.float64(e1 - b1)
                f2 = np.float64(e2 - b2)
                key = (f0 * k0 + f1 * k1 + f2 * k2) * inv_area
                if key <= sdep[n, q]:
                    continue
                if not shaded:
                    op, r, g, b = _shade(f0 * w0 + f1 * w1 + f2 * w2,
                                         f0 * (w0 * u0) + f1 * (w1 * u1) + f2 * (w2 * u2),
                                         f0 * (w0 * v0) + f1 * (w1 * v1) + f2 * (w2 * v2),
                                         tex, alpha, has_alpha)
                    shaded = True
                if op > 0:
                    sdep[n, q] = key
                    _blend_sample(scol, n, q, op, r, g, b)
        e0_r += (x2 - x1) * _ONE
        e1_r += (x0 - x2) * _ONE
        e2_r += (x1 - x0) * _ONE


@numba.njit(cache=True)
def _raster_triangle(sv, a, b, c, tex, alpha, has_alpha, colour, depth, record, lalpha,
                     edges, smooth):
    """Fill one triangle given by rows a, b, c of the screen-vertex table ``sv``.

    With ``record`` the fragments are not blended but stored — texel in ``colour``, depth key
    in ``depth``, alpha in ``lalpha`` — and the return value counts pixels that received a
    second fragment (then the layer is not a faithful substitute for drawing the mesh).

    ``edges`` (an :class:`_EdgeSamples`-like tuple, or None) holds the samples of the edge
    pixels: there a triangle of a ``smooth`` mesh covers the samples inside it (each with its
    own depth key, shaded once per pixel at its first covered sample), any other triangle
    gives its pixel-centre fragment to every sample it is nearer than."""
    h = colour.shape[0]
    w = colour.shape[1]
    th = tex.shape[0]
    tw = tex.shape[1]
    emap, scol, sdep, rows = edges
    sampled = scol.shape[0] > 0 and not record
    x0 = np.int64(sv[a, 0])
    y0 = np.int64(sv[a, 1])
    x1 = np.int64(sv[b, 0])
    y1 = np.int64(sv[b, 1])
    x2 = np.int64(sv[c, 0])
    y2 = np.int64(sv[c, 1])
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if area == 0:
        return 0
    if area < 0:
        b, c = c, b
        x1, x2 = x2, x1
        y1, y2 = y2, y1
        area = -area
    # Pixel (i, j) has its centre at (i·ONE + HALF, j·ONE + HALF); bounding box of centres.
    i_lo = max(-((_HALF - min(x0, x1, x2)) // _ONE), 0)
    i_hi = min((max(x0, x1, x2) - _HALF) // _ONE, w - 1)
    j_lo = max(-((_HALF - min(y0, y1, y2)) // _ONE), 0)
    j_hi = min((max(y0, y1, y2) - _HALF) // _ONE, h - 1)
    if i_lo > i_hi or j_lo > j_hi:
        if smooth and scol.shape[0] > 0 and not record:
            _sample_triangle(x0, y0, x1, y1, x2, y2, _edge_bias(x1, y1, x2, y2),
                             _edge_bias(x2, y2, x0, y0), _edge_bias(x0, y0, x1, y1),
                             1.0 / np.float64(area), sv[a, 3], sv[b, 3], sv[c, 3], sv[a, 2],
                             sv[b, 2], sv[c, 2], sv[a, 4], sv[b, 4], sv[c, 4], sv[a, 5],
                             sv[b, 5], sv[c, 5], tex, alpha, has_alpha, emap, scol, sdep, rows)
        return 0
    px = i_lo * _ONE + _HALF
    py = j_lo * _ONE + _HALF
    # E0 is the weight of vertex a (edge b→c), E1 of b (edge c→a), E2 of c (edge a→b); the
    # top-left bias makes "inside" exactly "biased E >= 0" for all three.
    b0 = _edge_bias(x1, y1, x2, y2)
    b1 = _edge_bias(x2, y2, x0, y0)
    b2 = _edge_bias(x0, y0, x1, y1)
    e0, e1, e2, dx0, dx1, dx2 = _edge_setup(x0, y0, x1, y1, x2, y2, b0, b1, b2, px, py)
    dy0 = (x2 - x1) * _ONE
    dy1 = (x0 - x2) * _ONE
    dy2 = (x1 - x0) * _ONE
    inv_area = 1.0 / np.float64(area)
    k0 = sv[a, 3]
    k1 = sv[b, 3]
    k2 = sv[c, 3]
    w0 = sv[a, 2]
    w1 = sv[b, 2]
    w2 = sv[c, 2]
    u0 = sv[a, 4]
    u1 = sv[b, 4]
    u2 = sv[c, 4]
    v0 = sv[a, 5]
    v1 = sv[b, 5]
    v2 = sv[c, 5]
    key_r = s_r = u_r = v_r = 0.0
    drow = depth[0]
    crow = colour[0]
    arow = lalpha[0]
    overlaps = 0
    # Along a row, the exact edge values are F_i(k) = (e_i − b_i) + k·dx_i, so depth key and
    # the perspective numerators Σ F_i·w_i·(1, u, v) are affine in k: per row their value at
    # k = 0 is formed from the exact integers, per pixel one product and one sum each.
    fdx0 = np.float64(dx0)
    fdx1 = np.float64(dx1)
    fdx2 = np.float64(dx2)
    key_k = (fdx0 * k0 + fdx1 * k1 + fdx2 * k2) * inv_area
    s_k = fdx0 * w0 + fdx1 * w1 + fdx2 * w2
    u_k = fdx0 * (w0 * u0) + fdx1 * (w1 * u1) + fdx2 * (w2 * u2)
    v_k = fdx0 * (w0 * v0) + fdx1 * (w1 * v1) + fdx2 * (w2 * v2)
    n = i_hi - i_lo
    for j in range(j_lo, j_hi + 1):
        lo, hi = _span(e0, dx0, 0, n)
        lo, hi = _span(e1, dx1, lo, hi)
        lo, hi = _span(e2, dx2, lo, hi)
        if lo <= hi:
            if record:
                arow = lalpha[j]
            f0 = np.float64(e0 - b0)
            f1 = np.float64(e1 - b1)
            f2 = np.float64(e2 - b2)
            key_r = (f0 * k0 + f1 * k1 + f2 * k2) * inv_area
            s_r = f0 * w0 + f1 * w1 + f2 * w2
            u_r = f0 * (w0 * u0) + f1 * (w1 * u1) + f2 * (w2 * u2)
            v_r = f0 * (w0 * v0) + f1 * (w1 * v1) + f2 * (w2 * v2)
            drow = depth[j]
            crow = colour[j]
        for k in range(lo, hi + 1):
            i = i_lo + k
            fk = np.float64(k)
            key = key_r + fk * key_k
            if sampled and emap[j, i] >= 0:
                if not smooth:
                    _whole_pixel(emap[j, i], key, s_r + fk * s_k, u_r + fk * u_k,
                                 v_r + fk * v_k, tex, alpha, has_alpha, scol, sdep)
                continue
            if record or key > drow[i]:
                s = 1.0 / (s_r + fk * s_k)
                u = (u_r + fk * u_k) * s
                v = (v_r + fk * v_k) * s
                tx0, tx1, ty0, ty1, wx, wy = _texel_grid(th, tw, u, v)
                op = _bilerp(alpha, 0, tx0, tx1, ty0, ty1, wx, wy) if has_alpha else 255
                if op > 0:
                    drow[i] = key
                    if record:
                        if arow[i] != 0:
                            overlaps += 1
                        arow[i] = op
                        for ch in range(3):
                            crow[i, ch] = _bilerp(tex, ch, tx0, tx1, ty0, ty1, wx, wy)
                    else:
                        for ch in range(3):
                            src = _bilerp(tex, ch, tx0, tx1, ty0, ty1, wx, wy)
                            crow[i, ch] = blend(op, src, np.int64(crow[i, ch]))
        e0 += dy0
        e1 += dy1
        e2 += dy2
    if sampled and smooth:
        _sample_triangle(x0, y0, x1, y1, x2, y2, b0, b1, b2, inv_area, k0, k1, k2, w0, w1, w2,
                         u0, u1, u2, v0, v1, v2, tex, alpha, has_alpha, emap, scol, sdep, rows)
    return overlaps


@numba.njit(cache=True)
def _plane_value(row, p, near, guard):
    """Signed distance-like value of clip row ``row`` to clip plane ``p`` (≥ 0 inside)."""
    if p == 0:
        return row[3] - near
    if p == 1:
        return guard * row[2] - row[0]
    if p == 2:
        return guard * row[2] + row[0]
    if p == 3:
        return guard * row[2] - row[1]
    return guard * row[2] + row[1]


@numba.njit(cache=True)
def _clip_polygon(poly, n, scratch, near, guard):
    """Sutherland–Hodgman clip of the ``n`` rows of ``poly`` against the near plane and the
    guard band; returns the new count (result in ``poly``).

    A crossing point is always interpolated from the inside vertex towards the outside one,
    so two triangles sharing a clipped edge get bit-identical new vertices.
    """
    for p in range(5):
        m = 0
        for s in range(n):
            e = (s + 1) % n
            fs = _plane_value(poly[s], p, near, guard)
            fe = _plane_value(poly[e], p, near, guard)
            if fs >= 0.0:
                scratch[m, :] = poly[s, :]
                m += 1
            if (fs >= 0.0) != (fe >= 0.0):
                if fs >= 0.0:
                    ins, out, fi, fo = s, e, fs, fe
                else:
                    ins, out, fi, fo = e, s, fe, fs
                t = fi / (fi - fo)
                for q in range(6):
                    scratch[m, q] = poly[ins, q] + t * (poly[out, q] - poly[ins, q])
                m += 1
        n = m
        poly[:n, :] = scratch[:n, :]
        if n < 3:
            return 0
    return n


@numba.njit(cache=True)
def _draw_mesh(points, triangles, uv, tex, alpha, has_alpha, vp, near, colour, depth, record,
               lalpha, edges, smooth):
    """Draw one mesh into ``colour`` / ``depth`` (modified in place), or with ``record``
    store its fragments (see :func:`_raster_triangle`; ``edges``, ``smooth``: the edge
    samples); returns the overlap count."""
    h = colour.shape[0]
    w = colour.shape[1]
    cx = w * 0.5
    cy = h * 0.5
    persp = vp[13] != 0.0
    clip4 = _transform(points, vp)
    n = points.shape[0]
    clip = np.empty((n, 6), dtype=np.float64)
    inside = np.empty(n, dtype=np.bool_)
    sv = np.empty((n, 6), dtype=np.float64)
    for i in range(n):
        for q in range(4):
            clip[i, q] = clip4[i, q]
        clip[i, 4] = np.float64(uv[i, 0])
        clip[i, 5] = np.float64(uv[i, 1])
        ok = True
        for p in range(5):
            if _plane_value(clip[i], p, near, GUARD_PX) < 0.0:
                ok = False
        inside[i] = ok
        if ok:
            _screen_vertex(clip, i, sv, i, cx, cy, persp)
    poly = np.empty((16, 6), dtype=np.float64)
    scratch = np.empty((16, 6), dtype=np.float64)
    psv = np.empty((16, 6), dtype=np.float64)
    overlaps = 0
    for t in range(triangles.shape[0]):
        a = triangles[t, 0]
        b = triangles[t, 1]
        c = triangles[t, 2]
        if inside[a] and inside[b] and inside[c]:
            overlaps += _raster_triangle(sv, a, b, c, tex, alpha, has_alpha, colour, depth,
                                         record, lalpha, edges, smooth)
            continue
        poly[0, :] = clip[a, :]
        poly[1, :] = clip[b, :]
        poly[2, :] = clip[c, :]
        m = _clip_polygon(poly, 3, scratch, near, GUARD_PX)
        for k in range(m):
            _screen_vertex(poly, k, psv, k, cx, cy, persp)
        for k in range(1, m - 1):
            overlaps += _raster_triangle(psv, 0, k, k + 1, tex, alpha, has_alpha, colour,
                                         depth, record, lalpha, edges, smooth)
    return overlaps


@numba.njit(cache=True)
def _apply_layer(lkey, lrgb, lalpha, colour, depth, edges):
    """Composite recorded fragments exactly as drawing their mesh would (at edge pixels: to
    every sample the fragment is nearer than)."""
    emap, scol, sdep, _ = edges
    sampled = scol.shape[0] > 0
    for j in range(colour.shape[0]):
        for i in range(colour.shape[1]):
            op = np.int64(lalpha[j, i])
            if sampled and emap[j, i] >= 0:
                n = emap[j, i]
                if op > 0:
                    for q in range(N_SAMPLES):
                        if lkey[j, i] > sdep[n, q]:
                            sdep[n, q] = lkey[j, i]
                            for ch in range(3):
                                scol[n, q, ch] = blend(op, np.int64(lrgb[j, i, ch]),
                                                       np.int64(scol[n, q, ch]))
                continue
            if op > 0 and lkey[j, i] > depth[j, i]:
                depth[j, i] = lkey[j, i]
                for ch in range(3):
                    colour[j, i, ch] = blend(op, np.int64(lrgb[j, i, ch]),
                                             np.int64(colour[j, i, ch]))


class RenderCache:
    """Recorded fragments of meshes that are drawn unchanged frame after frame (typically the
    image plane while the head does not turn); owned by one caller, passed to :func:`render`.

    A mesh seen twice in a row with the same vertices, triangles and uv (compared by
    content), the same texture and alpha arrays (by identity: do not modify them in place),
    camera and size is rasterised once into a fragment layer and from then on composited from
    it — bit-identical to drawing it, since each pixel keeps the one fragment the mesh gives
    it and is blended with the same integer rule. Meshes covering a pixel twice are never
    layered.
    """

    def __init__(self, capacity: int = 4) -> None:
        self.capacity = capacity
        self.hits = 0
        self._entries: OrderedDict[tuple, object] = OrderedDict()

    def key(self, mesh: TexturedMesh, camera: Camera, width: int, height: int) -> tuple:
        digest = hashlib.blake2b(digest_size=16)
        for arr in (mesh.vertices, mesh.triangles, mesh.uv):
            digest.update(arr.tobytes())
        return (digest.digest(), id(mesh.texture), id(mesh.alpha), camera, width, height)

    def get(self, key: tuple) -> object:
        entry = self._entries.get(key)
        if entry is not None:
            self._entries.move_to_end(key)
        return entry

    def put(self, key: tuple, entry: object) -> None:
        self._entries[key] = entry
        self._entries.move_to_end(key)
        while len(self._entries) > self.capacity:
            self._entries.popitem(last=False)


#: Cache states of a mesh: drawn once (candidate), or not representable as a layer.
_SEEN, _OVERLAPS = "seen", "overlaps"


def _draw(mesh: TexturedMesh, vp: np.ndarray, near: float, colour: np.ndarray,
          depth: np.ndarray, record: bool, lalpha: np.ndarray, edges: tuple) -> int:
    alpha = _NO_ALPHA if mesh.alpha is None else mesh.alpha[:, :, None]
    return _draw_mesh(mesh.vertices.astype(np.float64), mesh.triangles, mesh.uv, mesh.texture,
                      alpha, mesh.alpha is not None, vp, near, colour, depth, record, lalpha,
                      edges, mesh.smooth_edges)


def _draw_cached(mesh: TexturedMesh, camera: Camera, vp: np.ndarray, colour: np.ndarray,
                 depth: np.ndarray, cache: RenderCache, edges: tuple) -> None:
    h, w = depth.shape
    if mesh.smooth_edges:  # its samples are not a per-pixel layer: always drawn
        _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER, edges)
        return
    key = cache.key(mesh, camera, w, h)
    entry = cache.get(key)
    if entry is None or entry == _OVERLAPS:
        _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER, edges)
        if entry is None:
            cache.put(key, _SEEN)
        return
    if entry == _SEEN:
        lkey = np.full((h, w), -np.inf)
        lrgb = np.zeros((h, w, 3), np.uint8)
        lalpha = np.zeros((h, w), np.uint8)
        if _draw(mesh, vp, camera.near, lrgb, lkey, True, lalpha, _NO_EDGES):
            cache.put(key, _OVERLAPS)
            _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER, edges)
            return
        # the arrays are kept alive in the entry, so their ids in the key stay unique
        entry = (lkey, lrgb, lalpha, mesh.texture, mesh.alpha)
        cache.put(key, entry)
    else:
        cache.hits += 1
    _apply_layer(entry[0], entry[1], entry[2], colour, depth, edges)


@numba.njit(cache=True)
def _boundary_edges(triangles, n_vertices):
    """(E, 2) vertex pairs of the edges that belong to one triangle only (the mesh's
    contour and holes), in a fixed order."""
    t = triangles.shape[0]
    keys = np.empty(3 * t, np.int64)
    for k in range(t):
        for e in range(3):
            a = np.int64(triangles[k, e])
            b = np.int64(triangles[k, (e + 1) % 3])
            keys[3 * k + e] = min(a, b) * n_vertices + max(a, b)
    keys.sort()
    out = np.empty((3 * t, 2), np.int64)
    m = 0
    i = 0
    while i < keys.size:
        j = i + 1
        while j < keys.size and keys[j] == keys[i]:
            j += 1
        if j == i + 1:
            out[m, 0] = keys[i] // n_vertices
            out[m, 1] = keys[i] % n_vertices
            m += 1
        i = j
    return out[:m]


@numba.njit(cache=True)
def _mark_edge_pixels(points, edges, vp, near, emap):
    """Set ``emap`` to 1 at every pixel whose square one of the ``edges`` (vertex pairs of
    ``points``) passes through on screen, within EDGE_MARGIN_PX; edges reaching behind the
    near plane are left hard."""
    h = emap.shape[0]
    w = emap.shape[1]
    clip = _transform(points, vp)
    for k in range(edges.shape[0]):
        a = edges[k, 0]
        b = edges[k, 1]
        if clip[a, 3] < near or clip[b, 3] < near:
            continue
        ax = w * 0.5 + clip[a, 0] / clip[a, 2]
        ay = h * 0.5 + clip[a, 1] / clip[a, 2]
        bx = w * 0.5 + clip[b, 0] / clip[b, 2]
        by = h * 0.5 + clip[b, 1] / clip[b, 2]
        lo_x = max(min(ax, bx) - 1.0, -1.0)
        hi_x = min(max(ax, bx) + 1.0, w + 1.0)
        lo_y = max(min(ay, by) - 1.0, -1.0)
        hi_y = min(max(ay, by) + 1.0, h + 1.0)
        if not (lo_x < hi_x and lo_y < hi_y):
            continue
        dx = bx - ax
        dy = by - ay
        # the line meets the square (grown by the margin) iff the centre's distance to it,
        # times the length, is at most (|dx| + |dy|)·(1/2 + margin)
        reach = (abs(dx) + abs(dy)) * (0.5 + EDGE_MARGIN_PX)
        m = EDGE_MARGIN_PX
        for j in range(max(np.int64(np.floor(lo_y)), 0), min(np.int64(np.floor(hi_y)), h - 1) + 1):
            if j + 1.0 + m < min(ay, by) or j - m > max(ay, by):
                continue
            for i in range(max(np.int64(np.floor(lo_x)), 0),
                           min(np.int64(np.floor(hi_x)), w - 1) + 1):
                if i + 1.0 + m < min(ax, bx) or i - m > max(ax, bx):
                    continue  # the segment's box misses the square
                qx = i + 0.5 - ax
                qy = j + 0.5 - ay
                if abs(qx * dy - qy * dx) <= reach:
                    emap[j, i] = 1


@numba.njit(cache=True)
def _resolve(emap, scol, rows, colour):
    """Each edge pixel's colour: the rounded mean of its samples."""
    for j in range(emap.shape[0]):
        for i in range(rows[j, 0], rows[j, 1] + 1):
            n = emap[j, i]
            if n >= 0:
                for ch in range(3):
                    total = np.int64(0)
                    for q in range(N_SAMPLES):
                        total += np.int64(scol[n, q, ch])
                    colour[j, i, ch] = (total + N_SAMPLES // 2) // N_SAMPLES


@numba.njit(cache=True)
def _sample_buffers(marks, colour):
    """The edge map (row-major numbering of the marked pixels), the ``n`` pixels' samples
    (colour of the background, depth key −∞) and each row's first and last marked column
    (w, −1 for none)."""
    h = marks.shape[0]
    w = marks.shape[1]
    n = 0
    for j in range(h):
        for i in range(w):
            n += marks[j, i]
    emap = np.full((h, w), -1, np.int32)
    scol = np.empty((n, N_SAMPLES, 3), np.uint8)
    sdep = np.full((n, N_SAMPLES), -np.inf)
    rows = np.empty((h, 2), np.int32)
    k = 0
    for j in range(h):
        rows[j, 0] = w
        rows[j, 1] = -1
        for i in range(w):
            if marks[j, i]:
                emap[j, i] = k
                for q in range(N_SAMPLES):
                    for ch in range(3):
                        scol[k, q, ch] = colour[j, i, ch]
                k += 1
                rows[j, 0] = min(rows[j, 0], i)
                rows[j, 1] = i
    return emap, scol, sdep, rows


#: Boundary edges of recently drawn triangle arrays (a face's mask keeps its triangles from
#: frame to frame): id → (the array, kept alive so that the id stays its own; its edges).
_CONTOURS: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()


def _contour_of(mesh: TexturedMesh) -> np.ndarray:
    """:func:`_boundary_edges` of ``mesh``, remembered for its triangle array (like the
    fragment layers, the arrays must not be modified in place)."""
    tri = mesh.triangles
    entry = _CONTOURS.get(id(tri))
    if entry is None or entry[0] is not tri or (entry[1].size
                                                and entry[1].max() >= len(mesh.vertices)):
        entry = (tri, _boundary_edges(tri, len(mesh.vertices)))
        _CONTOURS[id(tri)] = entry
        while len(_CONTOURS) > 8:
            _CONTOURS.popitem(last=False)
    return entry[1]


def _edge_samples(meshes: list[TexturedMesh], vp: np.ndarray, near: float,
                  colour: np.ndarray) -> tuple:
    """(emap, samples colour, samples depth key, column range of edge pixels per row) for
    the boundary edges of the meshes with smooth edges: ``emap`` is −1 or the edge pixel's
    row (row-major order) in the sample arrays, whose colours start as the background."""
    h, w = colour.shape[:2]
    marks = np.zeros((h, w), np.uint8)
    for mesh in meshes:
        if mesh.smooth_edges and len(mesh.triangles):
            edges = _contour_of(mesh)
            _mark_edge_pixels(mesh.vertices.astype(np.float64), edges, vp, near, marks)
    edges = _sample_buffers(marks, colour)
    return edges if edges[1].shape[0] else _NO_EDGES


_NO_ALPHA = np.zeros((1, 1, 1), dtype=np.uint8)
_NO_LAYER = np.zeros((1, 1), dtype=np.uint8)
#: No edge samples (no sample rows: the edge map is never read).
_NO_EDGES = (np.full((1, 1), -1, np.int32), np.zeros((0, N_SAMPLES, 3), np.uint8),
             np.zeros((0, N_SAMPLES)), np.zeros((1, 2), np.int32))


def render(meshes: Sequence[TexturedMesh], camera: Camera, width: int, height: int,
           background: Background = None, *, cache: RenderCache | None = None) -> np.ndarray:
    """Draw ``meshes`` through ``camera``; return a ``(height, width, 3)`` uint8 frame.

    ``background`` is an ``(height, width, 3)`` uint8 image, an RGB triple, a colour string
    or ``None`` (neutral grey). Opaque meshes (``alpha`` None) are drawn first, then the
    meshes with alpha, each group in list order (as a GPU renderer does: the z-buffer settles
    opaque surfaces in any order, and what is hidden behind them is never textured). A
    fragment is drawn where it is strictly nearer than what is already there and blended by
    its alpha texel; fragments with alpha > 0 write depth. Among meshes with alpha, put the
    ones behind first (the image plane before anything transparent on it). ``cache`` (a
    :class:`RenderCache`) speeds up meshes that do not change between calls; the pixels are
    the same with or without it.
    """
    if not (isinstance(width, int | np.integer) and isinstance(height, int | np.integer)
            and 1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise RenderError(f"frame size must be 1..{MAX_SIZE} px, got {width}×{height}")
    if not isinstance(camera, Camera):
        raise RenderError(f"camera must be a Camera, got {type(camera).__name__}")
    colour = make_background(background, int(width), int(height))
    depth = np.full((height, width), -np.inf, dtype=np.float64)
    vp = camera.view_params(int(height))
    meshes = list(meshes)
    for mesh in meshes:
        if not isinstance(mesh, TexturedMesh):
            raise RenderError(f"meshes must be TexturedMesh, got {type(mesh).__name__}")
    ordered = [m for m in meshes if m.alpha is None] + [m for m in meshes if m.alpha is not None]
    edges = _edge_samples(ordered, vp, camera.near, colour)
    for mesh in ordered:
        if not len(mesh.triangles):
            continue
        if cache is None:
            _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER, edges)
        else:
            _draw_cached(mesh, camera, vp, colour, depth, cache, edges)
    if edges is not _NO_EDGES:
        _resolve(edges[0], edges[1], edges[3], colour)
    return colour
