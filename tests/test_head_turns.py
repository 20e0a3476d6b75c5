"""Head turns at the limits a talk uses (issue 22): no background inside the head, the cap
inside the frame, and a mask whose rim stays its silhouette."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from mpeg4fa._tools.contact_sheet import HEAD_TURNS
from mpeg4fa.animation.individualise import RIM_SLOPE, default_head, flatten_rim, rim_distance
from mpeg4fa.animation.skirt import SKIRT_GRID_MM, SKIRT_OUTER_MM, lift_field, rim_lift
from mpeg4fa.cli import main

#: Two backgrounds no pixel of the portrait has: a pixel that differs between the two
#: renders shows the background (fully or through a partial alpha).
BACKGROUNDS = ("255,0,255", "0,255,0")


def _still(tmp_path, degrees: dict[int, float], background: str) -> np.ndarray:
    out = tmp_path / f"still_{background.replace(',', '_')}.png"
    items = [f"{fap}={round(math.radians(deg) * 1e5)}" for fap, deg in degrees.items()]
    assert main(["render", "--still", *items, "--background", background, "-q",
                 "-o", str(out)]) == 0
    return np.asarray(Image.open(out).convert("RGB")).astype(np.int64)


@pytest.mark.parametrize("name, degrees", HEAD_TURNS, ids=[n for n, _ in HEAD_TURNS])
def test_no_background_inside_the_turned_head_and_the_cap_in_the_frame(tmp_path, name,
                                                                       degrees):
    a, b = (_still(tmp_path, degrees, bg) for bg in BACKGROUNDS)
    shows = np.abs(a - b).max(axis=2) > 0
    assert not shows.all(axis=None) and (~shows).sum() > 0.2 * shows.size  # a head is drawn
    # background inside the head's silhouette: showing pixels not connected to the border
    holes = ndimage.binary_fill_holes(~shows) & shows
    assert holes.sum() == 0, f"{name}: {holes.sum()} background pixels inside the head"
    # the cap (top of the photo's silhouette) stays inside the frame, with a margin
    assert shows[:4].all(), f"{name}: the head touches the top of the frame"


def test_the_mask_rises_from_its_rim_no_steeper_than_rim_slope():
    head = default_head()
    v = head.vertices.astype(np.float64)
    edges = np.concatenate([head.triangles[:, [0, 1]], head.triangles[:, [1, 2]],
                            head.triangles[:, [2, 0]]])
    dz = np.abs(v[edges[:, 0], 2] - v[edges[:, 1], 2])
    dxy = np.hypot(*(v[edges[:, 0], :2] - v[edges[:, 1], :2]).T)
    # slope 2.75: no fold-over of the mask over its rim up to atan(1/2.75) = 20° of turn
    assert (dz <= RIM_SLOPE * dxy + 0.05).all()  # 0.05 mm: the 1/64 mm vertex grid


def test_flatten_rim_keeps_the_deep_face_and_zeroes_the_rim():
    z = np.array([0.0, 30.0, 30.0, 30.0, 60.0])
    d = np.array([5.0, 0.0, 5.0, 100.0, 100.0])
    out = flatten_rim(z, d, slope=2.0, softness=4.0)
    assert out[0] == 0.0 and out[1] == 0.0
    assert out[2] == pytest.approx((30.0 ** -4 + 10.0 ** -4) ** -0.25)
    assert 29.99 < out[3] <= 30.0 and 59.8 < out[4] < 60.0  # within 0.2 %


def test_rim_distance_is_zero_on_the_rim_and_grows_inside():
    # a unit square of two triangles on z = 0 with a raised centre vertex
    v = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [5, 5, 7]], np.float64)
    t = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    d = rim_distance(v, t)
    assert np.allclose(d, [0, 0, 0, 0, 5])


def test_rim_lift_is_the_smoothstep_of_the_distance_inside_and_outside():
    # a 20 mm square outline; inside points fall over `inner`, outside ones over `outer`
    seg = np.array([[[0, 0], [20, 0]], [[20, 0], [20, 20]], [[20, 20], [0, 20]],
                    [[0, 20], [0, 0]]], np.float64)
    pts = np.array([[10.0, 0.0], [10.0, 5.0], [10.0, 10.0], [10.0, -5.0], [10.0, -40.0],
                    [30.0, 10.0]])
    got = rim_lift(pts, seg, height=40.0, inner=10.0, outer=20.0)
    want = [40.0, 40.0 * (1 - 0.5), 0.0, 40.0 * (1 - 0.15625), 0.0, 40.0 * (1 - 0.5)]
    np.testing.assert_allclose(got, want, atol=1e-12)
    # the table is bilinear between its nodes and 0 beyond its border (the outer width out)
    field = lift_field(seg)
    n = round((20 + 2 * SKIRT_OUTER_MM) / SKIRT_GRID_MM) + 1
    assert field.values.shape == (n, n) and np.all(field.values[[0, -1]] == 0)
    node = np.array([[field.origin[0] + 2 * 30, field.origin[1] + 2 * 37, 0.0]])
    assert field.at(node)[0] == field.values[37, 30]
    mid = node + np.array([[1.0, 0.0, 0.0]])
    assert field.at(mid)[0] == pytest.approx(0.5 * (field.values[37, 30] + field.values[37, 31]))
    assert field.at(np.array([[-500.0, 0.0, 0.0]]))[0] == 0.0


def test_the_skirt_keeps_the_far_cheek_whole_at_yaw_20(monkeypatch):
    """The turned face's far side (yaw ±20° at 256²): with the skirt at most ≈ 8 mm of photo
    is left out between two neighbouring pixels of the rim band; with the skirt's height set to
    0 (the mask's rim band climbs 12 mm over 5 mm and is seen edge-on) more than 20 mm is."""
    import functools

    import mpeg4fa.animation.animator as animator
    from mpeg4fa._tools.render_quality import edge_quality
    from mpeg4fa.decoder.renderer import FaceRenderer
    from mpeg4fa.decoder.still import frame_from_assignments

    def gaps() -> list[float]:
        renderer = FaceRenderer(default_head(), 256)
        return [edge_quality(renderer, frame_from_assignments(
            [f"49={round(math.radians(deg) * 1e5)}"])).gap_mm for deg in (-20, 20)]

    with_skirt = gaps()
    monkeypatch.setattr(animator, "lift_field", functools.partial(lift_field, height=0.0))
    monkeypatch.setattr(animator, "rim_lift", functools.partial(rim_lift, height=0.0))
    without = gaps()
    assert max(with_skirt) < 9.0 and min(without) > 20.0, (with_skirt, without)


def _turn(degrees: dict[int, float], *extra: str):
    from mpeg4fa.decoder.still import frame_from_assignments

    return frame_from_assignments([f"{fap}={round(math.radians(deg) * 1e5)}"
                                   for fap, deg in degrees.items()] + list(extra))


def _holes(renderer, frame) -> int:
    """Pixels of the image plane enclosed by the face (mask, overlay, interior): the plane
    seen through a crack of the face, the photo there from another place."""
    from mpeg4fa._tools.render_quality import _regions

    ids = _regions(renderer.animator.meshes(frame), renderer, renderer.width)
    face = ids >= 2  # cavity (mouth and eyeballs) or mask
    return int((ndimage.binary_fill_holes(face) & ~face).sum())


def test_no_plane_shows_through_the_corners_of_a_turned_eye(monkeypatch):
    """At yaw ±20° (and the three-axis turns, a wide-eyed surprise) at 512² the eyeballs
    cover the eye openings to their corners: no pixel of the plane is enclosed by the face.
    With the eyeballs reaching 0.1 lid gaps beyond the corners (before) the plane showed
    through the inner corners (12, 6, 8 and 5 pixels), the photo there ≈ 20 mm away from
    its neighbours' (the content gap of docs/benchmarks.md)."""
    import mpeg4fa.animation.interior as interior
    from mpeg4fa.decoder.renderer import FaceRenderer

    turns = [d for name, d in HEAD_TURNS if "yaw" in name]
    frames = [_turn(d) for d in turns] + [_turn({49: 20.0}, "expression=surprise:63")]
    renderer = FaceRenderer(default_head(), 512)
    assert [_holes(renderer, f) for f in frames] == [0] * len(frames)
    monkeypatch.setattr(interior, "EYEBALL_CORNER_MARGIN", 0.1)
    before = FaceRenderer(default_head(), 512)
    assert all(_holes(before, f) > 0 for f in frames[:4])


def test_nodding_does_not_fold_the_jaw_over_the_neck(monkeypatch):
    """Pitch +15° at 256²: the lifted jaw (the skirt) moves down with the head while the neck
    under it has less rotation weight; with the weight falling over a quarter of the neck
    only (before, ``NECK_FALL`` 0.25) the jaw folds over the neck and cuts ≈ 10 mm of photo
    out between two pixels (the jaw shadow against the bright neck), with the fall over
    three quarters at most ≈ 5 mm, no more than the other turns leave out."""
    import mpeg4fa.animation.animator as animator
    from mpeg4fa._tools.render_quality import edge_quality
    from mpeg4fa.decoder.renderer import FaceRenderer

    def measured():
        q = edge_quality(FaceRenderer(default_head(), 256), _turn({48: 15.0}))
        return q.gap_mm, q.turn_step

    gap, step = measured()
    monkeypatch.setattr(animator, "NECK_FALL", 0.25)
    gap_before, step_before = measured()
    assert gap < 5.0 and step < 15, (gap, step)
    assert gap_before > 8.0 and step_before > 25, (gap_before, step_before)
