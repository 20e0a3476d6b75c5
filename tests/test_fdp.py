"""The 84 feature points, FAPU from a neutral face, FAP value ↔ displacement."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.fdp.fapu import Fapu
from mpeg4fa.fdp.points import (
    FEATURE_POINTS,
    GROUP_SIZES,
    FeaturePoints,
    feature_point,
    point_index,
)

NEUTRAL = {  # a made-up neutral face in mm (+x = face's left, +y = up)
    "3.1": (32, 41, 10), "3.3": (32, 29, 10), "3.2": (-32, 41, 10), "3.4": (-32, 29, 10),
    "3.5": (32, 35, 12), "3.6": (-32, 35, 12), "9.15": (0, 0, 20), "2.2": (0, -20, 15),
    "8.3": (25, -22, 12), "8.4": (-25, -22, 12),
}


def test_84_points_in_10_groups():
    assert len(FEATURE_POINTS) == 84
    assert [sum(p.group == g for p in FEATURE_POINTS) for g in GROUP_SIZES] == [
        14, 14, 6, 4, 4, 1, 10, 15, 10, 6]
    assert sum(p.named for p in FEATURE_POINTS) == 47  # 37 unnamed (§8.2)
    assert feature_point("9.15").named and not feature_point("9.4").named
    assert feature_point("2.1").faps == (3, 14, 15)
    assert point_index("2.1") == 0 and point_index("11.6") == 83
    with pytest.raises(KeyError):
        point_index("12.1")


def test_feature_point_container():
    fp = FeaturePoints.from_mapping({"2.1": (0, -60, 5), "9.3": (0, 10)})
    assert len(fp) == 2 and "9.3" in fp and "3.5" not in fp
    assert fp["9.3"].tolist() == [0, 10, 0]
    assert set(fp) == {"2.1", "9.3"}
    with pytest.raises(KeyError):
        fp["3.5"]


def test_fapu_from_neutral_face():
    fapu = Fapu.from_feature_points(FeaturePoints.from_mapping(NEUTRAL))
    assert (fapu.irisd0, fapu.es0, fapu.ens0, fapu.mns0, fapu.mw0) == (12, 64, 35, 20, 50)
    assert fapu.unit("MNS") == pytest.approx(20 / 1024)
    assert fapu.unit("AU") == 1e-5
    sizes = fapu.unit_sizes()
    assert sizes[2] == pytest.approx(20 / 1024) and sizes[0] == 0


def test_displacements_follow_unit_and_direction():
    fapu = Fapu.from_feature_points(FeaturePoints.from_mapping(NEUTRAL))
    # open_jaw 1024 MNS moves the chin down by one MNS0.
    assert fapu.displacement(3, 1024) == pytest.approx([0, -20, 0])
    # stretch_r_cornerlip moves towards the face's right (-x) in MW.
    assert fapu.displacement(7, 512) == pytest.approx([-25, 0, 0])
    assert fapu.fap_value(7, np.array([-25.0, 3.0, 1.0])) == pytest.approx(512)
    m = fapu.displacement_matrix()
    assert not m[47].any()  # head_pitch is a rotation
    with pytest.raises(ValueError, match="not a translation"):
        fapu.fap_value(48, np.zeros(3))


def test_fapu_rejects_missing_or_flipped_points():
    pts = dict(NEUTRAL)
    del pts["9.15"]
    with pytest.raises(ValueError, match="9.15"):
        Fapu.from_feature_points(FeaturePoints.from_mapping(pts))
    flipped = {k: (-x, y, z) for k, (x, y, z) in NEUTRAL.items()}
    with pytest.raises(ValueError, match="es0"):
        Fapu.from_feature_points(FeaturePoints.from_mapping(flipped))
