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
