"""What the mask's openings show (issue 22): the mouth interior and the eyeballs.

One opaque :class:`mpeg4fa.render.TexturedMesh` behind the mask, drawn with the z-buffer, so
only what the parted lips and the open lids uncover is seen. Its parts, each a small grid
with its own band of one texture atlas:

* the back wall of the mouth: its upper rows on the skull, its lower rows on the jaw, so
  that the strip between them stretches as the mouth opens; it darkens from the lit inside
  of the cheeks to the throat in the middle of that strip;
* the upper teeth, on the skull (they move with the head only), arched back towards the
  mouth corners;
* the lower teeth, on the jaw (FAPs 3, 14, 15), behind the upper ones;
* the tongue, on the jaw, behind the lower teeth: its top shows above the lower teeth when
  the mouth opens; the tongue FAPs raise and push its tip (43–45, feature point 6.1) and
  raise its body (46);
* behind them the curtain (:class:`Curtain`, not part of :class:`Interior`: its rim is the
  deformed mask's inner-lip contour, so the animator builds its points each frame);
* two eyeballs behind the lids, carrying the photo's own eye inside the neutral opening and
  a sclera and iris made from the portrait outside it (what widened lids uncover); each
  follows its pupil control (the eyeball FAPs 23–26).

Colours come from the portrait (:func:`palette`): lip colour (gums, tongue, the inside of the
mouth), skin, and the photo's white (teeth, sclera). Sizes are in units of ES0/64 (≈ 1 mm),
all our choice. The motion is linear in the FAP values (:attr:`Interior.linear`) except for
the eyeballs, which take their pupil control's displacement.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import AnimationError
from mpeg4fa.fdp.head_model import HeadModel

__all__ = ["ATLAS_W", "BAND", "BODY_FAPS", "CORNER_REACH", "CURTAIN_DEPTH", "CURTAIN_RING",
           "EYEBALL_CORNER_MARGIN", "IVORY", "JAW_FAPS", "LOWER_TEETH", "TIP_FAPS", "UPPER_TEETH",
           "Curtain", "Interior", "Palette", "build_curtain", "build_interior", "palette"]

#: Rows of texels per part in the atlas, and its width.
BAND, ATLAS_W = 32, 128
#: How far (in lid gaps) each eyeball reaches beyond the eye's corners: the ball lies ≈ 4 mm
#: behind the opening at the corners, so a head turned by 20° shifts it sideways against the
#: lids by ≈ 1.5 mm (4 mm · tan 20°, 0.2 gap); at 0.1 the plane behind showed through the
#: inner corner (up to 12 pixels at 512², the photo there 20 mm away: docs/benchmarks.md,
#: Edge quality; our choice).
EYEBALL_CORNER_MARGIN = 0.4
#: The curtain behind the mouth (:class:`Curtain`): its ring lies this far behind the lips
#: (units of ES0/64, ≈ 1 mm), behind the back wall (11–17 units) so that of the curtain only
#: what the interior leaves open shows; and it lies away from the opening's middle row by this
#: fraction of the rim's height above or below it, under the lips: straight behind the rim
#: the perspective moved it into the opening, a band over the gums and teeth along the lower
#: lip; towards the middle it covered them, and a ring beyond the corners too showed through
#: the smiling cheeks (docs/benchmarks.md, the mouth corners; our choice).
CURTAIN_DEPTH = 20.0
CURTAIN_RING = 0.3
#: The mouth parts lie behind the neutral skin this many times further from the mouth's middle
#: than they are: they follow the lip corners sideways (by their fraction of the half-width)
#: but the mask's skin does not move in depth, so a stretched corner brings skin from further
#: out — further back where the cheek curves away — in front of them. The corners move out
#: by up to 0.22 of the half-width (6.5 of 30 mm at joy 63, viseme 10); without it the lower
#: teeth and the back wall's side lay up to 3.7 mm in front of the cheek below the corner and
#: showed through it (88 pixels at 512², docs/benchmarks.md, the mouth corners; our choice).
CORNER_REACH = 1.25
#: 0-based FAP indices: jaw (3, 14, 15), tongue tip (43, 44, 45), tongue body (46).
JAW_FAPS = (2, 13, 14)
TIP_FAPS = (42, 43, 44)
BODY_FAPS = (45,)
#: Tooth boundaries from the middle (0) to the last tooth seen (1): incisors widest.
UPPER_TEETH = (0.0, 0.17, 0.31, 0.43, 0.55, 0.66, 0.77, 0.87, 1.0)
LOWER_TEETH = (0.0, 0.12, 0.24, 0.37, 0.50, 0.63, 0.76, 0.88, 1.0)
#: Teeth: the photo's white times this ivory tint (our choice).
IVORY = np.array([0.95, 0.91, 0.80])


@dataclass(frozen=True)
class Palette:
    """Colours sampled from the portrait, RGB 0..255 float."""

    lip: np.ndarray
    skin: np.ndarray
    white: np.ndarray


@dataclass(frozen=True)
class Interior:
    """The interior mesh in model mm (neutral) with its motion."""

    points: np.ndarray  # (K, 3) float64
    triangles: np.ndarray  # (T, 3) int64, counter-clockwise seen from +z
    uv: np.ndarray  # (K, 2) float32 into texture
    texture: np.ndarray  # (H, W, 3) uint8 atlas
    linear: np.ndarray  # (3K, 68) float64: displacement (mm) per FAPU, rows x, y, z per point
    eyeballs: tuple[np.ndarray, ...]  # per eye (left, right): the points that follow its pupil


@dataclass(frozen=True)
class Curtain:
    """A dark surface spanning the mouth opening, drawn with the interior behind the teeth,
    tongue and back wall: its rim is the mask's inner-lip contour itself (the deformed
    vertices ``rim``), so a turned head cannot slide it off the lip corners as it slides the
    back wall (11–17 mm behind the lips) — and any surface whose border is the contour covers
    all of the opening on screen, whatever the turn (the winding number of the contour about
    a pixel inside it is ±1, the sum of the signs of the triangles covering it). Points: the
    rim, a ring :data:`CURTAIN_DEPTH` behind it (moved up under the upper lip and down under
    the lower one by :data:`CURTAIN_RING`) and the rim's mean point as far behind; coloured
    like the back wall, lit from the rim to the ring, darkening to the throat in the middle."""

    rim: np.ndarray  # (R,) mask vertex ids of the inner-lip contour, in loop order
    depth: float  # mm
    triangles: np.ndarray  # (4R, 3) int64 into the 2R + 1 points
    uv: np.ndarray  # (2R + 1, 2) float32 into the interior's atlas (its back-wall band)

    def points(self, mask: np.ndarray) -> np.ndarray:
        """(2R + 1, 3) points (mm) for the deformed mask vertices ``mask`` (before the skirt's
        lift and the head's rotation, as the interior's)."""
        rim = mask[self.rim]
        centre = rim.mean(axis=0)
        ring = rim - np.array([0.0, 0.0, self.depth])
        ring[:, 1] += CURTAIN_RING * (rim[:, 1] - centre[1])
        return np.vstack([rim, ring, centre - np.array([0.0, 0.0, self.depth])])


def build_curtain(triangles: np.ndarray, start: int, es0: float, atlas_height: int
                  ) -> Curtain:
    """The :class:`Curtain` of a mask with ``triangles`` (the drawn ones): the loop of its
    boundary edges through vertex ``start`` (feature point 2.2, the inner upper lip's middle),
    walked from there towards its neighbour of smaller id."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]],
                                    triangles[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    nbrs: dict[int, list[int]] = {}
    for a, b in uniq[count == 1].tolist():
        nbrs.setdefault(a, []).append(b)
        nbrs.setdefault(b, []).append(a)

    def two(v: int) -> list[int]:
        if len(nbrs.get(v, ())) != 2:
            raise AnimationError(f"the mask's mouth opening is not a simple loop at vertex {v}")
        return nbrs[v]

    rim = [start, min(two(start))]
    while len(rim) <= len(nbrs):
        a, b = two(rim[-1])
        nxt = b if a == rim[-2] else a
        if nxt == start:
            break
        rim.append(nxt)
    n = len(rim)
    i = np.arange(n)
    j = (i + 1) % n
    centre = np.full(n, 2 * n)
    tris = np.concatenate([np.stack([i, j, n + i], 1), np.stack([j, n + j, n + i], 1),
                           np.stack([n + i, n + j, centre], 1)])
    # the back wall's band (the first of the atlas) along its middle row, from its lit
    # side (texel column 1) to the throat (its middle)
    row = (1 + 0.5 * (BAND - 2)) / atlas_height
    uv = np.array([[1.0 / ATLAS_W, row]] * (2 * n) + [[0.5, row]], np.float32)
    return Curtain(np.array(rim, np.int64), CURTAIN_DEPTH * es0 / 64.0, tris.astype(np.int64),
                   uv)


def _photo(head: HeadModel) -> np.ndarray:
    """The head's (H, W, 3) uint8 portrait; an AnimationError for a head without one."""
    if head.texture is None:
        raise AnimationError(f"head {head.name!r} has no texture: individualise it first")
    return head.texture


def _texel(head: HeadModel, xy_px: np.ndarray) -> np.ndarray:
    """Bilinear photo colour (float RGB) at photo pixel positions (N, 2), pixel centres +0.5."""
    tex = _photo(head).astype(np.float64)
    h, w = tex.shape[:2]
    x = np.clip(xy_px[:, 0] - 0.5, 0, w - 1.001)
    y = np.clip(xy_px[:, 1] - 0.5, 0, h - 1.001)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return ((1 - fy) * ((1 - fx) * tex[y0, x0] + fx * tex[y0, x0 + 1])
            + fy * ((1 - fx) * tex[y0 + 1, x0] + fx * tex[y0 + 1, x0 + 1]))


def _model_to_px(head: HeadModel, xy: np.ndarray) -> np.ndarray:
    o = head.image_origin.astype(np.float64)
    return np.column_stack([xy[:, 0] / head.pixel_mm + o[0], o[1] - xy[:, 1] / head.pixel_mm])


def palette(head: HeadModel) -> Palette:
    """Lip colour (median between the outer and inner lip contours), skin (cheeks and chin)
    and white (the brightest unsaturated tenth of a percent of the person's pixels; a mix of
    skin and white when the photo has none) of ``head``'s portrait."""
    fp, v = head.feature_points, head.vertices.astype(np.float64)

    def around(points: list[np.ndarray]) -> np.ndarray:
        offsets = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], float)
        px = np.concatenate([_model_to_px(head, p[None, :2]) + offsets for p in points])
        return np.median(_texel(head, px), axis=0)

    pairs = [(o, i) for o, i in (("8.1", "2.2"), ("8.2", "2.3"), ("8.5", "2.6"), ("8.6", "2.7"),
                                 ("8.7", "2.8"), ("8.8", "2.9")) if o in fp and i in fp]
    lip = around([(v[fp[o]] + v[fp[i]]) / 2 for o, i in pairs])
    skin = around([v[fp[p]] for p in ("5.1", "5.2", "2.10") if p in fp] or [v[fp["2.1"]]])
    tex = _photo(head).reshape(-1, 3).astype(np.float64)
    person = tex if head.alpha is None else tex[head.alpha.reshape(-1) == 255]
    hi, lo = person.max(axis=1), person.min(axis=1)
    grey = person[(hi - lo) < 0.2 * np.maximum(hi, 1.0)]
    if len(grey) >= 50:
        luma = grey @ np.array([0.299, 0.587, 0.114])
        white = np.median(grey[luma >= np.percentile(luma, 99.9)], axis=0)
    else:  # our choice: no white in the photo, a light version of the skin
        white = 0.4 * skin + 0.6 * 255.0
    return Palette(lip, skin, white)


