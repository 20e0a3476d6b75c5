"""Anti-aliased edges (issue 22 item 2): exact sample coverage on synthetic scenes, the
default head's contours measured at every viseme and expression against the stated bounds
(mpeg4fa/_tools/render_quality.py, docs/benchmarks.md), determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpeg4fa._tools.render_quality import BOUNDS, FRAMES, edge_quality
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.decoder.renderer import FaceRenderer
from mpeg4fa.decoder.still import frame_from_assignments
from mpeg4fa.render import Camera, RenderCache, TexturedMesh, render
from mpeg4fa.render.rasterizer import SAMPLES_X, SAMPLES_Y

#: 1 mm = 1 px for a 32 × 32 frame; screen x = 16 + x, screen y = 16 − y.
CAMERA = Camera.orthographic((0.0, 0.0, 100.0), (0.0, 0.0, 0.0), height=32.0)


def rectangle(x0: float, y0: float, x1: float, y1: float, grey: int, *, z: float = 0.0,
              alpha: int | None = None, smooth: bool = True) -> TexturedMesh:
    """A flat-coloured rectangle [x0, x1] × [y0, y1] in screen px, two triangles."""
    sx = np.array([x0, x1, x1, x0]) - 16.0
    sy = 16.0 - np.array([y0, y0, y1, y1])
    verts = np.column_stack([sx, sy, np.full(4, z)])
    tex = np.full((2, 2, 3), grey, np.uint8)
    a = None if alpha is None else np.full((2, 2), alpha, np.uint8)
    return TexturedMesh(verts, [[0, 1, 2], [0, 2, 3]], np.full((4, 2), 0.5), tex, a,
                        smooth_edges=smooth)


def test_edge_pixels_get_the_share_of_samples_the_edge_cuts_off():
    """A white rectangle whose left edge sits at x = 10.3 px over black: the pixels of column
    10 (which the edge crosses) get 255 × (samples right of it) / 16, independently counted
    from the sample pattern; columns inside are white, outside black. Hard edges give 0 or
    255 only."""
    img = render([rectangle(10.3, 4.0, 24.0, 28.0, 255)], CAMERA, 32, 32, (0, 0, 0))
    inside = 10.5 + SAMPLES_X / 16.0 >= 10.3
    assert inside.sum() == 11  # samples at x offsets −3/16 .. 7/16
    want = (255 * int(inside.sum()) + 8) // 16
    assert (img[8:24, 10] == want).all()
    assert (img[8:24, 11:23] == 255).all() and (img[8:24, :10] == 0).all()
    hard = render([rectangle(10.3, 4.0, 24.0, 28.0, 255, smooth=False)], CAMERA, 32, 32,
                  (0, 0, 0))
    assert set(np.unique(hard)) <= {0, 255}


def test_a_horizontal_edge_uses_the_rows_of_the_pattern():
    img = render([rectangle(4.0, 6.6, 28.0, 28.0, 200)], CAMERA, 32, 32, (0, 0, 0))
    inside = 6.5 + SAMPLES_Y / 16.0 >= 6.6
    want = (200 * int(inside.sum()) + 8) // 16
    assert 0 < want < 200
    assert (img[6, 8:24] == want).all()


def test_shared_edges_inside_a_smooth_mesh_cover_each_sample_once():
    """A half-transparent square is two triangles whose diagonal crosses the corner edge
    pixels: no sample is blended twice or missed, so every fully covered pixel has the same
    colour, the diagonal's too."""
    img = render([rectangle(8.0, 8.0, 24.0, 24.0, 255, alpha=128)], CAMERA, 32, 32,
                 (0, 0, 0))
    assert (img[8:24, 8:24] == img[16, 12]).all()
    assert img[16, 12, 0] == 128


def test_a_nearer_smooth_mesh_hides_what_is_behind_it_per_sample():
    """Two smooth rectangles sharing a vertical edge at x = 16.25 at different depths, and a
    third behind both: nothing of the one behind leaks through the shared edge."""
    scene = [rectangle(4.0, 4.0, 16.25, 28.0, 100, z=2.0),
             rectangle(16.25, 4.0, 28.0, 28.0, 200, z=1.0),
             rectangle(0.0, 0.0, 32.0, 32.0, 0, z=-5.0)]
    img = render(scene, CAMERA, 32, 32, (255, 255, 255))
    left = 16.5 + SAMPLES_X / 16.0 < 16.25
    want = (100 * int(left.sum()) + 200 * int((~left).sum()) + 8) // 16
    assert (img[8:24, 16, 0] == want).all()


@pytest.fixture(scope="module")
def head():
    return default_head()


def test_face_contours_are_anti_aliased(head):
    """Contour pixels of the mask (outline and lip opening) get intermediate coverage: an ID
    render of the mask in white over black through the decoder's own meshes has grey pixels
    along the contour only (within one pixel of where the hard render changes)."""
    renderer = FaceRenderer(head, 256)
    meshes = renderer.animator.meshes(frame_from_assignments(["viseme=10"]))
    mask = meshes[1]  # plane, mask, interior (FaceAnimator.meshes' draw order)
    assert mask.smooth_edges and meshes[2].smooth_edges
    white = dataclasses.replace(mask, texture=np.full((1, 1, 3), 255, np.uint8))
    img = render([white], renderer.camera, 256, 256, (0, 0, 0))[..., 0]
    grey = (img > 0) & (img < 255)
    assert grey.sum() > 300
    hard = render([dataclasses.replace(white, smooth_edges=False)], renderer.camera, 256,
                  256, (0, 0, 0))[..., 0]
    edge = np.zeros_like(grey)  # pixels of the hard render with a neighbour of the other kind
    h = hard > 0
    edge[:, 1:] |= h[:, 1:] != h[:, :-1]
    edge[:, :-1] |= h[:, 1:] != h[:, :-1]
    edge[1:] |= h[1:] != h[:-1]
    edge[:-1] |= h[1:] != h[:-1]
    near = edge.copy()
    near[1:] |= edge[:-1]
    near[:-1] |= edge[1:]
    near[:, 1:] |= near[:, :-1].copy()
    near[:, :-1] |= near[:, 1:].copy()
    assert not (grey & ~near).any()


def test_face_frames_are_identical_run_to_run_and_with_the_cache(head):
    renderer = FaceRenderer(head, 256)
    frame = frame_from_assignments(["viseme=10", "expression=joy:40", "49=30000"])
    first = renderer.frame(frame)
    again = renderer.frame(frame)  # the plane now from its fragment layers
    meshes = renderer.animator.meshes(frame)
    fresh = render(meshes, renderer.camera, 256, 256, renderer.background)
    cached = RenderCache()
    for _ in range(3):
        layered = render(meshes, renderer.camera, 256, 256, renderer.background, cache=cached)
    assert np.array_equal(first, again) and np.array_equal(first, fresh)
    assert np.array_equal(first, layered)


@pytest.mark.parametrize("size", sorted(BOUNDS))
def test_contours_stay_within_the_stated_bounds_at_every_viseme_and_expression(head, size):
    renderer = FaceRenderer(head, size)
    bounds = BOUNDS[size]
    for spec in FRAMES:
        q = edge_quality(renderer, frame_from_assignments([spec]))
        for name, bound in bounds.items():
            assert getattr(q, name) <= bound, (size, spec, name, getattr(q, name))
