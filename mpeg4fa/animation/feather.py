"""The mask's rim fades into the image plane behind it (issue 22, the jaw seam).

The mask is cut from the photo and drawn over the image plane, which carries the same photo
undeformed. Where the mask deforms next to its rim — the jaw drops, and the photo's jaw
shadow, which crosses the rim at the side of the neck, moves down with it while the plane's
neck beside the rim stays — the two copies of the photo meet at the rim with a hard step (up
to 107 of 255 at 256², docs/benchmarks.md). The mask's triangles are large (≈ 14 mm at the
jaw), so no fall-off of the vertex displacements towards the rim can remove it: the texture
inside one triangle follows its far vertex. Instead the mask is blended over the plane with
an alpha that rises from 0 on its rim to 255 at :data:`FEATHER_MM` inside (a smoothstep of
the distance in the photo), so the deformed photo fades into the undeformed one over a few
pixels and no edge is left where they meet. The rim then needs no anti-aliasing (the mask's
alpha is 0 there): only the mask's other boundary edges, the lip and eye openings, are
smoothed.

The alpha is a table over the texture (the mask's uv is the photo), so the band moves with
the mask. Triangles whose texels are all 255 are listed first and drawn as opaque
(``TexturedMesh.opaque_triangles``), so that the plane behind the face is still never
textured there.

Our choice (the standard draws a 3-D head, not a photo over a plane): the width, the
smoothstep, the rim as the mask's boundary edges on z = 0
(:func:`rim_edges`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.fdp.head_model import HeadModel

__all__ = ["FEATHER_MM", "Feather", "boundary_edges", "feather_alpha", "rim_edges", "rim_feather",
           "texel_counts"]

#: Width of the band (mm, in the photo) over which the mask fades in from its rim.
FEATHER_MM = 6.0


@dataclass(frozen=True)
class Feather:
    """The mask's alpha table (texture size), its triangles with the opaque ones first and
    their count, the rim (vertex pairs) and the rim as segments in texels ((E, 2, 2): x, y
    of both ends)."""

    alpha: np.ndarray
    triangles: np.ndarray
    opaque: int
    rim: np.ndarray
    segments: np.ndarray


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """(E, 2) vertex pairs (smaller first, sorted) of the edges of one triangle only."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]],
                                    triangles[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    return uniq[count == 1]


def rim_edges(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(E, 2) vertex pairs of the mask's rim: the boundary edges lying on z = 0, where
    :func:`mpeg4fa.animation.individualise.flatten_rim` puts the rim; the lip and eye
    openings are boundaries too, but not on z = 0."""
    rim = boundary_edges(triangles)
    return rim[(vertices[rim[:, 0], 2] == 0) & (vertices[rim[:, 1], 2] == 0)]


def texel_counts(triangles: np.ndarray, uv: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """(T,) how many texels flagged in ``flags`` ((H, W) bool) each triangle's fragments can
    sample: the texels within two of its uv bounding box. A fragment's (u, v) is a convex
    combination of the corners' (perspective-correct interpolation, also after clipping), and
    its bilinear footprint reaches at most one texel, plus one for the rounding to 1/256,
    beyond the box (mpeg4fa.render.rasterizer._texel_grid)."""
    th, tw = flags.shape
    u = uv[triangles, 0].astype(np.float64) * tw - 0.5
    v = uv[triangles, 1].astype(np.float64) * th - 0.5
    x0 = np.clip(np.floor(u.min(axis=1)).astype(np.int64) - 2, 0, tw - 1)
    x1 = np.clip(np.floor(u.max(axis=1)).astype(np.int64) + 3, 0, tw - 1)
    y0 = np.clip(np.floor(v.min(axis=1)).astype(np.int64) - 2, 0, th - 1)
    y1 = np.clip(np.floor(v.max(axis=1)).astype(np.int64) + 3, 0, th - 1)
    area = np.zeros((th + 1, tw + 1), dtype=np.int64)  # summed-area table of the flags
    area[1:, 1:] = np.cumsum(np.cumsum(flags, axis=0), axis=1)
    return area[y1 + 1, x1 + 1] - area[y0, x1 + 1] - area[y1 + 1, x0] + area[y0, x0]


def feather_alpha(segments: np.ndarray, shape: tuple[int, int], width_px: float
                  ) -> np.ndarray:
    """(H, W) uint8: ``round(255·s(d / width_px))``, s the smoothstep ``t²(3 − 2t)`` of t
    clipped to 0..1, d the distance (texels) from each texel centre to the nearest of the
    ``segments``; 255 beyond the band. Each segment only visits the texels of its bounding
    box grown by the width."""
    h, w = shape
    dist = np.full((h, w), float(width_px))
    for (ax, ay), (bx, by) in segments:
        x0 = max(int(np.floor(min(ax, bx) - width_px)), 0)
        x1 = min(int(np.ceil(max(ax, bx) + width_px)), w)
        y0 = max(int(np.floor(min(ay, by) - width_px)), 0)
        y1 = min(int(np.ceil(max(ay, by) + width_px)), h)
        if x0 >= x1 or y0 >= y1:
            continue
        py, px = np.mgrid[y0:y1, x0:x1] + 0.5
        dx, dy = bx - ax, by - ay
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0, 1)
        d = np.hypot(px - (ax + t * dx), py - (ay + t * dy))
        np.minimum(dist[y0:y1, x0:x1], d, out=dist[y0:y1, x0:x1])
    t = dist / width_px
    return np.rint(255.0 * t * t * (3.0 - 2.0 * t)).astype(np.uint8)


def rim_feather(head: HeadModel, triangles: np.ndarray, width_mm: float = FEATHER_MM
                ) -> Feather | None:
    """The feather of the mask of ``head`` drawn with ``triangles`` (the mask's, without the
    eye openings); None when it has no rim (:func:`rim_edges`) or the head no texture."""
    rim = rim_edges(head.vertices.astype(np.float64), triangles)
    if head.texture is None or not len(rim):
        return None
    th, tw = head.texture.shape[:2]
    ends = head.uv[rim].astype(np.float64) * np.array([tw, th])  # (E, 2, 2) texels
    alpha = feather_alpha(ends, (th, tw), width_mm / float(head.pixel_mm))
    opaque = texel_counts(triangles, head.uv, alpha < 255) == 0
    ordered = np.concatenate([triangles[opaque], triangles[~opaque]])
    return Feather(alpha, ordered, int(opaque.sum()), rim, ends)
