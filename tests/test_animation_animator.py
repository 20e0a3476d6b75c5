"""FAP frames → deformed meshes: displacements, region rules, eyelids, visemes, rotation."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.animation import FaceAnimator, default_camera
from mpeg4fa.animation.animator import rotation_matrix
from mpeg4fa.animation.feather import rim_feather
from mpeg4fa.animation.individualise import default_head, rim_distance
from mpeg4fa.animation.skirt import SKIRT_HEIGHT_MM, SKIRT_INNER_MM, lift_field
from mpeg4fa.errors import AnimationError, FapRangeError
from mpeg4fa.fap.keyframes import EXPRESSION_KEYFRAMES, VISEME_KEYFRAMES, viseme_vector
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams
from mpeg4fa.fdp.generic_head import generic_head
from mpeg4fa.fdp.head_model import REGIONS
from mpeg4fa.render import Camera, RenderCache, TexturedMesh, render


@pytest.fixture(scope="module")
def anim() -> FaceAnimator:
    return FaceAnimator(default_head())


def _vals(**faps: float) -> np.ndarray:
    v = np.zeros(68)
    for k, x in faps.items():
        v[int(k[1:]) - 1] = x
    return v


def _areas(v, tri):
    a, b, c = v[tri[:, 0], :2], v[tri[:, 1], :2], v[tri[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def test_neutral_frame_is_the_head(anim):
    plane, mask, cavity, glasses = anim.meshes(None)
    head = anim.head.vertices
    np.testing.assert_array_equal(mask.vertices[:, :2], head[:, :2])
    # the depth: the head's plus the skirt's (mpeg4fa/animation/skirt.py): its table at the
    # vertices, 35 mm on the rim (z = 0 there; within the 2 mm table's bilinear rounding)
    # and nothing from 23 mm inside it (20 mm and the table's 2 mm nodes)
    lift = mask.vertices[:, 2].astype(np.float64) - head[:, 2]
    rim = rim_feather(anim.head, anim.rig().mask_triangles).rim
    field = lift_field(head.astype(np.float64)[rim][:, :, :2])
    np.testing.assert_allclose(lift, field.at(head.astype(np.float64)), atol=1e-5)
    on_rim = head[:, 2] == 0
    assert on_rim.sum() > 50 and np.abs(lift[on_rim] - SKIRT_HEIGHT_MM).max() < 0.5
    far = rim_distance(head.astype(np.float64), anim.head.triangles) >= SKIRT_INNER_MM + 3
    assert far.sum() > 200 and np.abs(lift[far]).max() <= 1e-5
    np.testing.assert_array_equal(mask.uv, anim.head.uv)
    assert plane.alpha is anim.head.alpha
    corners = anim.head.plane_rectangle()
    lo, hi = plane.bounds()
    np.testing.assert_allclose(lo[:2], corners[:, :2].min(axis=0), atol=1e-4)
    np.testing.assert_allclose(hi[:2], corners[:, :2].max(axis=0), atol=1e-4)
    # the interior hides behind the closed lips and the lids
    assert len(cavity.triangles) > 0
    # the glasses' overlay: the photo under the accessory's alpha, in front of the mask
    assert glasses.texture is anim.head.texture and glasses.alpha.max() == 255


def test_fap_moves_its_feature_point_by_value_times_fapu(anim):
    fp, v0 = anim.head.feature_points, anim.neutral
    mns = anim.fapu.unit("MNS")
    v, _ = anim.deform(_vals(f4=200))  # lower_t_midlip: inner upper lip down
    np.testing.assert_allclose(v[fp["2.2"]] - v0[fp["2.2"]], [0, -200 * mns, 0], atol=1e-9)
    np.testing.assert_allclose(v[fp["2.3"]], v0[fp["2.3"]], atol=1e-9)  # other lip stays
    mw = anim.fapu.unit("MW")
    v, _ = anim.deform(_vals(f6=100))  # stretch_l_cornerlip: towards the face's left (+x)
    np.testing.assert_allclose(v[fp["2.4"]] - v0[fp["2.4"]], [100 * mw, 0, 0], atol=1e-9)


def test_jaw_opens_and_the_lower_lip_rides_with_it(anim):
    fp, v0, head = anim.head.feature_points, anim.neutral, anim.head
    v, _ = anim.deform(_vals(f3=500))
    d = 500 * anim.fapu.unit("MNS")
    np.testing.assert_allclose(v[fp["2.1"]] - v0[fp["2.1"]], [0, -d, 0], atol=1e-9)
    np.testing.assert_allclose(v[fp["2.3"]] - v0[fp["2.3"]], [0, -d, 0], atol=1e-9)
    np.testing.assert_allclose(v[fp["2.2"]], v0[fp["2.2"]], atol=1e-9)
    # static vertices keep hindbrain and neck still, bit for bit
    np.testing.assert_array_equal(v[head.static], v0[head.static])
    # upper-lip vertices hardly move, lower-lip vertices follow the jaw
    up = head.regions == REGIONS.index("upper_lip")
    lo = head.regions == REGIONS.index("lower_lip")
    assert np.abs(v[up, 1] - v0[up, 1]).max() < 0.35 * d
    assert (v0[lo, 1] - v[lo, 1]).min() > 0.6 * d


def test_eyelids_close_exactly_onto_the_other_lid(anim):
    fp, v0 = anim.head.feature_points, anim.neutral
    v, _ = anim.deform(_vals(f19=1024, f20=1024))
    for top, bottom in (("3.1", "3.3"), ("3.2", "3.4")):
        np.testing.assert_allclose(v[fp[top], 1], v0[fp[bottom], 1], atol=1e-9)
    # every upper-lid vertex lands on (not through) the lower lid: no fold-over
    assert _areas(v, anim.head.triangles).min() > -1e-9
    v, _ = anim.deform(_vals(f19=512, f20=512, f21=512, f22=512))
    for top, bottom in (("3.1", "3.3"), ("3.2", "3.4")):
        np.testing.assert_allclose(v[fp[top], 1], v[fp[bottom], 1], atol=1e-9)


@pytest.mark.parametrize("kind, n", [("viseme", k) for k in range(1, 15)]
                         + [("expression", k) for k in range(1, 7)])
def test_no_fold_overs_for_any_viseme_or_expression(anim, kind, n):
    if kind == "viseme":
        frame = FapFrame.from_dict({}, viseme=VisemeParams(n, 0, 63))
    else:
        frame = FapFrame.from_dict({}, viseme=VisemeParams(10, 0, 63),
                                   expression=ExpressionParams(n, 63))
    v, _ = anim.deform(anim.low_level(frame))
    areas = _areas(v, anim.head.triangles)
    assert areas.min() > 0.0, f"triangle folds over for {kind} {n}"


def test_visemes_are_distinct_mouth_shapes(anim):
    fp = anim.head.feature_points
    lips = [fp[p] for p in ("2.2", "2.3", "2.4", "2.5", "8.1", "8.2", "8.3", "8.4")]
    shapes = []
    for n in range(15):
        v, _ = anim.deform(VISEME_KEYFRAMES[n])
        shapes.append(v[lips].ravel())
    shapes = np.array(shapes)
    d = np.linalg.norm(shapes[:, None] - shapes[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() > 1.0  # mm: every pair of visemes differs visibly
    # aa opens widest, PP keeps the lips together
    opening = [shapes[n][3 * 0 + 1] - shapes[n][3 * 1 + 1] for n in range(15)]
    assert int(np.argmax(opening)) == 10
    assert abs(opening[1]) < 0.5


def test_viseme_blend_and_expression_intensity(anim):
    np.testing.assert_array_equal(viseme_vector(VisemeParams(10, 14, 63)), VISEME_KEYFRAMES[10])
    np.testing.assert_array_equal(viseme_vector(VisemeParams(10, 14, 0)), VISEME_KEYFRAMES[14])
    mid = viseme_vector(VisemeParams(10, 14, 21))
    np.testing.assert_allclose(mid, VISEME_KEYFRAMES[10] / 3 + VISEME_KEYFRAMES[14] * 2 / 3)
    anim_frame = FapFrame.from_dict({3: 100}, viseme=VisemeParams(4, 0, 63),
                                    expression=ExpressionParams(1, 21, 6, 63))
    a = anim.low_level(anim_frame)
    expect = VISEME_KEYFRAMES[4] + EXPRESSION_KEYFRAMES[1] / 3 + EXPRESSION_KEYFRAMES[6]
    expect[2] += 100
    np.testing.assert_allclose(a, expect)


def test_head_rotation_about_the_neck_joint(anim):
    head = anim.head
    yaw = np.radians(30)
    vals = _vals(f49=yaw / 1e-5)
    mask = anim.meshes(values=vals)[1]
    v0 = anim.meshes(None)[1].vertices.astype(np.float64)  # neutral, with the skirt's depth
    j = head.neck_joint.astype(np.float64)
    nose = head.feature_points["9.3"]
    r = rotation_matrix(0, yaw, 0)
    np.testing.assert_allclose(mask.vertices[nose], j + r @ (v0[nose] - j), atol=1e-4)
    assert mask.vertices[nose, 0] > v0[nose, 0] + 20  # turned towards the face's left (+x)
    bottom = v0[:, 1] < v0[:, 1].min() + 1
    np.testing.assert_allclose(mask.vertices[bottom], v0[bottom], atol=1e-4)
    np.testing.assert_allclose(rotation_matrix(0.3, -0.2, 0.1) @ rotation_matrix(0.3, -0.2, 0.1).T,
                               np.eye(3), atol=1e-15)
    # +pitch nods down, +roll tilts the top of the head to the face's right
    assert (rotation_matrix(0.2, 0, 0) @ [0, 0, 1])[1] < 0
    assert (rotation_matrix(0, 0, 0.2) @ [0, 1, 0])[0] < 0


def test_split_plane_gives_the_same_pictures_and_keeps_its_unmoving_part(anim):
    """With split_plane the image plane is its unmoving part (the same mesh every frame, so
    RenderCache composites it while the head turns) and the rest; pixels equal the whole
    plane drawn as one mesh, folds of the turned plane over its still part included."""
    cam = default_camera(anim.head)
    caches = {256: RenderCache(capacity=8), 512: RenderCache(capacity=8)}
    still = None
    for pitch, yaw, roll in ((0, 0, 0), (-8000, 30000, 4000), (42000, 43000, 45000),
                             (-58000, 0, 56000), (0, -30000, 0)):
        vals = _vals(f3=300, f19=400, f48=pitch, f49=yaw, f50=roll)
        whole = anim.meshes(values=vals)
        split = anim.meshes(values=vals, split_plane=True)
        assert len(split) == len(whole) + 1 == 5  # the glasses last
        for a, b in zip(split[2:], whole[1:], strict=True):
            assert a.vertices.tobytes() == b.vertices.tobytes()
        assert still is None or split[0] is still
        still = split[0]
        assert len(split[0].triangles) + len(split[1].triangles) == len(whole[0].triangles)
        moved = (whole[0].vertices != anim._plane_neutral.astype(np.float32)).any(axis=1)
        assert moved.any() == bool(pitch or yaw or roll)
        unmoved = {tuple(p) for p in whole[0].vertices[~moved].tolist()}
        assert all(tuple(p) in unmoved for p in split[0].vertices.tolist())
        for size in (256, 512):
            assert np.array_equal(render(split, cam, size, size, cache=caches[size]),
                                  render(whole, cam, size, size))
    # drawn, recorded, then composited from its layer in the three frames after
    assert [c.hits for c in caches.values()] == [3, 3]


def test_plane_leaves_out_only_cells_that_draw_nothing(anim):
    """The image plane lacks the grid cells over the photo's background; drawing the full
    grid instead (same vertices) gives the same pixels in any pose."""
    cam = default_camera(anim.head)
    for pitch, yaw, roll in ((0, 0, 0), (-8000, 30000, 4000), (20000, -45000, -15000)):
        plane = anim.meshes(values=_vals(f48=pitch, f49=yaw, f50=roll))[0]
        nx, ny = len(np.unique(plane.uv[:, 0])), len(np.unique(plane.uv[:, 1]))
        idx = np.arange(nx * ny).reshape(ny, nx)
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
        grid = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                               np.stack([b, c, d], -1).reshape(-1, 3)])
        assert 0.2 * len(grid) < len(grid) - len(plane.triangles) < 0.5 * len(grid)
        full = TexturedMesh(plane.vertices, grid, plane.uv, plane.texture, plane.alpha)
        for size in (256, 512):
            assert np.array_equal(render([plane], cam, size, size),
                                  render([full], cam, size, size))


def test_frames_are_reproducible(anim):
    other = FaceAnimator(default_head())
    vals = VISEME_KEYFRAMES[13] + EXPRESSION_KEYFRAMES[4] + _vals(f48=8000, f49=-20000)
    for a, b in zip(anim.meshes(values=vals), other.meshes(values=vals), strict=True):
        assert a.vertices.tobytes() == b.vertices.tobytes()


def test_rendered_neutral_frame_reproduces_the_photo(anim):
    head = anim.head
    h, w = head.texture.shape[:2]
    corners = head.plane_rectangle()
    cx, cy = corners[:, 0].mean(), corners[:, 1].mean()
    cam = Camera.orthographic((cx, cy, 1000.0), (cx, cy, 0.0), height=h * head.pixel_mm)
    img = render(anim.meshes(None), cam, w, h, background=(0, 255, 0))
    a = head.alpha[..., None] / 255.0
    expect = head.texture * a + (1 - a) * np.array([0, 255, 0])
    face = np.zeros((h, w), bool)
    face[150:330, 190:340] = True
    diff = np.abs(img.astype(float) - expect)
    assert diff[face].mean() < 6.0
    assert diff.mean() < 6.0


def test_default_camera_frames_the_head():
    head = default_head()
    cam = default_camera(head)
    assert cam.kind == "perspective"
    assert default_camera(head, "orthographic").kind == "orthographic"


def test_heads_that_cannot_be_animated_and_bad_values(anim):
    with pytest.raises(AnimationError, match="texture"):
        FaceAnimator(generic_head())
    with pytest.raises(AnimationError, match="68"):
        anim.meshes(values=np.zeros(10))
    with pytest.raises(AnimationError, match="finite"):
        anim.meshes(values=np.full(68, np.nan))
    with pytest.raises(FapRangeError, match="viseme_select1"):
        anim.low_level(FapFrame.from_dict({}, viseme=VisemeParams(15, 0, 63)))
    with pytest.raises(FapRangeError, match="expression_select2"):
        anim.low_level(FapFrame.from_dict({}, expression=ExpressionParams(1, 10, 7, 40)))
    # a decoded intensity past 63 (64 at fap_quant 8) draws with the weight clamped to 1
    assert np.array_equal(
        anim.low_level(FapFrame.from_dict({}, expression=ExpressionParams(1, 10, 2, 64))),
        anim.low_level(FapFrame.from_dict({}, expression=ExpressionParams(1, 10, 2, 63))))
