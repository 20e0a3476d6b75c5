"""Rigid accessories of the portrait (glasses): drawn as a layer that moves with the head only.

A photo's glasses are painted on the skin the mask deforms, so a blink or raised brows bend
them with the lids (issue 22). The accessories named in the photo point file (``"rigid"``;
``HeadModel.rigid``: polygons, in photo pixels in the file and in model mm in the head,
filled by the even-odd rule so that a polygon inside another cuts a hole, e.g. a lens)
become:

* an alpha table over the texture, the polygons' coverage (4 × 4 samples per texel);
* an overlay mesh, the neutral mask's triangles over the polygons' bounding box moved a
  little towards the viewer, carrying the photo with that alpha; it rotates with the head and
  nothing else moves it;
* a copy of the photo for the mask in which the texels the polygons cover fully (and their
  neighbours too) are filled
  from the skin above them, so that what the lids and brows drag under the accessory is
  skin, not a second, bent copy of it (mirrored from above the accessory, keeping its
  grain). Where the coverage is partial the copy keeps the photo, so the neutral face is
  drawn as before.

Our choice (the standard has no accessories): the 2 mm offset, the fill.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.fdp.head_model import HeadModel

__all__ = ["OFFSET", "SAMPLES", "RigidLayer", "coverage", "rigid_layer"]

#: The overlay lies this far (ES0/64 units, ≈ mm) in front of the neutral mask.
OFFSET = 2.0
#: Samples per texel side for the coverage.
SAMPLES = 4


@dataclass(frozen=True)
class RigidLayer:
    """The overlay (neutral points (K,3) mm, triangles, uv), its alpha table (texture
    size) and the photo for the mask (accessory texels filled)."""

    points: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    alpha: np.ndarray
    mask_texture: np.ndarray
    box: tuple[int, int, int, int]  # texel columns x0..x1, rows y0..y1 (exclusive ends)


def coverage(polygons: list[np.ndarray], box: tuple[int, int, int, int]) -> np.ndarray:
    """(y1 − y0, x1 − x0) float64: the fraction of each texel of ``box`` inside the
    polygons (even-odd rule over all of them), from SAMPLES² points per texel."""
    x0, x1, y0, y1 = box
    offs = (np.arange(SAMPLES) + 0.5) / SAMPLES
    xs = (np.arange(x0, x1)[:, None] + offs[None, :]).ravel()
    ys = (np.arange(y0, y1)[:, None] + offs[None, :]).ravel()
    px, py = np.meshgrid(xs, ys)
    inside = np.zeros(px.shape, bool)
    for poly in polygons:
        a = poly.astype(np.float64)
        b = np.roll(a, -1, axis=0)
        for (ax, ay), (bx, by) in zip(a, b, strict=True):
            if ay == by:
                continue
            crosses = (ay > py) != (by > py)
            xt = ax + (py - ay) * (bx - ax) / (by - ay)
            inside ^= crosses & (px < xt)
    h, w = y1 - y0, x1 - x0
    return inside.reshape(h, SAMPLES, w, SAMPLES).mean(axis=(1, 3))


def _fill_from_above(texture: np.ndarray, full: np.ndarray, box: tuple[int, int, int, int]
                     ) -> np.ndarray:
    """A copy of ``texture`` whose texels ``full`` (box-sized bool) take the skin above them:
    in each column, the texel ``k`` rows into a covered run takes the texel ``k`` rows above
    the run (a mirror, so that the skin keeps its grain), smoothed over 3 texels along the
    row."""
    x0, x1, y0, y1 = box
    out = texture.copy()
    src = texture.astype(np.float64)
    patch = src[y0:y1, x0:x1]
    filled = patch.copy()
    for j in range(full.shape[1]):
        start = -1
        for i in range(full.shape[0]):
            if not full[i, j]:
                start = -1
                continue
            if start < 0:
                start = i
            row = max(y0 + start - 1 - (i - start), 0)
            filled[i, j] = src[row, x0 + j]
    pad = np.pad(filled, ((0, 0), (1, 1), (0, 0)), mode="edge")
    smooth = (pad[:, :-2] + pad[:, 1:-1] + pad[:, 2:]) / 3.0
    patch = np.where(full[..., None], smooth, patch)
    out[y0:y1, x0:x1] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)
    return out


def rigid_layer(head: HeadModel, es0: float) -> RigidLayer | None:
    """The layer of ``head.rigid`` (None for a head without accessories)."""
    if not head.rigid or head.texture is None:
        return None
    th, tw = head.texture.shape[:2]
    o = head.image_origin.astype(np.float64)
    polygons = [np.column_stack([p[:, 0] / head.pixel_mm + o[0], o[1] - p[:, 1] / head.pixel_mm])
                for p in head.rigid.values()]
    allp = np.concatenate(polygons)
    x0 = int(np.clip(np.floor(allp[:, 0].min()) - 1, 0, tw))
    x1 = int(np.clip(np.ceil(allp[:, 0].max()) + 1, 0, tw))
    y0 = int(np.clip(np.floor(allp[:, 1].min()) - 1, 0, th))
    y1 = int(np.clip(np.ceil(allp[:, 1].max()) + 1, 0, th))
    box = (x0, x1, y0, y1)
    cover = coverage(polygons, box)
    alpha = np.zeros((th, tw), np.uint8)
    alpha[y0:y1, x0:x1] = np.rint(cover * 255).astype(np.uint8)
    # filled: fully covered texels whose neighbours are too, so that wherever the overlay's
    # bilinear alpha is below 255 the mask samples only the photo's own texels
    full = np.pad(cover == 1.0, 1)
    inner = np.ones_like(cover, dtype=bool)
    for dy in range(3):
        for dx in range(3):
            inner &= full[dy:dy + cover.shape[0], dx:dx + cover.shape[1]]
    mask_texture = _fill_from_above(head.texture, inner, box)
    # the overlay: the neutral mask's own triangles over the box, moved towards the viewer
    # (so it lies on the mask's surface exactly, whatever the lids do to the mask)
    tris = head.triangles.astype(np.int64)
    tu, tv = head.uv[tris, 0] * tw, head.uv[tris, 1] * th
    over = ((tu.max(axis=1) >= x0) & (tu.min(axis=1) <= x1)
            & (tv.max(axis=1) >= y0) & (tv.min(axis=1) <= y1))
    used = np.unique(tris[over])
    renumber = np.zeros(len(head.vertices), np.int64)
    renumber[used] = np.arange(len(used))
    points = head.vertices[used].astype(np.float64) + np.array([0.0, 0.0, OFFSET * es0 / 64.0])
    return RigidLayer(points, renumber[tris[over]], head.uv[used].copy(), alpha, mask_texture,
                      box)
