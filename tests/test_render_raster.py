"""The rasteriser: coverage rule, z-buffer, texture mapping, compositing, clipping, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpeg4fa.errors import RenderError
from mpeg4fa.render import Camera, RenderCache, TexturedMesh, make_background, render
from mpeg4fa.render.camera import _tan
from mpeg4fa.render.composite import parse_colour
from mpeg4fa.render.rasterizer import blend


def grid_mesh(n: int, size: float, z: float = 0.0, jitter: float = 0.0) -> tuple:
    """An n×n grid of quads (2 triangles each) spanning ±size/2 mm, uv over [0, 1]."""
    t = np.linspace(0.0, 1.0, n + 1)
    u, v = np.meshgrid(t, t)
    x = (u - 0.5) * size
    y = (0.5 - v) * size
    if jitter:
        rng = np.random.default_rng(7)
        inner = (slice(1, -1), slice(1, -1))
        x[inner] += rng.uniform(-jitter, jitter, x[inner].shape)
        y[inner] += rng.uniform(-jitter, jitter, y[inner].shape)
    verts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, tris, np.stack([u.ravel(), v.ravel()], axis=1)


def flat(colour: tuple[int, int, int], alpha: int | None = None) -> tuple:
    tex = np.empty((4, 4, 3), np.uint8)
    tex[:] = colour
    return tex, None if alpha is None else np.full((4, 4), alpha, np.uint8)


def front_camera(height_mm: float = 100.0) -> Camera:
    return Camera.orthographic((0, 0, 500), (0, 0, 0), height=height_mm)


def test_blend_is_exact_rounding_for_all_inputs():
    a = np.arange(256, dtype=np.int64)[:, None, None]
    s = np.arange(256, dtype=np.int64)[None, :, None]
    d = np.arange(256, dtype=np.int64)[None, None, :]
    x = a * s + (255 - a) * d
    want = (2 * x + 255) // 510  # floor(x/255 + 1/2); x/255 is never a tie
    y = x + 128
    assert np.array_equal((y + (y >> 8)) >> 8, want)
    assert blend(200, 17, 250) == round((200 * 17 + 55 * 250) / 255)


@pytest.mark.parametrize("jitter", [0.0, 3.0])
def test_shared_edges_are_covered_exactly_once(jitter):
    # Semi-transparent white over black: a pixel blended twice would read 191, a hole 0.
    verts, tris, uv = grid_mesh(12, 90.0, jitter=jitter)
    tex, alpha = flat((255, 255, 255), 128)
    img = render([TexturedMesh(verts, tris, uv, tex, alpha)], front_camera(), 97, 97,
                 background=(0, 0, 0))
    inside = img[5:-5, 5:-5]
    assert set(np.unique(inside)) == {128}
    assert set(np.unique(img)) <= {0, 128}


def test_fan_around_a_vertex_on_a_pixel_centre_has_no_gap_or_overlap():
    # Eight triangles meeting at the exact centre of pixel (8, 8) with edges through centres.
    centre = np.array([0.0, 0.0, 0.0])
    ring = [(np.cos(k * np.pi / 4) * 40, np.sin(k * np.pi / 4) * 40, 0.0) for k in range(8)]
    verts = np.array([centre, *ring])
    tris = np.array([[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)])
    tex, alpha = flat((255, 255, 255), 100)
    cam = Camera.orthographic((0.5, -0.5, 10), (0.5, -0.5, 0), height=17.0)
    img = render([TexturedMesh(verts, tris, np.zeros((9, 2)), tex, alpha)], cam, 17, 17,
                 background=(0, 0, 0))
    assert np.all(img == blend(100, 255, 0))


def test_zbuffer_keeps_the_nearer_surface_in_either_order():
    near = TexturedMesh(*grid_mesh(1, 40.0, z=10.0), *flat((255, 0, 0)))
    far = TexturedMesh(*grid_mesh(1, 80.0, z=-10.0), *flat((0, 0, 255)))
    cam = Camera.perspective((0, 0, 300), (0, 0, 0), fov_y=20)
    a = render([near, far], cam, 64, 64)
    b = render([far, near], cam, 64, 64)
    assert np.array_equal(a, b)
    assert tuple(a[32, 32]) == (255, 0, 0)
    assert tuple(a[32, 14]) == (0, 0, 255)
    assert tuple(a[1, 1]) == (128, 128, 128)


def test_one_to_one_texture_is_reproduced():
    rng = np.random.default_rng(1)
    tex = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    mesh = TexturedMesh(*grid_mesh(3, 64.0), tex)
    img = render([mesh], front_camera(64.0), 64, 64)
    assert np.array_equal(img, tex)


def test_texture_coordinates_are_perspective_correct():
    # A plane tilted 60° away, textured with u encoded in red: each pixel's red must match
    # the u where its viewing ray meets the plane (affine interpolation would be off by ~20).
    tex = np.zeros((1, 256, 3), np.uint8)
    tex[0, :, 0] = np.arange(256)
    ang = math.radians(60)
    x = np.array([-50.0, 50.0, 50.0, -50.0])
    verts = np.stack([x * math.cos(ang), np.array([-30.0, -30, 30, 30]),
                      -x * math.sin(ang)], axis=1)
    uv = np.array([[0, 0.5], [1, 0.5], [1, 0.5], [0, 0.5]])
    mesh = TexturedMesh(verts, [[0, 1, 2], [0, 2, 3]], uv, tex)
    cam = Camera.perspective((0, 0, 120), (0, 0, 0), fov_y=50)
    size = 128
    img = render([mesh], cam, size, size)
    k = cam.scale(size)
    checked = 0
    for i in range(10, size - 10, 7):
        j = size // 2
        # Ray through pixel centre i: direction (sx, 0, -k); plane: z = -x·tan(ang).
        sx = i + 0.5 - size / 2
        t = 120.0 / (k - sx * math.tan(ang))
        px = sx * t
        u = px / math.cos(ang) / 100.0 + 0.5
        if not 0.02 < u < 0.98:
            continue
        assert abs(int(img[j, i, 0]) - (u * 256 - 0.5)) <= 1.01, (i, u, img[j, i, 0])
        checked += 1
    assert checked >= 8


def test_alpha_composites_over_a_background_image():
    tex = np.full((2, 2, 3), 200, np.uint8)
    alpha = np.array([[0, 255], [0, 255]], np.uint8)  # a horizontal ramp after filtering
    mesh = TexturedMesh(*grid_mesh(1, 100.0), tex, alpha)
    bg = np.zeros((50, 50, 3), np.uint8)
    bg[:, :, 1] = np.arange(50)[:, None] * 5
    img = render([mesh], front_camera(100.0), 50, 50, background=bg)
    # Column i samples alpha at texel x = (i + 0.5)/50·2 − 0.5 (clamped at the borders).
    for i in (0, 12, 25, 37, 49):
        fx = math.floor(((i + 0.5) / 50 * 2 - 0.5) * 256 + 0.5)
        a = 0 if fx < 0 else 255 if fx >= 256 else (255 * (fx & 255) + 128) >> 8
        for j in (3, 30):
            want = [blend(a, 200, int(bg[j, i, c])) for c in range(3)]
            assert list(img[j, i]) == want


def test_transparent_fragments_do_not_hide_what_is_behind():
    front = TexturedMesh(*grid_mesh(1, 60.0, z=5.0), *flat((255, 0, 0), 0))
    back = TexturedMesh(*grid_mesh(1, 60.0, z=-5.0), *flat((0, 255, 0)))
    img = render([front, back], front_camera(), 32, 32)
    assert tuple(img[16, 16]) == (0, 255, 0)


def test_geometry_behind_the_near_plane_is_clipped():
    # A floor running from behind the camera to far ahead: only the part ahead is drawn,
    # and it reaches the bottom edge of the frame without a hole.
    verts = np.array([[-500, -20, 500], [500, -20, 500], [500, -20, -2000],
                      [-500, -20, -2000]], float)
    mesh = TexturedMesh(verts, [[0, 1, 2], [0, 2, 3]], np.zeros((4, 2)), *flat((0, 0, 0)))
    cam = Camera.perspective((0, 0, 100), (0, 0, 0), fov_y=60, near=1.0)
    img = render([mesh], cam, 64, 64)
    assert np.all(img[40:] == 0)
    assert np.all(img[:30] == 128)


def test_huge_triangles_beyond_the_guard_band():
    verts = np.array([[-1e7, -1e7, 0], [1e7, -1e7, 0], [0, 1e7, 0]], float)
    mesh = TexturedMesh(verts, [[0, 1, 2]], np.zeros((3, 2)), *flat((9, 9, 9)))
    img = render([mesh], Camera.perspective((0, 0, 10), (0, 0, 0), near=0.5), 16, 16)
    assert np.all(img == 9)


def test_degenerate_and_offscreen_triangles_draw_nothing():
    verts = np.array([[0, 0, 0], [10, 10, 0], [20, 20, 0], [900, 900, 0], [901, 900, 0],
                      [900, 901, 0]], float)
    mesh = TexturedMesh(verts, [[0, 1, 2], [3, 4, 5]], np.zeros((6, 2)), *flat((0, 0, 0)))
    assert np.all(render([mesh], front_camera(), 20, 20) == 128)


def test_frame_box_frames_the_box():
    lo, hi = (-30.0, -60.0, -10.0), (30.0, 60.0, 10.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    for kind in ("orthographic", "perspective"):
        cam = Camera.frame_box(lo, hi, kind=kind, margin=1.2)
        p = cam.project(corners, 200, 200)
        assert p[:, :2].min() > 0 and p[:, :2].max() < 200
        assert p[:, 1].max() - p[:, 1].min() > 200 / 1.2 * 0.8
        assert np.all(p[:, 2] > 0)
    side = Camera.frame_box(lo, hi, direction=(1, 0, 0))
    p = side.project(np.array([[0, 0, 10.0]]), 100, 100)
    assert p[0, 0] < 50  # seen from the face's left (+x), its front (+z) is on the left


def test_projection_follows_the_documented_formulas():
    cam = Camera.perspective((0, 0, 100), (0, 0, 0), fov_y=90)
    p = cam.project(np.array([[10.0, 20.0, 0.0]]), 200, 100)
    assert cam.scale(100) == pytest.approx(50.0, rel=1e-15)
    assert p[0] == pytest.approx([100 + 50 * 10 / 100, 50 - 50 * 20 / 100, 100])
    ortho = Camera.orthographic((0, 0, 100), (0, 0, 0), height=50.0)
    p = ortho.project(np.array([[10.0, 20.0, -5.0]]), 100, 100)
    assert p[0] == pytest.approx([50 + 20, 50 - 40, 105])


def test_tan_matches_libm():
    for deg in (1, 15, 30, 45, 60, 89):
        x = math.radians(deg)
        assert _tan(x) == pytest.approx(math.tan(x), rel=1e-15 if deg <= 60 else 2e-14, abs=0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(vertices=np.zeros((3, 2))), "vertices"),
    (dict(triangles=[[0, 1, 3]]), "indices"),
    (dict(uv=np.zeros((2, 2))), "uv"),
    (dict(texture=np.zeros((4, 4), np.uint8)), "texture"),
    (dict(texture=np.zeros((4, 4, 3), np.float32)), "texture"),
    (dict(alpha=np.zeros((3, 4), np.uint8)), "alpha"),
    (dict(vertices=np.full((3, 3), np.nan)), "finite"),
])
def test_bad_meshes_are_rejected(kwargs, message):
    args = dict(vertices=np.zeros((3, 3)), triangles=[[0, 1, 2]], uv=np.zeros((3, 2)),
                texture=np.zeros((4, 4, 3), np.uint8), alpha=None)
    args.update(kwargs)
    with pytest.raises(RenderError, match=message):
        TexturedMesh(**args)


def test_bad_render_arguments_are_rejected():
    cam = front_camera()
    with pytest.raises(RenderError, match="size"):
        render([], cam, 0, 10)
    with pytest.raises(RenderError, match="background"):
        render([], cam, 10, 10, background=np.zeros((5, 5, 3), np.uint8))
    with pytest.raises(RenderError, match="colour"):
        render([], cam, 10, 10, background="not-a-colour")
    with pytest.raises(RenderError, match="TexturedMesh"):
        render([object()], cam, 10, 10)
    with pytest.raises(RenderError, match="eye == target"):
        Camera.perspective((0, 0, 0), (0, 0, 0))
    with pytest.raises(RenderError, match="parallel"):
        Camera.orthographic((0, 0, 10), (0, 0, 0), up=(0, 0, 1), height=10)
    with pytest.raises(RenderError, match="fov"):
        Camera.perspective((0, 0, 1), (0, 0, 0), fov_y=180)


def test_backgrounds():
    assert np.all(render([], front_camera(), 3, 2) == 128)
    assert parse_colour("white") == (255, 255, 255)
    assert parse_colour("#102030") == (16, 32, 48)
    assert parse_colour("1,2,3") == (1, 2, 3)
    assert make_background((1, 2, 3), 4, 2).shape == (2, 4, 3)
    with pytest.raises(RenderError):
        parse_colour("1,2,300")


def test_cached_layers_give_the_same_pixels():
    rng = np.random.default_rng(3)
    tex = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
    alpha = rng.integers(0, 256, (32, 32), dtype=np.uint8)
    plane = TexturedMesh(*grid_mesh(6, 90.0, z=-20.0, jitter=2.0), tex, alpha)
    cam = Camera.perspective((10, 5, 200), (0, 0, 0), fov_y=30)
    cache = RenderCache()
    for step in range(5):
        front = TexturedMesh(*grid_mesh(3, 30.0 + step, z=10.0), *flat((9, 99, 199)))
        meshes = [plane, front]
        assert np.array_equal(render(meshes, cam, 40, 40, cache=cache),
                              render(meshes, cam, 40, 40)), step
    assert cache.hits == 3  # drawn, recorded, then composited from the layer three times
    # a mesh covering pixels twice (folded over itself) is never layered
    v, t, uv = grid_mesh(2, 60.0)
    folded = TexturedMesh(np.concatenate([v, v + [5, 0, 1]]), np.concatenate([t, t + len(v)]),
                          np.concatenate([uv, uv]), tex, alpha)
    cache = RenderCache()
    for _ in range(3):
        assert np.array_equal(render([folded], cam, 40, 40, cache=cache),
                              render([folded], cam, 40, 40))
    assert cache.hits == 0


@settings(max_examples=60, deadline=None)
@given(coords=st.lists(st.floats(-1e7, 1e7, allow_nan=False), min_size=9, max_size=9),
       uvs=st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6),
       persp=st.booleans())
def test_any_triangle_renders_without_error(coords, uvs, persp):
    # Arbitrary geometry (huge, degenerate, behind the eye, uv far outside [0, 1]) must draw
    # without an error, stay inside the frame, and give the same bits twice.
    rng = np.random.default_rng(5)
    tex = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    mesh = TexturedMesh(np.reshape(coords, (3, 3)), [[0, 1, 2]], np.reshape(uvs, (3, 2)), tex,
                        rng.integers(0, 256, (5, 7), dtype=np.uint8))
    cam = (Camera.perspective((0, 0, 50), (0, 0, 0), near=0.5) if persp
           else Camera.orthographic((0, 0, 50), (0, 0, 0), height=100.0))
    a = render([mesh], cam, 24, 18, background=(1, 2, 3))
    assert a.shape == (18, 24, 3) and a.dtype == np.uint8
    assert np.array_equal(a, render([mesh], cam, 24, 18, background=(1, 2, 3)))
