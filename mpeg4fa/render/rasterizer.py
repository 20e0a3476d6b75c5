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
def _raster_triangle(sv, a, b, c, tex, alpha, has_alpha, colour, depth, record, lalpha):
    """Fill one triangle given by rows a, b, c of the screen-vertex table ``sv``.

    With ``record`` the fragments are not blended but stored — texel in ``colour``, depth key
    in ``depth``, alpha in ``lalpha`` — and the return value counts pixels that received a
    second fragment (then the layer is not a faithful substitute for drawing the mesh)."""
    h = colour.shape[0]
    w = colour.shape[1]
    th = tex.shape[0]
    tw = tex.shape[1]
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
        return 0
    px = i_lo * _ONE + _HALF
    py = j_lo * _ONE + _HALF
    # E0 is the weight of vertex a (edge b→c), E1 of b (edge c→a), E2 of c (edge a→b); the
    # top-left bias makes "inside" exactly "biased E >= 0" for all three.
    b0 = _edge_bias(x1, y1, x2, y2)
    b1 = _edge_bias(x2, y2, x0, y0)
    b2 = _edge_bias(x0, y0, x1, y1)
    e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1) + b0
    e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2) + b1
    e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0) + b2
    dx0 = -(y2 - y1) * _ONE
    dx1 = -(y0 - y2) * _ONE
    dx2 = -(y1 - y0) * _ONE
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
               lalpha):
    """Draw one mesh into ``colour`` / ``depth`` (modified in place), or with ``record``
    store its fragments (see :func:`_raster_triangle`); returns the overlap count."""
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
                                         record, lalpha)
            continue
        poly[0, :] = clip[a, :]
        poly[1, :] = clip[b, :]
        poly[2, :] = clip[c, :]
        m = _clip_polygon(poly, 3, scratch, near, GUARD_PX)
        for k in range(m):
            _screen_vertex(poly, k, psv, k, cx, cy, persp)
        for k in range(1, m - 1):
            overlaps += _raster_triangle(psv, 0, k, k + 1, tex, alpha, has_alpha, colour,
                                         depth, record, lalpha)
    return overlaps


@numba.njit(cache=True)
def _apply_layer(lkey, lrgb, lalpha, colour, depth):
    """Composite recorded fragments exactly as drawing their mesh would."""
    for j in range(colour.shape[0]):
        for i in range(colour.shape[1]):
            op = np.int64(lalpha[j, i])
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
          depth: np.ndarray, record: bool, lalpha: np.ndarray) -> int:
    alpha = _NO_ALPHA if mesh.alpha is None else mesh.alpha[:, :, None]
    return _draw_mesh(mesh.vertices.astype(np.float64), mesh.triangles, mesh.uv, mesh.texture,
                      alpha, mesh.alpha is not None, vp, near, colour, depth, record, lalpha)


def _draw_cached(mesh: TexturedMesh, camera: Camera, vp: np.ndarray, colour: np.ndarray,
                 depth: np.ndarray, cache: RenderCache) -> None:
    h, w = depth.shape
    key = cache.key(mesh, camera, w, h)
    entry = cache.get(key)
    if entry is None or entry == _OVERLAPS:
        _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER)
        if entry is None:
            cache.put(key, _SEEN)
        return
    if entry == _SEEN:
        lkey = np.full((h, w), -np.inf)
        lrgb = np.zeros((h, w, 3), np.uint8)
        lalpha = np.zeros((h, w), np.uint8)
        if _draw(mesh, vp, camera.near, lrgb, lkey, True, lalpha):
            cache.put(key, _OVERLAPS)
            _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER)
            return
        # the arrays are kept alive in the entry, so their ids in the key stay unique
        entry = (lkey, lrgb, lalpha, mesh.texture, mesh.alpha)
        cache.put(key, entry)
    else:
        cache.hits += 1
    _apply_layer(entry[0], entry[1], entry[2], colour, depth)


_NO_ALPHA = np.zeros((1, 1, 1), dtype=np.uint8)
_NO_LAYER = np.zeros((1, 1), dtype=np.uint8)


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
    for mesh in ordered:
        if not len(mesh.triangles):
            continue
        if cache is None:
            _draw(mesh, vp, camera.near, colour, depth, False, _NO_LAYER)
        else:
            _draw_cached(mesh, camera, vp, colour, depth, cache)
    return colour