def _smooth(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """a + t (b − a) per texel, ``t`` (H, W)."""
    return a + t[..., None] * (b - a)


def _teeth_band(bounds: tuple[float, ...], tooth: np.ndarray, gum: np.ndarray,
                dark: np.ndarray, gum_at_top: bool, span: float) -> np.ndarray:
    """Texels of a row of teeth: u across the mouth (tooth ``bounds`` from the middle out,
    ``span`` of the mouth half-width covered), v from the gum side to the biting edge."""
    u = ((np.arange(ATLAS_W) + 0.5) / ATLAS_W * 2 - 1)[None, :] * np.ones((BAND, 1))
    t = ((np.arange(BAND) + 0.5) / BAND)[:, None] * np.ones((1, ATLAS_W))
    if not gum_at_top:
        t = 1.0 - t
    a = np.abs(u)
    b = np.asarray(bounds)
    k = np.clip(np.searchsorted(b, a, side="right") - 1, 0, len(b) - 2)
    p = (a - b[k]) / (b[k + 1] - b[k])  # 0..1 across one tooth
    edge = np.abs(2 * p - 1)
    # rounded tooth: a little darker towards its sides (a soft gap, no line), each tooth a
    # shade of its own, gum scalloped between
    shade = 1.0 - 0.04 * ((k * 7) % 3)
    col = _mix(tooth * shade[..., None], dark, 0.16 * edge ** 3)
    gum_line = 0.2 + 0.12 * edge ** 2
    col = _mix(col, gum, _smooth((gum_line - t) / 0.06))
    col = _mix(col, col * 0.9, _smooth((t - 0.85) / 0.15))  # thinner, darker biting edge
    # the arch turns away from the light towards the mouth corners: towards the dark inside
    return _mix(col, dark, 0.75 * _smooth((a * span - 0.35) / 0.65))


def _tongue_band(lip: np.ndarray, dark: np.ndarray) -> np.ndarray:
    u = ((np.arange(ATLAS_W) + 0.5) / ATLAS_W * 2 - 1)[None, :] * np.ones((BAND, 1))
    t = ((np.arange(BAND) + 0.5) / BAND)[:, None] * np.ones((1, ATLAS_W))
    tongue = np.clip(lip * 1.08 + np.array([12.0, 4.0, 8.0]), 0, 255)
    col = _mix(tongue, tongue * 0.82, np.exp(-(u / 0.05) ** 2) * 0.6)  # the midline groove
    lit = np.exp(-(u / 0.4) ** 2 - ((t - 0.1) / 0.12) ** 2)
    col = _mix(col, np.minimum(tongue * 1.12, 255), lit)
    return _mix(col, dark, _smooth((np.abs(u) - 0.3) / 0.7) * 0.8 + 0.2 * _smooth(t))


def _wall_band(wall: np.ndarray, throat: np.ndarray, split: tuple[float, float]) -> np.ndarray:
    """The back wall: lit inside the cheeks, the throat in the middle of the stretch strip
    (texture rows ``split``)."""
    u = ((np.arange(ATLAS_W) + 0.5) / ATLAS_W * 2 - 1)[None, :] * np.ones((BAND, 1))
    t = ((np.arange(BAND) + 0.5) / BAND)[:, None] * np.ones((1, ATLAS_W))
    mid = 0.5 * (split[0] + split[1])
    r = np.hypot(u / 0.8, (t - mid) / 0.45)
    return _mix(throat, wall, _smooth(r))


def _eye_band(head: HeadModel, box: tuple[float, float, float, float],
              upper: np.ndarray, lower: np.ndarray, pupil: np.ndarray, gap: float,
              colours: Palette) -> np.ndarray:
    """Texels of one eyeball over the model box (x0, x1, y0 bottom, y1 top): the photo
    inside the neutral opening (between the lid polylines ``upper``/``lower``, (n, 2) mm),
    outside it an iris disc around ``pupil`` and the sclera."""
    x0, x1, y0, y1 = box
    x = x0 + (np.arange(ATLAS_W) + 0.5) / ATLAS_W * (x1 - x0)
    y = y1 - (np.arange(BAND) + 0.5) / BAND * (y1 - y0)
    gx, gy = np.meshgrid(x, y)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    photo = _texel(head, _model_to_px(head, xy)).reshape(BAND, ATLAS_W, 3)
    up = np.interp(gx, *upper[np.argsort(upper[:, 0])].T)
    lo = np.interp(gx, *lower[np.argsort(lower[:, 0])].T)
    px = head.pixel_mm
    # the photo up to a pixel and a half beyond the outline: the neutral opening shows it alone
    inside = _smooth((np.minimum(up - gy, gy - lo) + 1.5 * px) / px)
    inside *= (gx > upper[:, 0].min()) & (gx < upper[:, 0].max())
    r_iris = 0.65 * gap
    r = np.hypot(gx - pupil[0], gy - pupil[1])
    in_opening = (r < 0.5 * r_iris) & (gy < up) & (gy > lo)
    iris = (np.median(photo[in_opening], axis=0) if in_opening.any()
            else colours.lip * 0.3)
    # sclera: between the photo's white and the skin around the eye (its light)
    around = photo[(inside == 0) & (r > r_iris)]
    luma = around @ np.array([0.299, 0.587, 0.114])
    skin = (np.median(around[luma >= np.median(luma)], axis=0) if len(around)
            else colours.skin)
    sclera = 0.3 * skin + 0.65 * colours.white
    half = 0.5 * (x1 - x0)
    # the eyeball turns away from the light towards the corners; the upper lid shades it
    shade = 1.0 - 0.2 * ((gx - 0.5 * (x0 + x1)) / half) ** 2
    shade -= 0.15 * _smooth((gy - (pupil[1] + 0.5 * gap)) / (0.6 * gap))
    col = sclera * shade[..., None]
    col = _mix(col, iris, _smooth((r_iris - r) / (0.15 * r_iris)))
    col = _mix(col, iris * 0.45, _smooth((0.4 * r_iris - r) / (0.1 * r_iris)))
    return _mix(col, photo, inside)


@dataclass
class _Part:
    """One grid of the interior: neutral points, motion weights and its texture band."""

    points: np.ndarray  # (ny, nx, 3)
    jaw: np.ndarray  # (ny, nx) weight of the jaw motion
    tip: np.ndarray  # (ny, nx) weight of the tongue-tip FAPs
    body: np.ndarray  # (ny, nx) weight of the tongue-body FAP
    band: np.ndarray  # (BAND, ATLAS_W, 3) float
    across: np.ndarray | None = None  # (ny, nx) (x − mouth centre) / half-width, mouth parts


def _grid(xs: np.ndarray, ys: Callable[[np.ndarray], np.ndarray] | np.ndarray,
          z: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """(ny, nx, 3) points: columns at ``xs``; rows at ``ys`` (an (ny,) array, or a function
    of x giving (ny, nx))."""
    gy = ys(xs) if callable(ys) else np.repeat(np.asarray(ys, float)[:, None], len(xs), 1)
    gx = np.broadcast_to(xs[None, :], gy.shape)
    return np.stack([gx, gy, z(gx, gy)], axis=-1)


def build_interior(head: HeadModel, surface: Callable[[np.ndarray, np.ndarray], np.ndarray],
                   fap_matrix: np.ndarray, corners: np.ndarray,
                   eyes: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]], es0: float
                   ) -> Interior:
    """The interior of ``head``: ``surface(x, y)`` the neutral mask depth (mm), ``fap_matrix``
    (68, 3) mm per FAPU, ``corners`` (2, 68) the x displacement (mm per FAPU) of the inner
    lip corners 2.4 (left) and 2.5 (right), ``eyes`` per eye (left, right) its upper- and
    lower-lid vertex indices, its two corner vertices and its lid gap (mm).

    The mouth parts narrow and widen with the lip corners (each point by its fraction of the
    half-width on its side, our choice): a rounded mouth would otherwise leave the teeth
    and the back wall beside its corners, where the stretched skin lies behind them."""
    v, fp = head.vertices.astype(np.float64), head.feature_points
    s = es0 / 64.0
    colours = palette(head)
    dark = colours.lip * 0.35  # the lit inside of the mouth
    throat = colours.lip * 0.06
    right, left = v[fp["8.4"], 0], v[fp["8.3"], 0]
    cx, hw = 0.5 * (left + right), 0.5 * (left - right)
    slit = v[fp["2.2"], 1]

    def behind(depth: float, recede: float = 0.0) -> Callable[[np.ndarray, np.ndarray],
                                                              np.ndarray]:
        def z(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
            # behind the lips and behind the skin in front of the point (the chin recedes),
            # and behind the skin a smile slides in front of it (CORNER_REACH)
            u = (gx - cx) / hw
            front = np.minimum(surface(gx, np.full_like(gx, slit)), surface(gx, gy))
            front = np.minimum(front, surface(cx + CORNER_REACH * (gx - cx), gy))
            return front - depth * s - recede * s * u * u
        return z

    def across(span: float, n: int) -> np.ndarray:
        return cx + np.linspace(-span, span, n) * hw

    parts: list[_Part] = []
    zero = np.zeros
    # the back wall: three rows on the skull, four on the jaw, both ends at the slit
    xs = cx + np.linspace(-1.0, 1.0, 9) * (hw + 9.0 * s)
    rows = slit + s * np.array([7.0, 3.5, 0.0, 0.0, -4.0, -9.0, -15.0])
    wall = _grid(xs, rows, behind(11.0, 6.0))
    on_jaw = np.repeat((np.arange(7) >= 3).astype(float)[:, None], 9, 1)
    split_t = (3.0 / 6.0 - 0.08, 3.0 / 6.0 + 0.08)
    parts.append(_Part(wall, on_jaw, zero(on_jaw.shape), zero(on_jaw.shape),
                       _wall_band(colours.lip * 0.42, throat, split_t)))
    tooth = (0.88 * colours.white * IVORY) * 0.9 + 0.1 * colours.skin
    gum = colours.lip * 0.85
    # upper teeth: gums hidden under the upper lip, biting edge 1.6 below the lip line,
    # curving up towards the corners (the smile line)
    xs = across(0.92, 13)
    upper = _grid(xs, lambda x: np.stack([
        np.full_like(x, slit + 3.0 * s),
        slit - 0.6 * s + 0.5 * s * ((x - cx) / hw) ** 2,
        slit - 1.6 * s + 0.9 * s * ((x - cx) / hw) ** 2]), behind(2.2, 2.5))
    parts.append(_Part(upper, zero(upper.shape[:2]), zero(upper.shape[:2]),
                       zero(upper.shape[:2]),
                       _teeth_band(UPPER_TEETH, tooth, gum, dark, True, 0.92)))
    # lower teeth: tips 2.6 above the upper biting edge, behind it (the overbite)
    xs = across(0.85, 13)
    lower = _grid(xs, lambda x: np.stack([
        slit + 1.0 * s + 0.4 * s * ((x - cx) / hw) ** 2,
        slit - 2.0 * s + 0.4 * s * ((x - cx) / hw) ** 2,
        np.full_like(x, slit - 9.0 * s)]), behind(3.4, 2.5))
    ones = np.ones(lower.shape[:2])
    parts.append(_Part(lower, ones, zero(ones.shape), zero(ones.shape),
                       _teeth_band(LOWER_TEETH, tooth * 0.9, gum, dark, False, 0.85)))
    # tongue: on the jaw behind the lower teeth, its top arching 1.2 above their tips
    xs = across(0.8, 11)
    u = (xs - cx) / (0.8 * hw)
    top = slit + 1.0 * s + s * (1.2 * (1 - u * u) - 1.0 * u * u)
    fractions = np.array([0.0, 0.25, 0.55, 1.0])
    bottom = slit - 9.0 * s
    tongue = _grid(xs, lambda x: top[None, :] - fractions[:, None] * (top[None, :] - bottom),
                   behind(5.0, 2.0))
    tip = np.exp(-(u / 0.5) ** 2)[None, :] * (1.0 - fractions[:, None]) ** 1.5
    body = np.repeat((1.0 - fractions)[:, None], len(xs), 1)
    parts.append(_Part(tongue, np.ones(tip.shape), tip, body, _tongue_band(colours.lip, dark)))
    # eyeballs: from corner to corner, from below the lower lid to well above the upper one
    eye_points = []
    for upper_ids, lower_ids, corner_ids, gap in eyes:
        # the opening's outline: each lid from corner to corner
        up = np.vstack([v[upper_ids, :2], v[corner_ids, :2]])
        lo = np.vstack([v[lower_ids, :2], v[corner_ids, :2]])
        x0 = min(up[:, 0].min(), lo[:, 0].min()) - EYEBALL_CORNER_MARGIN * gap
        x1 = max(up[:, 0].max(), lo[:, 0].max()) + EYEBALL_CORNER_MARGIN * gap
        y0, y1 = lo[:, 1].min() - 0.5 * gap, up[:, 1].max() + 0.7 * gap
        mid = len(upper_ids) // 2
        pupil = 0.5 * (v[upper_ids[mid], :2] + v[lower_ids[mid], :2])
        ex, ey, hx, hy = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)

        def ball_z(gx: np.ndarray, gy: np.ndarray, ex: float = ex, ey: float = ey,
                   hx: float = hx, hy: float = hy) -> np.ndarray:
            # a ball: close behind the lids across the opening (so that a turned head moves
            # the iris with them), further back above, below and at the corners, so that it
            # stays behind the eye socket's skin where that curves in
            rx, ry = (gx - ex) / hx, (gy - ey) / hy
            return surface(gx, gy) - s * (1.2 + 5.0 * ry ** 2 + 3.0 * rx ** 8)

        ball = _grid(np.linspace(x0, x1, 7), np.linspace(y1, y0, 6), ball_z)
        eye_points.append(ball)
        parts.append(_Part(ball, zero(ball.shape[:2]), zero(ball.shape[:2]),
                           zero(ball.shape[:2]),
                           _eye_band(head, (x0, x1, y0, y1), up, lo, pupil, gap, colours)))
    for part in parts[:4]:
        # beyond the corners (the back wall's sides) the follow fades out towards its edge
        u = (part.points[..., 0] - cx) / hw
        edge = 1.0 + 9.0 * s / hw
        part.across = np.clip(u, -1, 1) * np.clip((edge - np.abs(u)) / (edge - 1.0), 0, 1)
    return _assemble(parts, fap_matrix, corners, len(eye_points))


