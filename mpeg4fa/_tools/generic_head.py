"""The generator of the generic head: a half-cut 3-D face mask built by this project
(paper Section 2).

:func:`build_generic_head` constructs the mask from an explicit layout of the MPEG-4 feature
points that lie on the face (mm, neutral face: mouth closed with the lips touching, eyelids
tangent to the iris), contour rings around eyes and lips, and a graded fill; a Delaunay
triangulation of the front projection is cut to the outline, the mouth slit is opened (the
inner upper and lower lip contours are distinct vertices at the same place), and depth comes
from an analytic face relief whose rim lies in the plane z = 0. The result is committed as
``mpeg4fa/data/head/generic.ply`` + ``generic.json`` (``python -m
mpeg4fa._tools.generic_head`` regenerates it); :func:`mpeg4fa.fdp.generic_head.generic_head`
loads it.

Our choices (the FDP table was not available, facts §8.2): 3.7/3.8 are the outer and
3.11/3.12 the inner eye corners (left/right), 2.11/2.12 the chin corners, 2.13/2.14 the jaw
corners, 8.9/8.10 the peaks of the Cupid's bow (left/right).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.path import Path as PolyPath
from scipy.spatial import Delaunay

from mpeg4fa.fdp.generic_head import GENERIC_PATH
from mpeg4fa.fdp.head_model import (
    FACE,
    HINDBRAIN,
    LOWER_LIP,
    NECK,
    UPPER_LIP,
    VERTEX_STEP,
    HeadModel,
)

# -- layout (mm): +x = the face's own left ---------------------------------------------------
EYE_CENTRE_X, EYE_Y, EYE_HALF_WIDTH, EYE_HALF_HEIGHT = 32.0, 35.0, 15.0, 5.5
MOUTH_Y, MOUTH_INNER_HALF_WIDTH = -43.0, 22.0
CHIN_BOTTOM_Y, JAW_ANGLE = -84.0, (62.0, -48.0)
NECK_HALF_WIDTH, NECK_BOTTOM_Y = 45.0, -140.0
TOP_CENTRE_Y, TOP_HALF_HEIGHT, HEAD_HALF_WIDTH = 10.0, 90.0, 72.0
NECK_JOINT = (0.0, -52.0, -10.0)
#: Gap used only while triangulating, so that Delaunay keeps the two lip contours apart.
_SLIT_GAP = 2.4


def _mirror(points: dict[str, tuple[float, float]], pairs: dict[str, str]) -> None:
    for left, right in pairs.items():
        x, y = points[left]
        points[right] = (-x, y)


def _eye_arc(sign: float, upper: bool) -> np.ndarray:
    """Five points of one eyelid contour between the corners (lens profile)."""
    t = np.array([-0.8, -0.45, 0.0, 0.45, 0.8])
    x = EYE_CENTRE_X * sign + t * EYE_HALF_WIDTH
    y = EYE_Y + (1 if upper else -1) * EYE_HALF_HEIGHT * (1 - t**2) ** 0.7
    return np.column_stack([x, y])


def eyelid_profile(t: np.ndarray) -> np.ndarray:
    """Opening of the eye at fraction ``t`` of the half width, relative to its middle."""
    return (1 - np.clip(np.asarray(t), -1, 1) ** 2) ** 0.7


def _inner_lip_y(x: np.ndarray) -> np.ndarray:
    return MOUTH_Y - 0.5 * (np.asarray(x) / MOUTH_INNER_HALF_WIDTH) ** 2


def _lip_contours() -> dict[str, np.ndarray]:
    """Inner contour (x from right corner to left corner), outer upper and outer lower."""
    xi = np.linspace(-MOUTH_INNER_HALF_WIDTH, MOUTH_INNER_HALF_WIDTH, 9)
    inner = np.column_stack([xi, _inner_lip_y(xi)])
    outer_upper = np.array([(-25, -44), (-19.5, -40.6), (-13, -37.6), (-8.5, -36.3),
                            (-4.5, -35.4), (0, -36.4), (4.5, -35.4), (8.5, -36.3),
                            (13, -37.6), (19.5, -40.6), (25, -44)], float)
    outer_lower = np.array([(-25, -44), (-19, -48.6), (-12, -51.6), (-6, -52.8), (0, -53.1),
                            (6, -52.8), (12, -51.6), (19, -48.6), (25, -44)], float)
    return {"inner": inner, "outer_upper": outer_upper, "outer_lower": outer_lower}


def _feature_layout() -> dict[str, tuple[float, float]]:
    lips = _lip_contours()
    inner, ou, ol = lips["inner"], lips["outer_upper"], lips["outer_lower"]
    up = _eye_arc(1, True)
    lo = _eye_arc(1, False)
    p: dict[str, tuple[float, float]] = {
        "3.5": tuple(0.5 * (up[2] + lo[2])), "3.1": tuple(up[2]), "3.3": tuple(lo[2]),
        "3.7": (EYE_CENTRE_X + EYE_HALF_WIDTH, EYE_Y),
        "3.11": (EYE_CENTRE_X - EYE_HALF_WIDTH, EYE_Y),
        "4.1": (17.0, 49.5), "4.3": (33.0, 54.0), "4.5": (49.0, 49.0),
        "5.1": (40.0, -26.0), "5.3": (45.0, 11.0),
        "9.1": (13.0, -15.0), "9.3": (0.0, -5.0), "9.15": (0.0, -20.0),
        "2.1": (0.0, CHIN_BOTTOM_Y), "2.10": (0.0, -70.0), "2.11": (17.0, -79.0),
        "2.13": (JAW_ANGLE[0] - 4.0, JAW_ANGLE[1] + 2.0),
        "2.2": tuple(inner[4]), "2.3": tuple(inner[4]), "2.4": tuple(inner[8]),
        "2.6": tuple(inner[6]), "2.8": tuple(inner[6]),
        "8.1": tuple(ou[5]), "8.9": tuple(ou[6]), "8.5": tuple(ou[8]), "8.3": tuple(ou[10]),
        "8.2": tuple(ol[4]), "8.7": tuple(ol[6]),
    }
    _mirror(p, {"3.5": "3.6", "3.1": "3.2", "3.3": "3.4", "3.7": "3.8", "3.11": "3.12",
                "4.1": "4.2", "4.3": "4.4", "4.5": "4.6", "5.1": "5.2", "5.3": "5.4",
                "9.1": "9.2", "2.11": "2.12", "2.13": "2.14", "2.4": "2.5", "2.6": "2.7",
                "2.8": "2.9", "8.9": "8.10", "8.5": "8.6", "8.3": "8.4", "8.7": "8.8"})
    return p


def jaw_line(x: np.ndarray) -> np.ndarray:
    """y of the lower edge of the jaw (front projection) at ``x``."""
    return CHIN_BOTTOM_Y + (JAW_ANGLE[1] - CHIN_BOTTOM_Y) * (np.abs(x) / JAW_ANGLE[0]) ** 2


def _side_half_width(y: np.ndarray) -> np.ndarray:
    """Half width of the face below the top ellipse (72 mm at y = 10 → 62 at the jaw)."""
    t = np.clip((TOP_CENTRE_Y - np.asarray(y)) / (TOP_CENTRE_Y - JAW_ANGLE[1]), 0, 1.2)
    # slightly convex, so that no three rim points are collinear
    return HEAD_HALF_WIDTH - (HEAD_HALF_WIDTH - JAW_ANGLE[0]) * t + 4.0 * t * (1.0 - t)


def _outline() -> np.ndarray:
    """The rim polygon, counter-clockwise, starting at the right side of the neck bottom."""
    pts = []
    nb = NECK_BOTTOM_Y
    for x in np.linspace(-NECK_HALF_WIDTH, NECK_HALF_WIDTH, 11)[1:-1]:  # neck bottom
        pts.append((x, nb))
    for y in np.linspace(nb, -74.0, 9):  # left side of the neck
        pts.append((NECK_HALF_WIDTH, y))
    pts += [(NECK_HALF_WIDTH + 5.0, -66.0), (JAW_ANGLE[0] - 3.0, -57.5)]
    for y in np.linspace(JAW_ANGLE[1] - 2.0, TOP_CENTRE_Y, 8)[:-1]:  # left side of the face
        pts.append((_side_half_width(y)[()], y))
    for a in np.linspace(0.0, np.pi, 27)[:-1]:  # top ellipse
        pts.append((HEAD_HALF_WIDTH * np.cos(a), TOP_CENTRE_Y + TOP_HALF_HEIGHT * np.sin(a)))
    for y in np.linspace(TOP_CENTRE_Y, JAW_ANGLE[1] - 2.0, 8)[:-1]:
        pts.append((-_side_half_width(y)[()], y))
    pts += [(-(JAW_ANGLE[0] - 3.0), -57.5), (-(NECK_HALF_WIDTH + 5.0), -66.0)]
    for y in np.linspace(-74.0, nb, 9):
        pts.append((-NECK_HALF_WIDTH, y))
    return np.array(pts, float)


def _spacing(p: np.ndarray) -> np.ndarray:
    """Target vertex spacing (mm) of the fill: fine around eyes and mouth, coarse elsewhere."""
    x, y = p[:, 0], p[:, 1]
    d_eye = np.minimum(np.hypot(x - EYE_CENTRE_X, (y - EYE_Y) * 1.6),
                       np.hypot(x + EYE_CENTRE_X, (y - EYE_Y) * 1.6))
    d_mouth = np.hypot(x / 1.3, (y - MOUTH_Y) * 1.2)
    d_nose = np.hypot(x * 1.2, y - 5.0)
    s = 11.5 * np.ones(len(p))
    s = np.minimum(s, 3.6 + 0.35 * np.maximum(d_eye - 16.0, 0))
    s = np.minimum(s, 3.8 + 0.30 * np.maximum(d_mouth - 26.0, 0))
    s = np.minimum(s, 5.0 + 0.25 * np.maximum(d_nose - 18.0, 0))
    return s


def _gauss(x: np.ndarray, y: np.ndarray, cx: float, cy: float, sx: float, sy: float
           ) -> np.ndarray:
    return np.exp(-0.5 * (((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def depth(xy: np.ndarray) -> np.ndarray:
    """Relief z (mm) of the generic face at front-projection points ``xy``; 0 on the rim."""
    x, y = xy[:, 0].astype(np.float64), xy[:, 1].astype(np.float64)
    a = np.where(y >= TOP_CENTRE_Y, HEAD_HALF_WIDTH, _side_half_width(y))
    rho2 = (x / a) ** 2 + (np.maximum(y - TOP_CENTRE_Y, 0) / TOP_HALF_HEIGHT) ** 2
    z = 66.0 * np.maximum(1 - rho2, 0) ** 0.5
    for s in (1.0, -1.0):
        z += -8.0 * _gauss(x, y, s * EYE_CENTRE_X, EYE_Y + 1, 13, 9)
        z += 4.0 * _gauss(x, y, s * EYE_CENTRE_X, EYE_Y, 8, 5)
        z += 3.0 * _gauss(x, y, s * 30.0, 51.0, 14, 4.5)
        z += 4.0 * _gauss(x, y, s * 45.0, 9.0, 12, 10)
        z += 5.5 * _gauss(x, y, s * 13.0, -14.0, 4.5, 4)
    # nose: a ridge whose height and width follow y from the nasion to the base
    ys = np.array([46, 34, 15, 0, -5, -12, -18, -23], float)
    hs = np.array([0, 5, 11, 19, 21, 15, 7, 0], float)
    ws = np.array([7, 5.5, 6, 7.5, 8, 9, 9, 9], float)
    h = np.interp(-y, -ys, hs)
    w = np.interp(-y, -ys, ws)
    z += h * np.exp(-0.5 * (x / w) ** 2)
    z += 5.0 * _gauss(x, y, 0, MOUTH_Y + 1.5, 18, 7) + 2.0 * _gauss(x, y, 0, MOUTH_Y + 3, 10, 4)
    z += 6.0 * _gauss(x, y, 0, -71.0, 14, 8)
    # below the jaw line the surface falls back to the neck
    neck = 42.0 * np.maximum(1 - (x / NECK_HALF_WIDTH) ** 2, 0) ** 0.5
    t = _smoothstep((jaw_line(x) - y) / 9.0)
    z = (1 - t) * z + t * neck
    # the rim itself sits on z = 0
    return z


def _fill_points(outline: PolyPath, fixed: np.ndarray) -> np.ndarray:
    """Greedy Poisson-disc fill with the spacing of :func:`_spacing` (deterministic)."""
    step = 1.5
    xs = np.arange(-HEAD_HALF_WIDTH, HEAD_HALF_WIDTH + step, step)
    ys = np.arange(NECK_BOTTOM_Y, TOP_CENTRE_Y + TOP_HALF_HEIGHT + step, step)
    gx, gy = np.meshgrid(xs, ys)
    gx = gx + (np.arange(len(ys))[:, None] % 2) * step / 2
    cand = np.column_stack([gx.ravel(), gy.ravel()])
    cand = cand[outline.contains_points(cand, radius=-2.0)]
    for sx in (1.0, -1.0):  # nothing inside the eye openings but their own strips
        e = (((cand[:, 0] - sx * EYE_CENTRE_X) / (EYE_HALF_WIDTH + 2.0)) ** 2
             + ((cand[:, 1] - EYE_Y) / (EYE_HALF_HEIGHT + 2.0)) ** 2)
        cand = cand[e >= 1.0]
    spacing = _spacing(cand)
    order = np.lexsort((cand[:, 0], cand[:, 1], spacing))
    accepted = [tuple(p) for p in fixed]
    acc = np.array(accepted)
    acc_s = np.concatenate([_spacing(fixed) * 0.8])
    for i in order:
        p, s = cand[i], spacing[i]
        d = np.hypot(acc[:, 0] - p[0], acc[:, 1] - p[1])
        if np.all(d >= np.maximum(s, acc_s) * 0.999):
            acc = np.vstack([acc, p])
            acc_s = np.append(acc_s, s)
    return acc[len(fixed):]


def _close_notches(tri: np.ndarray, xy: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Fill the notches Delaunay can leave where a cut (outline, slit) skipped a contour
    edge: every boundary vertex that is not on the rim or the slit gets the triangle that
    joins it to its two boundary neighbours (counter-clockwise)."""
    while True:
        edges: dict[tuple[int, int], int] = {}
        for t in tri:
            for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
                key = (min(a, b), max(a, b))
                edges[key] = edges.get(key, 0) + 1
        nbrs: dict[int, list[int]] = {}
        for (a, b), count in edges.items():
            if count == 1:
                nbrs.setdefault(int(a), []).append(int(b))
                nbrs.setdefault(int(b), []).append(int(a))
        stray = [v for v in sorted(nbrs) if not allowed[v] and len(nbrs[v]) == 2]
        if not stray:
            return tri
        v = stray[0]
        a, b = nbrs[v]
        p, q, r = xy[a], xy[v], xy[b]
        cross = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        tri = np.vstack([tri, [a, v, b] if cross > 0 else [a, b, v]])


