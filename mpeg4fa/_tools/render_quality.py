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
* The **turn step** (doubled or cut features at the silhouette of a turned face) compares
  each step in the outer band with what the photo has at the places shown: a *pre-image
  render* of the same meshes with the photo replaced by its own texel coordinates (mask
  opaque, plane and overlay where their alpha is > 0, no anti-aliasing) gives for every pixel
  the photo texel P(p) it shows (8-bit coordinates: within 2.4 texels). The photo's *own
  step* at a texel is its largest step to a 4-neighbour once resampled to one sample per
  screen pixel (box filter; the texels one pixel spans at the image plane's depth, neutral
  pose), the largest within 1 + ⌈1.2 texels / texels per pixel⌉ samples (the coordinates'
  rounding). The turn step is the largest excess of a step between two 4-neighbours of the
  outer band that both show the photo over the larger of the photo's own steps at their
  pre-images: a step the photo has at that place (the jaw shadow, the glasses) is not
  counted; photo content cut out between two pixels, or the plane's copy seen through the
  rim's feather at another place, is.
  The **content gap** is the largest distance (mm, in the photo) between the pre-images of
  two such neighbours, less the size of one pixel there: how much of the photo a turned
  face's far side leaves out between two pixels.
* The **edge error** of a contour band is the mean and the largest ``max over R, G, B`` of
  ``|P − Q|`` over the band, with ``Q`` the same frame rendered at 4× the size and
  box-filtered down (16 samples per pixel): what exact coverage would give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image

from mpeg4fa._tools.contact_sheet import HEAD_TURNS
from mpeg4fa.decoder.renderer import FaceRenderer
from mpeg4fa.decoder.still import frame_from_assignments
from mpeg4fa.fap.sequence import FapFrame
from mpeg4fa.render import TexturedMesh, render

__all__ = ["BOUNDS", "FRAMES", "TURNS", "TURN_BOUNDS", "EdgeQuality", "bounds", "edge_quality",
           "frame_specs", "measure"]

#: The bounds the reference decoder holds at every frame of :data:`FRAMES`, per frame size
#: (tests/test_render_quality.py; measured in docs/benchmarks.md, render-quality). Mouth
#: contour error: mean and largest over the band; seam and turn step: 0..255 over the photo's
#: own step (measured with the rim's feather and the skirt, mpeg4fa.animation.feather and
#: .skirt: seam 46 / 16, turn step 10 / 0 at most; bounds about 25 % above, at least 5).
BOUNDS: dict[int, dict[str, float]] = {
    256: {"mouth_error_mean": 8.0, "mouth_error_max": 90, "seam": 60, "turn_step": 15},
    512: {"mouth_error_mean": 5.0, "mouth_error_max": 72, "seam": 20, "turn_step": 5},
}
#: What replaces them at the head turns (:data:`TURNS`), per size: measured with the skirt,
#: the head's weight falling over three quarters of the neck under the jaw and the eyeballs
#: reaching past the eye corners (docs/benchmarks.md, render-quality) seam 110 / 80, turn
#: step 41 / 22, content gap 7.4 / 6.5 mm at 256² / 512² (the three-axis turns), held with
#: a margin of about 10 %.
TURN_BOUNDS: dict[int, dict[str, float]] = {
    256: {"seam": 121, "turn_step": 45, "gap_mm": 8.2},
    512: {"seam": 88, "turn_step": 25, "gap_mm": 7.2},
}


def bounds(size: int, spec: str) -> dict[str, float]:
    """The bounds frame ``spec`` is held to at ``size`` (:data:`BOUNDS`, :data:`TURN_BOUNDS`)."""
    out = dict(BOUNDS.get(size, {}))
    if spec in TURNS and out:
        out.update(TURN_BOUNDS.get(size, {}))
    return out


#: Feature-point groups whose neighbourhood is not "face interior".
FEATURE_GROUPS = ("2", "3", "4", "8", "9")
#: Flat colours of the ID render: plane, cavity, mask (background stays black).
_ID_PLANE, _ID_CAVITY, _ID_MASK = 1, 2, 3


def frame_specs() -> list[str]:
    """The frames measured: every viseme 0–14, the six expressions at 60 % intensity and the
    head turns at the limits a talk uses (:data:`mpeg4fa._tools.contact_sheet.HEAD_TURNS`;
    FAPs 48–50 in 1e-5 rad)."""
    visemes = [f"viseme={v}" for v in range(15)]
    expressions = [f"expression={e}:38" for e in ("joy", "sadness", "anger", "fear",
                                                 "disgust", "surprise")]
    return visemes + expressions + list(TURNS)


#: The head-turn frames' specs → their names (``yaw -20`` …, degrees).
TURNS = {",".join(f"{fap}={round(math.radians(deg) * 1e5)}" for fap, deg in turn.items()):
         name for name, turn in HEAD_TURNS}
FRAMES = frame_specs()