def _assemble(parts: list[_Part], fap_matrix: np.ndarray, corners: np.ndarray, n_eyes: int
              ) -> Interior:
    """One mesh of the parts (the last ``n_eyes`` are the eyeballs), one atlas of their
    bands, the linear motion of every point."""
    points, tris, uv, rows, eyeballs = [], [], [], [], []
    jaw = np.zeros((3, 68))
    tip = np.zeros((3, 68))
    body = np.zeros((3, 68))
    for k in JAW_FAPS:
        jaw[:, k] = fap_matrix[k]
    for k in TIP_FAPS:
        tip[:, k] = fap_matrix[k]
    for k in BODY_FAPS:
        body[:, k] = fap_matrix[k]
    height = BAND * len(parts)
    start = 0
    for b, part in enumerate(parts):
        ny, nx = part.points.shape[:2]
        idx = start + np.arange(ny * nx).reshape(ny, nx)
        a, bb, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
        # rows go down in y: counter-clockwise seen from +z
        tris.append(np.concatenate([np.stack([a, c, bb], -1).reshape(-1, 3),
                                    np.stack([bb, c, d], -1).reshape(-1, 3)]))
        points.append(part.points.reshape(-1, 3))
        gu, gv = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
        # inset by a texel so that bilinear filtering stays inside the band
        uv.append(np.column_stack([(1 + gu.ravel() * (ATLAS_W - 2)) / ATLAS_W,
                                   (b * BAND + 1 + gv.ravel() * (BAND - 2)) / height]))
        w = np.stack([part.jaw.ravel(), part.tip.ravel(), part.body.ravel()], axis=1)
        row = (w[:, 0, None, None] * jaw + w[:, 1, None, None] * tip
               + w[:, 2, None, None] * body)
        if part.across is not None:
            u = part.across.ravel()[:, None]
            row[:, 0, :] += np.maximum(u, 0.0) * corners[0] + np.maximum(-u, 0.0) * corners[1]
        rows.append(row)
        if b >= len(parts) - n_eyes:
            eyeballs.append(idx.ravel())
        start += ny * nx
    texture = np.clip(np.rint(np.concatenate([p.band for p in parts])), 0, 255).astype(np.uint8)
    return Interior(np.concatenate(points), np.concatenate(tris).astype(np.int64),
                    np.concatenate(uv).astype(np.float32), texture,
                    np.ascontiguousarray(np.concatenate(rows).reshape(-1, 68)),
                    tuple(eyeballs))
