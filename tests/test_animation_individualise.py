"""Individualisation: the Grace Hopper default head and the photo point file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpeg4fa.animation.individualise import (
    DEFAULT_POINTS,
    RIM_SLOPE,
    contour_alpha,
    default_head,
    individualise_files,
    load_photo_points,
    rim_distance,
)
from mpeg4fa.errors import PhotoPointsError
from mpeg4fa.fdp.generic_head import generic_head
from mpeg4fa.fdp.head_model import DATA_DIR


def test_feature_points_land_on_the_photo_positions():
    head = default_head()
    pts = load_photo_points(DEFAULT_POINTS)
    h, w = head.texture.shape[:2]
    for label, px in pts["feature_points"].items():
        uv = head.uv[head.feature_points[label]]
        np.testing.assert_allclose(uv * [w, h], px, atol=0.05, err_msg=label)


def test_default_head_is_the_photo_with_a_scaled_generic_depth():
    head, gen = default_head(), generic_head()
    assert head.texture.shape == (600, 512, 3)
    assert head.name == "grace_hopper"
    g_depth = np.ptp(gen.vertices[:, 2])
    ratio = np.ptp(head.vertices[:, 2]) / g_depth
    assert 0.8 < ratio < 1.3
    # depth is the generic depth scaled uniformly, then flattened towards the rim: never
    # deeper than the scaling, within 1.5 % of it where RIM_SLOPE·d ≥ 1.3·depth, 0 on the rim
    nz = gen.vertices[:, 2] > 1
    r = head.vertices[nz, 2] / gen.vertices[nz, 2]
    scale = r.max()
    assert 0.8 < scale < 1.3 and (r > 0.3 * scale).all()
    d = rim_distance(np.column_stack([head.vertices[:, :2], gen.vertices[:, 2]]),
                     head.triangles)[nz]
    far = RIM_SLOPE * d >= 1.3 * scale * gen.vertices[nz, 2]
    assert far.sum() > 50 and (r[far] > 0.985 * scale).all()
    assert (r[~far] < 0.985 * scale).any()  # the flattening is there
    assert (head.vertices[~nz, 2] <= gen.vertices[~nz, 2] * scale + 0.02).all()
    assert head.plane_z < head.vertices[:, 2].min()


def test_alpha_is_one_inside_zero_outside_with_a_linear_ramp():
    a = contour_alpha(np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]]),
                      60, 60, ramp=4.0)
    assert a[30, 30] == 255 and a[2, 2] == 0 and a[30, 57] == 0
    row = a[30, 5:16].astype(int)
    assert np.all(np.diff(row) >= 0)
    ramp = row[(row > 0) & (row < 255)]
    assert 3 <= len(ramp) <= 5
    steps = np.diff(ramp)
    assert steps.max() - steps.min() <= 1  # linear


def test_default_alpha_separates_person_and_background():
    head = default_head()
    a = head.alpha
    assert a[10, 480] == 0          # sky, top right
    assert a[100, 40] == 0          # flag
    assert a[250, 265] == 255       # face
    assert a[550, 256] == 255       # uniform
    assert 0 < (a[(a > 0) & (a < 255)]).size < 0.05 * a.size


def test_bad_point_files(tmp_path):
    p = tmp_path / "pts.json"
    p.write_text(json.dumps({"format": "other"}))
    with pytest.raises(PhotoPointsError, match="format"):
        load_photo_points(p)
    data = json.loads(DEFAULT_POINTS.read_text())
    data["feature_points"]["99.1"] = [1, 2]
    p.write_text(json.dumps(data))
    with pytest.raises(PhotoPointsError, match="99.1"):
        load_photo_points(p)
    data = json.loads(DEFAULT_POINTS.read_text())
    del data["feature_points"]["3.5"]
    p.write_text(json.dumps(data))
    with pytest.raises(PhotoPointsError, match="3.5"):
        individualise_files(DATA_DIR / "grace_hopper.jpg", p)
    with pytest.raises(PhotoPointsError, match="cannot read"):
        load_photo_points(tmp_path / "missing.json")


def _areas(v, tri):
    a, b, c = v[tri[:, 0], :2], v[tri[:, 1], :2], v[tri[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def test_the_fitted_mask_does_not_fold():
    head = default_head()
    assert _areas(head.vertices, head.triangles).min() > 0.2


_PAIRS = [("2.4", "2.5"), ("2.6", "2.7"), ("2.8", "2.9"), ("2.11", "2.12"), ("2.13", "2.14"),
          ("3.1", "3.2"), ("3.3", "3.4"), ("3.5", "3.6"), ("3.7", "3.8"), ("3.11", "3.12"),
          ("4.1", "4.2"), ("4.3", "4.4"), ("4.5", "4.6"), ("5.1", "5.2"), ("5.3", "5.4"),
          ("8.3", "8.4"), ("8.5", "8.6"), ("8.7", "8.8"), ("8.9", "8.10"), ("9.1", "9.2")]
_MATE = {**dict(_PAIRS), **{b: a for a, b in _PAIRS}}


def test_a_mirrored_photo_gives_the_mirrored_head():
    """The mirrored photo with mirrored points (left and right labels swapped) individualises
    to the mirror image of the default head, without folds: the fit does not depend on the
    side a feature is on."""
    from mpeg4fa.animation.individualise import individualise
    head = default_head()
    pts = load_photo_points(DEFAULT_POINTS)
    w = head.texture.shape[1]
    fp = {_MATE.get(label, label): np.array([w - x, y])
          for label, (x, y) in pts["feature_points"].items()}
    swap = {"left": "right", "right": "left"}
    rim = {"_".join(swap.get(p, p) for p in name.split("_")): np.array([w - x, y])
           for name, (x, y) in pts["rim"].items()}
    contour = pts["contour"].copy()
    contour[:, 0] = w - contour[:, 0]
    photo = np.ascontiguousarray(head.texture[:, ::-1])
    mirrored = individualise(generic_head(), photo,
                             {"feature_points": fp, "rim": rim, "contour": contour})
    assert _areas(mirrored.vertices, mirrored.triangles).min() > 0.2
    centre = (w / 2 - head.image_origin[0]) * head.pixel_mm
    m_centre = (w / 2 - mirrored.image_origin[0]) * mirrored.pixel_mm
    for label in pts["feature_points"]:
        v = head.vertices[head.feature_points[label]]
        q = mirrored.vertices[mirrored.feature_points[_MATE.get(label, label)]]
        assert abs((q[0] - m_centre) + (v[0] - centre)) < 0.05, label
        assert abs(q[1] - v[1]) < 0.05, label