@dataclass
class EdgeQuality:
    """Edge measures of one frame (module docstring); steps in 0..255."""

    contour_step: int
    seam: int
    turn_step: int
    gap_mm: float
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


def _preimage(meshes: list[TexturedMesh], renderer: FaceRenderer, size: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """(size, size, 2) photo texel (x, y) each pixel shows and (size, size) whether it shows
    the photo (plane, mask or overlay; not the interior or the background)."""
    plane, mask, cavity, *accessories = meshes  # FaceAnimator.meshes' draw order
    th, tw = plane.texture.shape[:2]
    code = np.zeros((th, tw, 3), np.uint8)  # the texel coordinates as colours, blue 0
    code[..., 0] = np.rint(np.arange(tw) * 255.0 / (tw - 1))[None, :]
    code[..., 1] = np.rint(np.arange(th) * 255.0 / (th - 1))[:, None]

    def coded(m: TexturedMesh, keep_alpha: bool) -> TexturedMesh:
        alpha = None
        if keep_alpha and m.alpha is not None:
            alpha = np.where(m.alpha > 0, 255, 0).astype(np.uint8)
        return TexturedMesh(m.vertices, m.triangles, m.uv, code, alpha)

    flat = [coded(plane, True), coded(mask, False),
            TexturedMesh(cavity.vertices, cavity.triangles, cavity.uv,
                         np.full((1, 1, 3), 255, np.uint8))]
    flat += [coded(m, True) for m in accessories]
    img = render(flat, renderer.camera, size, size, (255, 255, 255)).astype(np.float64)
    texel = np.stack([img[..., 0] * (tw - 1) / 255.0, img[..., 1] * (th - 1) / 255.0], -1)
    return texel, img[..., 2] == 0


def _turn_measures(picture: np.ndarray, meshes: list[TexturedMesh], renderer: FaceRenderer,
                   size: int, band: np.ndarray) -> tuple[int, float]:
    """Turn step and content gap (module docstring) over the pixel pairs of ``band``."""
    from scipy import ndimage

    head = renderer.head
    texel, photo_px = _preimage(meshes, renderer, size)
    pixel_mm = _pixel_mm(renderer, size)
    per_px = pixel_mm / float(head.pixel_mm)  # texels one screen pixel spans
    # the photo's own steps at the screen's scale: resampled to one sample per pixel, the
    # step to the 4-neighbours, the largest within the pre-images' rounding (1.2 texels)
    tex = renderer.animator.texture
    th, tw = tex.shape[:2]
    small = np.asarray(Image.fromarray(tex).resize(
        (max(round(tw / per_px), 2), max(round(th / per_px), 2)), Image.Resampling.BOX))
    sh, sv = _steps(small)
    own = np.zeros(small.shape[:2], np.int64)
    own[:, 1:] = np.maximum(own[:, 1:], sh)
    own[:, :-1] = np.maximum(own[:, :-1], sh)
    own[1:] = np.maximum(own[1:], sv)
    own[:-1] = np.maximum(own[:-1], sv)
    r = 1 + math.ceil(1.2 / per_px)
    own = ndimage.maximum_filter(own, size=2 * r + 1)
    ix = np.clip((texel[..., 0] / tw * own.shape[1]).astype(np.int64), 0, own.shape[1] - 1)
    iy = np.clip((texel[..., 1] / th * own.shape[0]).astype(np.int64), 0, own.shape[0] - 1)
    local = own[iy, ix]
    h, v = _steps(picture)
    ok = band & photo_px
    step, gap = 0, 0.0
    for d, (a, b) in ((h, (np.s_[:, 1:], np.s_[:, :-1])), (v, (np.s_[1:], np.s_[:-1]))):
        sel = ok[a] & ok[b]
        if not sel.any():
            continue
        excess = d - np.maximum(local[a], local[b])
        step = max(step, int(excess[sel].max()))
        dist = np.hypot(*(texel[a] - texel[b]).transpose(2, 0, 1)) * float(head.pixel_mm)
        gap = max(gap, float(dist[sel].max()) - pixel_mm)
    return max(step, 0), max(gap, 0.0)


def _pixel_mm(renderer: FaceRenderer, size: int) -> float:
    """Size (mm) of one screen pixel at the depth of the image plane, neutral pose."""
    head = renderer.head
    pts = np.array([[0.0, 0.0, head.plane_z], [10.0, 0.0, head.plane_z]])
    scr = renderer.camera.project(pts, size, size)
    return 10.0 / float(abs(scr[1, 0] - scr[0, 0]))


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
    turn_step, gap = _turn_measures(picture, meshes, renderer, size, outer)
    return EdgeQuality(
        contour_step=_pair_max(steps, outer),
        seam=_pair_excess(steps, photo_steps, outer),
        turn_step=turn_step, gap_mm=gap,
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
    return {spec: edge_quality(renderer, frame_from_assignments(spec.split(",")))
            for spec in (FRAMES if specs is None else specs)}