def build_generic_head() -> HeadModel:
    """Construct the generic mask (deterministic; ~900 triangles)."""
    layout = _feature_layout()
    lips = _lip_contours()
    outline_pts = _outline()
    outline = PolyPath(np.vstack([outline_pts, outline_pts[:1]]), closed=True)

    # fixed vertices: (kind, xy) — kinds tell regions and the slit duplicates
    fixed: list[tuple[str, tuple[float, float]]] = []
    for p in outline_pts:
        fixed.append(("rim", tuple(p)))
    inner = lips["inner"]
    for i, p in enumerate(inner):
        if i in (0, len(inner) - 1):
            fixed.append(("corner", tuple(p)))
        else:
            fixed.append(("inner_upper", tuple(p)))
            fixed.append(("inner_lower", tuple(p)))
    for p in lips["outer_upper"][1:-1]:
        fixed.append(("outer_upper", tuple(p)))
    for p in lips["outer_lower"][1:-1]:
        fixed.append(("outer_lower", tuple(p)))
    fixed += [("outer_corner", tuple(lips["outer_upper"][0])),
              ("outer_corner", tuple(lips["outer_upper"][-1]))]
    # one middle row in each red lip
    ou = np.interp(inner[1:-1, 0], lips["outer_upper"][:, 0], lips["outer_upper"][:, 1])
    ol = np.interp(inner[1:-1, 0], lips["outer_lower"][:, 0], lips["outer_lower"][:, 1])
    for x, yi, yu, yl in zip(inner[1:-1, 0], inner[1:-1, 1], ou, ol, strict=True):
        fixed.append(("upper_red", (x, 0.5 * (yi + yu))))
        fixed.append(("lower_red", (x, 0.5 * (yi + yl))))
    eyes = []  # per eye: (left corner, upper arc, middle row, lower arc, right corner)
    for s in (1.0, -1.0):
        c = (s * EYE_CENTRE_X, EYE_Y)
        up, lo = _eye_arc(s, True), _eye_arc(s, False)
        start = len(fixed)
        fixed.append(("eye_corner", (c[0] - EYE_HALF_WIDTH, EYE_Y)))
        fixed.append(("eye_corner", (c[0] + EYE_HALF_WIDTH, EYE_Y)))
        for p in up:
            fixed.append(("lid_upper", tuple(p)))
        for p in lo:
            fixed.append(("lid_lower", tuple(p)))
        for p in 0.5 * (up + lo):  # the middle row; its centre is the pupil
            fixed.append(("eye_mid", tuple(p)))
        eyes.append((start, list(range(start + 2, start + 7)), list(range(start + 12, start + 17)),
                     list(range(start + 7, start + 12)), start + 1))
        # a ring of skin around the eye keeps the lids' triangles well shaped
        for a in np.linspace(0, 2 * np.pi, 15)[:-1]:
            fixed.append(("eye_ring", (c[0] + (EYE_HALF_WIDTH + 4.0) * np.cos(a),
                                       EYE_Y + (EYE_HALF_HEIGHT + 4.5) * np.sin(a))))
    labelled = {tuple(np.round(xy, 6)) for _, xy in fixed}
    for xy in layout.values():
        if tuple(np.round(xy, 6)) not in labelled:
            fixed.append(("feature", xy))
            labelled.add(tuple(np.round(xy, 6)))

    kinds = [k for k, _ in fixed]
    fixed_xy = np.array([xy for _, xy in fixed], float)
    fill = _fill_points(outline, fixed_xy)
    xy = np.vstack([fixed_xy, fill])
    kinds += ["fill"] * len(fill)
    kinds_arr = np.array(kinds)

    # triangulate with the slit held open, then cut to the outline and the slit
    tri_xy = xy.copy()
    tri_xy[kinds_arr == "inner_upper", 1] += _SLIT_GAP / 2
    tri_xy[kinds_arr == "inner_lower", 1] -= _SLIT_GAP / 2
    tri = Delaunay(tri_xy).simplices
    cent = tri_xy[tri].mean(axis=1)
    keep = outline.contains_points(cent)
    up = tri_xy[kinds_arr == "inner_upper"]
    lo = tri_xy[kinds_arr == "inner_lower"]
    slit = np.vstack([inner[:1], up, inner[-1:], lo[::-1]])
    keep &= ~PolyPath(np.vstack([slit, slit[:1]]), closed=True).contains_points(cent)
    # the eye openings are strips of three rows (upper lid, middle, lower lid) so that a lid
    # closes onto the other one without folding over
    eye_tris = []
    for cl, up_i, mid_i, lo_i, cr in eyes:
        lens = xy[[cl, *up_i, cr, *lo_i[::-1]]]
        keep &= ~PolyPath(np.vstack([lens, lens[:1]]), closed=True).contains_points(cent)
        cols = list(zip(up_i, mid_i, lo_i, strict=True))
        eye_tris += [(cl, cols[0][0], cols[0][1]), (cl, cols[0][1], cols[0][2]),
                     (cols[-1][0], cr, cols[-1][1]), (cols[-1][1], cr, cols[-1][2])]
        for (u0, m0, l0), (u1, m1, l1) in zip(cols[:-1], cols[1:], strict=True):
            eye_tris += [(u0, u1, m1), (u0, m1, m0), (m0, m1, l1), (m0, l1, l0)]
    tri = np.vstack([tri[keep], np.array(eye_tris)])
    keep = np.ones(len(tri), bool)
    # counter-clockwise seen from +z; slivers along the hull are dropped
    a, b, c = (tri_xy[tri[:, k]] for k in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep &= np.abs(cross) > 0.5
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    tri = tri[keep]
    tri = _close_notches(tri, tri_xy, np.isin(kinds_arr, ("rim", "corner", "inner_upper",
                                                          "inner_lower")))
    # drop vertices no triangle uses, then order vertices and triangles top-down
    used = np.unique(tri)
    remap = -np.ones(len(xy), np.int64)
    order = used[np.lexsort((xy[used, 0], -xy[used, 1]))]
    remap[order] = np.arange(len(order))
    xy, kinds_arr, tri = xy[order], kinds_arr[order], remap[tri]
    tri = tri[np.lexsort((tri.max(axis=1), tri.min(axis=1)))]

    z = depth(xy)
    z[kinds_arr == "rim"] = 0.0
    vertices = np.column_stack([xy, z])
    vertices = np.rint(vertices / VERTEX_STEP) * VERTEX_STEP

    fp: dict[str, int] = {}
    for label, p in layout.items():
        d = np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])
        cands = np.flatnonzero(d < 1e-6)
        if label in ("2.3", "2.8", "2.9"):
            cands = [i for i in cands if kinds_arr[i] == "inner_lower"]
        elif label in ("2.2", "2.6", "2.7"):
            cands = [i for i in cands if kinds_arr[i] == "inner_upper"]
        fp[label] = int(cands[0])

    regions = np.full(len(xy), FACE, np.uint8)
    upper = np.isin(kinds_arr, ("inner_upper", "upper_red"))
    lower = np.isin(kinds_arr, ("inner_lower", "lower_red"))
    regions[upper] = UPPER_LIP
    regions[lower] = LOWER_LIP
    x, y = xy[:, 0], xy[:, 1]
    below_jaw = y < jaw_line(x) - 4.0
    regions[below_jaw & ~upper & ~lower] = NECK
    a = np.where(y >= TOP_CENTRE_Y, HEAD_HALF_WIDTH, _side_half_width(y))
    rho = np.sqrt((x / a) ** 2 + (np.maximum(y - TOP_CENTRE_Y, 0) / TOP_HALF_HEIGHT) ** 2)
    hind = (rho > 0.8) & (y > JAW_ANGLE[1] + 8) & (regions == FACE)
    regions[hind] = HINDBRAIN
    static = ((kinds_arr == "rim") & (y > JAW_ANGLE[1] - 1)) | (y < NECK_BOTTOM_Y + 10)
    static |= (regions == HINDBRAIN) & (rho > 0.9)

    lo_, hi_ = xy.min(axis=0), xy.max(axis=0)
    uv = np.column_stack([(x - lo_[0]) / (hi_[0] - lo_[0]), (hi_[1] - y) / (hi_[1] - lo_[1])])
    return HeadModel(vertices, tri, uv, regions, fp, static, NECK_JOINT, name="generic")


def write_generic_head(path: Path = GENERIC_PATH) -> HeadModel:
    """Regenerate the committed data files."""
    from mpeg4fa.fdp.head_model import save_head
    head = build_generic_head()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_head(head, path)
    return head


if __name__ == "__main__":
    h = write_generic_head()
    print(f"{len(h.vertices)} vertices, {len(h.triangles)} triangles → {GENERIC_PATH}")
