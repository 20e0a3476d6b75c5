"""The face's relief continues onto the image plane around the mask (issue 22, head turns).

The mask's rim lies on the image plane (z = 0, :func:`mpeg4fa.animation.individualise.
flatten_rim`) and its relief rises from there at up to :data:`~mpeg4fa.animation.
individualise.RIM_SLOPE` = 2.75 mm per mm: the default head climbs 0 → 12 mm over the first
5 mm and ≈ 35 mm over 15 mm. Turned by 20° that band is seen edge-on on the far side (its
5 mm of photo drawn in ≈ 0.6 mm): the photo just inside the rim vanishes, the face content
10 mm further in sits against the plane's undisplaced copy of what lies outside the rim
(outer cheek, ear, jaw shadow), a hard step with the feature lines broken or doubled — the
2½-D parallax between the relief and the flat plane (docs/benchmarks.md, Edge quality).

The *skirt* spreads that fall over a wider band on both sides of the rim: one static depth
field ``L(x, y)`` (mm, a function of the position over the photo) is added to every
point of the head — mask, interior, rigid overlay and image plane alike, so their relative
depths (what hides what) do not change — that is :data:`SKIRT_HEIGHT_MM` on the rim and falls
to 0 by a smoothstep of the distance to the rim, over :data:`SKIRT_INNER_MM` inside and
:data:`SKIRT_OUTER_MM` outside. The rim band now rises 35 → 41 mm over its first 5 mm
instead of 0 → 12, and the plane around the mask (outer cheek, ear, hair, sides of the neck)
leans back to the flat plane over 60 mm, so a turned head compresses and stretches them
smoothly instead of cutting the face against them. Beyond both widths nothing moves: the
face's own relief, the mouth and the eyes are as before.

The mask and the interior take the field where they are after the deformation (a table
every :data:`SKIRT_GRID_MM`, bilinear): a vertex the face moves under the rigid glasses (a
lid in a blink) keeps its depth below them. The field's gradient still limits how high it can
be: at 40 mm a blink brings the mask through the overlay's 2 mm at the outer frame corners.

Our choice (the standard draws a 3-D head, not a photo over a plane): the field, its shape
(smoothstep, flat at the rim from both sides so the 16-pixel plane grid follows it), its
height and widths, chosen on the head-turn frames at 256² (docs/benchmarks.md, Edge quality).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SKIRT_GRID_MM", "SKIRT_HEIGHT_MM", "SKIRT_INNER_MM", "SKIRT_OUTER_MM",
           "SKIRT_PLANE_INNER_MM", "LiftField", "lift_field", "rim_lift"]

#: Height of the field on the mask's rim, mm (towards the viewer).
SKIRT_HEIGHT_MM = 35.0
#: Distance from the rim over which it falls to 0 inside the mask and outside it, mm.
SKIRT_INNER_MM = 20.0
SKIRT_OUTER_MM = 60.0
#: The image plane's fall inside the mask (mm): hidden there but where the rim's feather
#: shows it, so wider than the mask's — a flatter ridge, which its 16-pixel grid follows
#: within ≈ 4 mm — and below the mouth's interior at the mouth corners.
SKIRT_PLANE_INNER_MM = 30.0
#: Spacing (mm) of the table the deformed mask and the interior look the field up in.
SKIRT_GRID_MM = 2.0


def rim_lift(points: np.ndarray, segments: np.ndarray, height: float = SKIRT_HEIGHT_MM,
             inner: float = SKIRT_INNER_MM, outer: float = SKIRT_OUTER_MM) -> np.ndarray:
    """(N,) mm: the field at ``points`` ((N, 2) neutral x, y, mm) for the rim ``segments``
    ((E, 2, 2): both ends' x, y, a closed outline): ``height·(1 − s(d / w))``, s the
    smoothstep ``t²(3 − 2t)`` of t clipped to 0..1, d the distance to the nearest segment, w
    ``inner`` for points inside the outline (even-odd rule, a ray towards +x) and ``outer``
    for the others. Plain float64 operations in a fixed order (deform.js: the same)."""
    p = np.asarray(points, np.float64)
    n = len(p)
    dist = np.full(n, np.inf)
    inside = np.zeros(n, bool)
    px, py = p[:, 0], p[:, 1]
    for (ax, ay), (bx, by) in np.asarray(segments, np.float64):
        dx, dy = bx - ax, by - ay
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
        ex, ey = px - (ax + t * dx), py - (ay + t * dy)
        np.minimum(dist, np.sqrt(ex * ex + ey * ey), out=dist)
        crosses = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + (py - ay) * dx / dy
        inside ^= crosses & (px < x_at)
    t = np.minimum(dist / np.where(inside, inner, outer), 1.0)
    return height * (1.0 - t * t * (3.0 - 2.0 * t))


@dataclass(frozen=True)
class LiftField:
    """:func:`rim_lift` tabulated every ``step`` mm from ``origin`` (x, y of ``values[0, 0]``,
    rows along y), 0 outside the table (which reaches the outer width beyond the rim)."""

    origin: np.ndarray
    step: float
    values: np.ndarray

    def at(self, points: np.ndarray) -> np.ndarray:
        """(N,) mm: the field at ``points``' x, y ((N, ≥2) mm), bilinear between the table's
        nodes (deform.js: the same operations)."""
        ny, nx = self.values.shape
        gx = (points[:, 0] - self.origin[0]) / self.step
        gy = (points[:, 1] - self.origin[1]) / self.step
        inside = (gx >= 0) & (gx <= nx - 1) & (gy >= 0) & (gy <= ny - 1)
        i = np.clip(np.floor(gx), 0, nx - 2).astype(np.int64)
        j = np.clip(np.floor(gy), 0, ny - 2).astype(np.int64)
        fx, fy = gx - i, gy - j
        v = self.values
        out = ((v[j, i] * (1 - fx) + v[j, i + 1] * fx) * (1 - fy)
               + (v[j + 1, i] * (1 - fx) + v[j + 1, i + 1] * fx) * fy)
        return np.where(inside, out, 0.0)


def lift_field(segments: np.ndarray, height: float = SKIRT_HEIGHT_MM,
               step: float = SKIRT_GRID_MM) -> LiftField:
    """The field of :func:`rim_lift` (``height``, default widths) for the rim ``segments`` as
    a table over their bounding box grown by the outer width (so 0 on its border)."""
    seg = np.asarray(segments, np.float64).reshape(-1, 2)
    if not len(seg):
        return LiftField(np.zeros(2), step, np.zeros((2, 2)))
    lo = np.floor(seg.min(axis=0)) - SKIRT_OUTER_MM
    n = (np.ceil((seg.max(axis=0) + SKIRT_OUTER_MM - lo) / step)).astype(np.int64) + 1
    gx, gy = np.meshgrid(lo[0] + step * np.arange(n[0]), lo[1] + step * np.arange(n[1]))
    values = rim_lift(np.column_stack([gx.ravel(), gy.ravel()]), segments, height)
    return LiftField(lo, step, values.reshape(n[1], n[0]))
