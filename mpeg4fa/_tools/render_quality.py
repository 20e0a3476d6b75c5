"""Edge quality of the reference decoder's pictures (issue 22): colour steps across the mask
contour and inside the face, and the anti-aliasing error along the contours.

Definitions (docs/benchmarks.md, render-quality section):

* The **regions** come from an *ID render* of the same meshes with one flat colour per mesh
  and no anti-aliasing (coverage by pixel centre): ``M`` the pixels the mask shows, ``C``
  the pixels the mouth cavity shows (through the parted lips), the rest the image plane or
  the background.
* A **step** between 4-neighbour pixels p, q is ``max over R, G, B of |P(p) − P(q)|``
  (0..255) in the picture ``P``.
* The **outer contour band** is every pixel within one pixel (8-neighbourhood) of a pixel of
  ``M`` that has a 4-neighbour outside ``M ∪ C``; the **mouth contour band** likewise with
  neighbours in ``C``. The **contour step** is the largest step between two pixels of the
  outer band; the **seam** is the largest excess of a step in that band over the step of the
  same pixel pair in the *photo render* (the image plane alone, undeformed: what the mask
  would continue if it matched the photo), so the photo's own edges (glasses, collar) do not
  count.
* The **face interior** is ``M`` without its outer 3-pixel rim and without discs of radius
  ES/4 (ES the eye separation on screen) around the feature points of groups 2, 3, 4, 8 and 9
  (lips, eyes, brows, nose), and without the rectangle around the eyes and brows that holds
  the glasses. The **interior step** is the largest step between two interior pixels; the
  photo render's largest step over the same pixel pairs is given beside it.
* The **edge error** of a contour band is the mean and the largest ``max over R, G, B`` of
  ``|P − Q|`` over the band, with ``Q`` the same frame rendered at 4× the size and
  box-filtered down (16 samples per pixel): what exact coverage would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.decoder.renderer import FaceRenderer
from mpeg4fa.decoder.still import frame_from_assignments
from mpeg4fa.fap.sequence import FapFrame
from mpeg4fa.render import TexturedMesh, render

__all__ = ["BOUNDS", "EdgeQuality", "FRAMES", "edge_quality", "frame_specs", "measure"]

#: The bounds the reference decoder holds at every frame of :data:`FRAMES`, per frame size
#: (tests/test_render_quality.py; measured in docs/benchmarks.md, render-quality). Mouth
#: contour error: mean and largest over the band; seam: 0..255 over the photo's own step.
BOUNDS: dict[int, dict[str, float]] = {
    256: {"mouth_error_mean": 8.0, "mouth_error_max": 90, "seam": 110},
    512: {"mouth_error_mean": 5.0, "mouth_error_max": 72, "seam": 80},
}

#: Feature-point groups whose neighbourhood is not "face interior".
FEATURE_GROUPS = ("2", "3", "4", "8", "9")
#: Flat colours of the ID render: plane, cavity, mask (background stays black).
_ID_PLANE, _ID_CAVITY, _ID_MASK = 1, 2, 3


def frame_specs() -> list[str]:
    """The frames measured: every viseme 0–14 and the six expressions at 60 % intensity."""
    visemes = [f"viseme={v}" for v in range(15)]
    expressions = [f"expression={e}:38" for e in ("joy", "sadness", "anger", "fear",
                                                 "disgust", "surprise")]
    return visemes + expressions


FRAMES = frame_specs()


@dataclass
class EdgeQuality:
    """Edge measures of one frame (module docstring); steps in 0..255."""

    contour_step: int
    seam: int
    mouth_step: int
    interior_step: int
    interior_photo_step: int
    outer_error_mean: float
    outer_error_max: int
    mouth_error_mean: float
    mouth_error_max: int
    outer_band_px: int
    mouth_band_px: int


def _flat(mesh: TexturedMesh, ident: int, keep_alpha: bool) -> TexturedMesh:
    tex = np.full((1, 1, 3), ident, np.uint8)
    alpha = None
    if keep_alpha and mesh.alpha is not None:
        tex = np.full(mesh.texture.shape, ident, np.uint8)
        alpha = np.where(mesh.alpha > 0, 255, 0).astype(np.uint8)
    return TexturedMesh(mesh.vertices, mesh.triangles, mesh.uv, tex, alpha)


def _regions(meshes: list[TexturedMesh], renderer: FaceRenderer, size: int) -> np.ndarray:
    """(size, size) ID map: 0 background, 1 plane, 2 cavity (the interior seen through the
    lips and lids), 3 mask (with the rigid accessories drawn over it)."""
    plane, mask, cavity, *accessories = meshes  # FaceAnimator.meshes' draw order
    flat = [_flat(plane, _ID_PLANE, True), _flat(mask, _ID_MASK, False),
            _flat(cavity, _ID_CAVITY, False)]
    flat += [_flat(m, _ID_MASK, True) for m in accessories]
    return render(flat, renderer.camera, size, size, (0, 0, 0))[..., 0]


def _steps(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steps to the right and downwards neighbour: (H, W−1) and (H−1, W) int arrays."""
    p = img.astype(np.int64)
    return (np.abs(p[:, 1:] - p[:, :-1]).max(axis=2),
            np.abs(p[1:] - p[:-1]).max(axis=2))


