"""The face seen through its openings (issue 22): teeth, tongue and the back of the mouth,
eyeballs that show sclera when the lids open wide, glasses that stay rigid in a blink."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from mpeg4fa.animation import FaceAnimator
from mpeg4fa.animation.animator import default_camera
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.animation.interior import BAND, palette
from mpeg4fa.cli import main
from mpeg4fa.decoder.still import frame_from_assignments
from mpeg4fa.fap.keyframes import VISEME_KEYFRAMES
from mpeg4fa.render import TexturedMesh, render

PARTS = ("wall", "upper teeth", "lower teeth", "tongue", "left eye", "right eye")


@pytest.fixture(scope="module")
def anim() -> FaceAnimator:
    return FaceAnimator(default_head())


def _meshes(anim: FaceAnimator, spec: str) -> list[TexturedMesh]:
    return anim.meshes(frame_from_assignments(spec.split()))


def part_pixels(anim: FaceAnimator, spec: str, size: int = 256) -> dict[str, np.ndarray]:
    """Where each part of the interior is seen for the FAP assignments ``spec``: the picture
    drawn with the interior's atlas replaced by one pure colour per part, with hard edges
    (anti-aliased contours would blend the label colours; what is seen is the question)."""
    meshes = [dataclasses.replace(m, smooth_edges=False) for m in _meshes(anim, spec)]
    interior = meshes[2]
    labels = np.zeros_like(interior.texture)
    for k in range(len(PARTS)):
        labels[k * BAND:(k + 1) * BAND] = (20 + 40 * k, 255, 0)
    meshes[2] = dataclasses.replace(interior, texture=labels)
    img = render(meshes, default_camera(anim.head), size, size).astype(int)
    return {name: (img[..., 0] == 20 + 40 * k) & (img[..., 1] == 255) & (img[..., 2] == 0)
            for k, name in enumerate(PARTS)}


@pytest.mark.parametrize("size", [256, 512])
def test_teeth_show_on_open_visemes_and_hide_on_closed_ones(anim, size):
    scale = (size / 256) ** 2
    for v in (0, 1):  # silence and the bilabial (p b m): lips closed, nothing of the inside
        seen = part_pixels(anim, f"viseme={v}", size)
        assert not any(seen[p].any() for p in PARTS[:4]), v
    for v in (4, 8, 10, 11, 13):
        seen = part_pixels(anim, f"viseme={v}", size)
        assert seen["upper teeth"].sum() >= 40 * scale, v
        assert seen["lower teeth"].sum() >= 25 * scale, v
    wide = part_pixels(anim, "viseme=10", size)
    # wide open (aa): mostly the dark back of the mouth, teeth above and below it
    assert wide["wall"].sum() > 3 * wide["upper teeth"].sum()
    ys = {p: np.nonzero(wide[p])[0].mean() for p in ("upper teeth", "wall", "lower teeth")}
    assert ys["upper teeth"] < ys["wall"] < ys["lower teeth"]


def test_tongue_tip_shows_for_th_dd_and_nn(anim):
    """Visemes 3 (th), 4 (t d) and 8 (n l) raise the tongue tip (FAP 44) towards the upper
    teeth: more tongue between the teeth than with the same mouth and the tongue at rest."""
    for v in (3, 4, 8):
        seen = part_pixels(anim, f"viseme={v}", 512)["tongue"].sum()
        # low-level values add to the viseme's: these cancel its tongue FAPs
        back = " ".join(f"{k + 1}={-VISEME_KEYFRAMES[v][k]:g}" for k in (43, 44))
        rest = part_pixels(anim, f"viseme={v} {back}", 512)["tongue"].sum()
        assert seen >= 150 and seen > 1.5 * rest, (v, seen, rest)
    # the tip is raised and pushed out for th: in front of the upper teeth
    th = part_pixels(anim, "viseme=3", 512)
    assert th["tongue"].sum() > th["upper teeth"].sum()


def test_interior_is_seen_only_through_the_lips_and_the_lids(anim):
    """For every viseme and expression, what is drawn of the interior lies inside the box of
    the inner lip contour or of the eye openings (no teeth or back wall through the cheeks
    beside a rounded mouth, no eyeball beside the eyes)."""
    cam = default_camera(anim.head)
    fp = anim.head.feature_points
    tris = anim.head.triangles
    drawn = {tuple(t) for t in anim.rig().mask_triangles.tolist()}
    opening = np.unique([t for t in tris.tolist() if tuple(t) not in drawn])
    eyes = [opening[anim.neutral[opening, 0] > 0], opening[anim.neutral[opening, 0] < 0]]
    specs = [f"viseme={v}" for v in range(15)] + [
        f"expression={e}:63" for e in ("joy", "sadness", "anger", "fear", "disgust", "surprise")]
    for spec in specs:
        vals = anim.low_level(frame_from_assignments([spec]))
        mask, _ = anim.deform(vals)
        boxes = []
        lips = [fp[q] for q in ("2.2", "2.3", "2.4", "2.5", "2.6", "2.7", "2.8", "2.9")]
        for points in (lips, *eyes):  # the inner lip contour, each eye opening's outline
            p = cam.project(mask[points], 256, 256)
            boxes.append((p[:, 0].min() - 2, p[:, 0].max() + 2, p[:, 1].min() - 2,
                          p[:, 1].max() + 2))
        seen = np.zeros((256, 256), bool)
        for part in part_pixels(anim, spec).values():
            seen |= part
        ys, xs = np.nonzero(seen)
        inside = np.zeros(len(xs), bool)
        for x0, x1, y0, y1 in boxes:
            inside |= (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1)
        assert inside.all(), (spec, list(zip(xs[~inside], ys[~inside], strict=True))[:5])


def _still(tmp_path, name: str, *assignments: str, size: int = 512) -> np.ndarray:
    out = tmp_path / f"{name}.png"
    assert main(["render", "--still", *assignments, "--size", str(size), "-o", str(out)]) == 0
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def _eye_region(anim: FaceAnimator, size: int) -> tuple[slice, slice]:
    """Rows and columns of the picture around both eyes (neutral), with room for the lids."""
    cam = default_camera(anim.head)
    fp = anim.head.feature_points
    p = cam.project(anim.neutral[[fp[q] for q in ("3.7", "3.8", "3.1", "3.3")]], size, size)
    pad = 0.03 * size
    return (slice(int(p[:, 1].min() - pad), int(p[:, 1].max() + pad)),
            slice(int(p[:, 0].min() - pad), int(p[:, 0].max() + pad)))


def test_surprise_opens_the_eyes_on_sclera_not_on_black(anim, tmp_path):
    """``render --still expression=surprise:60``: the widened lids uncover white of the eye
    (light, unsaturated pixels) around the iris, and no more black than the neutral eyes
    show (the photo's stretched iris used to paint the openings black)."""
    rows, cols = _eye_region(anim, 512)
    neutral = _still(tmp_path, "neutral", "viseme=0")[rows, cols]
    surprise = _still(tmp_path, "surprise", "expression=surprise:60")[rows, cols]

    def white(img: np.ndarray) -> int:
        hi, lo = img.max(axis=2), img.min(axis=2)
        return int(((lo > 150) & (hi - lo < 0.25 * hi)).sum())

    def black(img: np.ndarray) -> int:
        return int((img.max(axis=2) < 40).sum())

    assert white(surprise) >= white(neutral) + 150, (white(surprise), white(neutral))
    assert black(surprise) <= 1.1 * black(neutral), (black(surprise), black(neutral))
    # the eyeballs: more of them uncovered, each still within its eye
    seen, base = part_pixels(anim, "expression=surprise:60"), part_pixels(anim, "viseme=0")
    for eye in ("left eye", "right eye"):
        assert seen[eye].sum() > 1.2 * base[eye].sum()


def test_glasses_stay_rigid_in_a_full_blink(anim):
    """The pixels of the glasses (where the overlay is fully opaque) are the same with the
    eyes open and in a full blink; without the rigid accessory the blink bends them."""
    cam = default_camera(anim.head)

    def frame(a: FaceAnimator, spec: str) -> np.ndarray:
        return render(_meshes(a, spec), cam, 512, 512).astype(int)

    meshes = _meshes(anim, "viseme=0")
    glasses = meshes[-1]
    solid = dataclasses.replace(glasses, texture=np.zeros_like(glasses.texture) + np.array(
        [0, 255, 0], np.uint8), alpha=np.where(glasses.alpha == 255, 255, 0).astype(np.uint8))
    marker = render(meshes[:-1] + [solid], cam, 512, 512)
    frame_px = (marker[..., 0] == 0) & (marker[..., 1] == 255) & (marker[..., 2] == 0)
    assert frame_px.sum() > 1500
    blink = "19=1024 20=1024 21=1024 22=1024"  # both lids half way: closed
    open_, closed = frame(anim, "viseme=0"), frame(anim, blink)
    assert np.array_equal(open_[frame_px], closed[frame_px])
    # the lids did move (the eyes are shut) ...
    rows, cols = _eye_region(anim, 512)
    assert (np.abs(open_ - closed)[rows, cols].max(axis=2) > 40).sum() > 200
    # ... and a head without the accessory bends the frame with them
    plain = FaceAnimator(dataclasses.replace(anim.head, rigid={}))
    bent = np.abs(frame(plain, "viseme=0") - frame(plain, blink))[frame_px].max(axis=1)
    assert (bent > 40).sum() > 100


def test_interior_colours_come_from_the_portrait(anim):
    """Tinting the portrait tints the inside of the mouth and the eyes: the palette is
    sampled from the photo (lip colour, skin, white), not fixed."""
    head = anim.head
    base = palette(head)
    assert base.lip[0] > base.lip[1] + 60  # a lip red
    bluer = dataclasses.replace(head, texture=head.texture[..., ::-1].copy())
    swapped = palette(bluer)
    np.testing.assert_allclose(swapped.lip, base.lip[::-1], atol=1.0)
    tex = FaceAnimator(bluer).meshes(None)[2].texture.astype(float)
    mouth = anim.meshes(None)[2].texture.astype(float)
    # gums, tongue and back wall (the mouth bands) swap their red and blue with the photo
    band = slice(0, 4 * BAND)
    assert mouth[band, :, 0].mean() > mouth[band, :, 2].mean() + 20
    assert tex[band, :, 2].mean() > tex[band, :, 0].mean() + 20


def _stray_cavity(renderer, anim: FaceAnimator, frame) -> int:
    """Pixels of the interior seen (the ID render's cavity) outside the inner lip contour and
    the eye openings, each drawn as a polygon on screen and widened by 2 px, away from the
    face's silhouette."""
    from PIL import ImageDraw
    from scipy import ndimage
    from scipy.spatial import ConvexHull

    from mpeg4fa._tools.render_quality import _ID_CAVITY, _ID_PLANE, _regions
    from mpeg4fa.animation.interior import build_curtain

    size = renderer.width
    meshes = anim.meshes(frame)
    mask_v = meshes[1].vertices
    tris = anim.rig().mask_triangles
    lips = build_curtain(tris, anim.head.feature_points["2.2"], anim.fapu.es0, 1).rim
    drawn = {tuple(t) for t in tris.tolist()}
    opening = np.unique([t for t in anim.head.triangles.tolist() if tuple(t) not in drawn])
    eyes = [opening[anim.neutral[opening, 0] > 0], opening[anim.neutral[opening, 0] < 0]]
    allowed = Image.new("1", (size, size))
    draw = ImageDraw.Draw(allowed)
    for ids, hull in ((lips, False), *((e, True) for e in eyes)):
        p = renderer.camera.project(mask_v[ids], size, size)[:, :2]
        if hull:
            p = p[ConvexHull(p).vertices]
        draw.polygon([tuple(q) for q in p.tolist()], fill=1)
    near = ndimage.binary_dilation(np.array(allowed), iterations=2)
    ids = _regions(meshes, renderer, size)
    # our choice: not the face's silhouette, where a turned head leaves single cavity pixels
    # between the mask's rim and the plane (no cheek there to see through)
    rim = ndimage.binary_dilation(ids <= _ID_PLANE)
    return int(((ids == _ID_CAVITY) & ~near & ~rim).sum())


@pytest.mark.parametrize("size", [256, 512])
def test_no_mouth_interior_through_the_cheek_of_a_smile(size, monkeypatch):
    """Visemes aa, E and O (10, 11, 13) under joy, fear and surprise at 63, frontal and at
    every head turn: the interior is seen only through the inner lip contour and the eye
    openings. The stretched corners slide skin from further out in front of the teeth and
    the back wall's side; behind the neutral skin at their own place only (``CORNER_REACH``
    1, before) the lower teeth showed through the cheek below the corner (88 pixels at 512²
    for aa under joy, 84 at 256² for E)."""
    import mpeg4fa.animation.interior as interior
    from mpeg4fa._tools.render_quality import TURNS
    from mpeg4fa.decoder.renderer import FaceRenderer

    def stray(spec: str) -> int:
        renderer = FaceRenderer(default_head(), size)
        return _stray_cavity(renderer, renderer.animator, frame_from_assignments(spec.split()))

    renderer = FaceRenderer(default_head(), size)
    poses = ["", *(t.replace(",", " ") for t in TURNS)]
    found = {}
    for v in (10, 11, 13):
        for e in ("joy", "fear", "surprise"):
            for pose in poses:
                spec = f"viseme={v} expression={e}:63 {pose}"
                n = _stray_cavity(renderer, renderer.animator,
                                  frame_from_assignments(spec.split()))
                if n:
                    found[spec] = n
    assert not found, found
    monkeypatch.setattr(interior, "CORNER_REACH", 1.0)
    assert stray("viseme=11 expression=joy:63") >= 40 * (size / 256) ** 2