def _touching(inside: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Pixels of ``inside`` with a 4-neighbour in ``other``."""
    out = np.zeros_like(inside)
    out[:, 1:] |= inside[:, 1:] & other[:, :-1]
    out[:, :-1] |= inside[:, :-1] & other[:, 1:]
    out[1:] |= inside[1:] & other[:-1]
    out[:-1] |= inside[:-1] & other[1:]
    return out


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(r):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= grown[:, :-1]
        grown[:, :-1] |= grown[:, 1:]
        out = grown
    return out


def _pair_max(steps: tuple[np.ndarray, np.ndarray], region: np.ndarray) -> int:
    """Largest step between two 4-neighbours that both lie in ``region``."""
    h, v = steps
    sel_h = region[:, 1:] & region[:, :-1]
    sel_v = region[1:] & region[:-1]
    vals = [h[sel_h].max(initial=0), v[sel_v].max(initial=0)]
    return int(max(vals))


def _pair_excess(steps: tuple[np.ndarray, np.ndarray], ref: tuple[np.ndarray, np.ndarray],
                 region: np.ndarray) -> int:
    diff = (steps[0] - ref[0], steps[1] - ref[1])
    return max(_pair_max(diff, region), 0)


def _interior(ids: np.ndarray, renderer: FaceRenderer, meshes: list[TexturedMesh],
              size: int) -> np.ndarray:
    mask = ids == _ID_MASK
    rim = _dilate(~mask, 3)
    fp = renderer.head.feature_points
    labels = [k for k in fp if k.split(".")[0] in FEATURE_GROUPS]
    verts = meshes[1].vertices.astype(np.float64)  # the mask
    scr = renderer.camera.project(verts[[fp[k] for k in labels]], size, size)
    by = dict(zip(labels, scr[:, :2], strict=True))
    es = abs(by["3.5"][0] - by["3.6"][0])
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    out = mask & ~rim
    for x, y in by.values():
        out &= (xx - x) ** 2 + (yy - y) ** 2 > (es / 4) ** 2
    eyes = np.array([by[k] for k in labels if k.split(".")[0] in ("3", "4")])
    lo, hi = eyes.min(axis=0) - es / 4, eyes.max(axis=0) + es / 4
    out &= ~((xx >= lo[0]) & (xx <= hi[0]) & (yy >= lo[1]) & (yy <= hi[1]))
    return out


def _downsampled(renderer: FaceRenderer, meshes: list[TexturedMesh], size: int) -> np.ndarray:
    fill = tuple(int(c) for c in renderer.background[0, 0])
    big = render(meshes, renderer.camera, 4 * size, 4 * size, fill)
    return big.reshape(size, 4, size, 4, 3).astype(np.int64).sum(axis=(1, 3)) // 16


def edge_quality(renderer: FaceRenderer, frame: FapFrame) -> EdgeQuality:
    """The measures of the module docstring for one frame at the renderer's size."""
    size = renderer.width
    meshes = renderer.animator.meshes(frame)
    picture = render(meshes, renderer.camera, size, size, renderer.background)
    ids = _regions(meshes, renderer, size)
    photo = render(meshes[:1], renderer.camera, size, size, renderer.background)
    mask, cavity = ids == _ID_MASK, ids == _ID_CAVITY
    outer = _dilate(_touching(mask, ~(mask | cavity)), 1)
    mouth = _dilate(_touching(mask, cavity), 1)
    steps, photo_steps = _steps(picture), _steps(photo)
    interior = _interior(ids, renderer, meshes, size)
    exact = _downsampled(renderer, meshes, size)
    err = np.abs(picture.astype(np.int64) - exact).max(axis=2)
    return EdgeQuality(
        contour_step=_pair_max(steps, outer),
        seam=_pair_excess(steps, photo_steps, outer),
        mouth_step=_pair_max(steps, mouth),
        interior_step=_pair_max(steps, interior),
        interior_photo_step=_pair_max(photo_steps, interior),
        outer_error_mean=float(err[outer].mean()) if outer.any() else 0.0,
        outer_error_max=int(err[outer].max(initial=0)),
        mouth_error_mean=float(err[mouth].mean()) if mouth.any() else 0.0,
        mouth_error_max=int(err[mouth].max(initial=0)),
        outer_band_px=int(outer.sum()), mouth_band_px=int(mouth.sum()))


def measure(renderer: FaceRenderer, specs: list[str] | None = None) -> dict[str, EdgeQuality]:
    """:func:`edge_quality` of every frame of ``specs`` (default :data:`FRAMES`)."""
    return {spec: edge_quality(renderer, frame_from_assignments([spec]))
            for spec in (FRAMES if specs is None else specs)}
