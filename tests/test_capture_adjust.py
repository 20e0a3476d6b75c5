"""Adjustment to a head model (Section 4.2), FAP conversion and key frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mpeg4fa.capture.adjust import (
    capture_to_faps,
    extract_key_frames,
    head_distances,
    resample,
    scaling,
)
from mpeg4fa.capture.compensate import (
    CompensationOptions,
    compensate,
    estimate_head_motion,
)
from mpeg4fa.capture.markerset import default_markerset
from mpeg4fa.capture.synthetic import NEUTRAL, generate
from mpeg4fa.errors import CaptureError
from mpeg4fa.fdp.fapu import Fapu
from mpeg4fa.fdp.points import FeaturePoints

FAPU = Fapu(10.0, 64.0, 50.0, 30.0, 50.0)


def _head(scale=1.0):
    ms = default_markerset("paper23")
    return FeaturePoints.from_mapping({fp: np.asarray(NEUTRAL[label]) * scale
                                       for label, fp in ms.feature_points.items()})


@pytest.fixture(scope="module")
def capture():
    sc = generate(5.0, 60.0, 0.0, translation_mm=0.0, seed=3, neutral_start=0.5)
    # per-frame fits: the conversion is checked to the AU on noise-free data (the default
    # temporal filter smooths the rotation by up to ~2 AU here)
    motion = estimate_head_motion(sc.points, sc.reference_indices(), sc.rate,
                                  CompensationOptions(smooth=0.0, quasi_rigid=False))
    return sc, motion, compensate(sc.points, motion)


def test_same_face_gives_unit_scaling_and_exact_faps(capture):
    sc, motion, comp = capture
    ms = default_markerset("paper23")
    conv = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU, motion=motion)
    assert np.allclose(conv.scaling.upper[:2], 1.0, atol=0.01)
    assert np.allclose(conv.scaling.lower[:2], 1.0, atol=0.01)
    seq = conv.sequence
    chin = sc.labels.index("chin")
    drop = -(sc.nonrigid[:, chin, 1] - sc.nonrigid[0, chin, 1])
    expected = np.maximum(drop / FAPU.unit("MNS"), 0.0)            # FAP 3 open_jaw, down
    assert np.abs(seq.values[:, 2] - expected).max() <= 2.0
    assert seq.values[:, 2].max() > 300
    corner = sc.labels.index("lip_corner_l")
    stretch = (sc.nonrigid[:, corner, 0] - sc.nonrigid[0, corner, 0]) / FAPU.unit("MW")
    assert np.abs(seq.values[:, 52] - stretch).max() <= 2.0       # FAP 53 stretch_l_cornerlip
    assert {3, 31, 32, 51, 52, 53, 54, 48, 49, 50} <= set(seq.faps_used())
    seq.validate()


def test_head_rotation_faps(capture):
    sc, motion, comp = capture
    conv = capture_to_faps(comp, sc.labels, sc.rate, default_markerset("paper23"), _head(),
                           FAPU, motion=motion, head_pose="neutral")
    a = conv.axes
    r_face = np.einsum("ij,njk,lk->nil", a, sc.rotations, a)
    yaw, pitch, roll = Rotation.from_matrix(r_face).as_euler("YXZ").T
    vals = conv.sequence.values
    assert np.abs(vals[:, 47] - pitch / 1e-5).max() <= 1.0
    assert np.abs(vals[:, 48] - yaw / 1e-5).max() <= 1.0
    assert np.abs(vals[:, 49] - roll / 1e-5).max() <= 1.0
    assert np.abs(vals[:, 48]).max() > 10000       # the head does turn


def test_head_rotation_faps_from_the_median_pose(capture):
    """The default: FAPs 48–50 from the take's median head pose (R_med⁻¹ R_k), computed
    here from the true rotations; and a take whose every pose is turned 14° up from the
    neutral frame's (Facial-Sing's singer holds the head up in frame 0, down on the median):
    from the neutral frame every FAP 48 shifts by those 14°, from the median pose it
    hardly moves."""
    sc, motion, comp = capture
    ms = default_markerset("paper23")
    a = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU, motion=motion).axes
    truth = Rotation.from_matrix(np.einsum("ij,njk,lk->nil", a, sc.rotations, a))
    med = Rotation.from_rotvec(np.median(truth.as_rotvec(), axis=0))
    yaw, pitch, roll = (med.inv() * truth).as_euler("YXZ").T
    vals = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU,
                           motion=motion).sequence.values
    for k, angle in zip((47, 48, 49), (pitch, yaw, roll), strict=True):
        assert np.abs(vals[:, k] - angle / 1e-5).max() <= 1.0
    # every pose turned 14° up about the face's x axis (R_k T): nearly the same
    # median-relative pitch (the median of rotation vectors does not commute exactly with
    # the tilt: 0.03° here), whereas from the neutral frame every FAP 48 moves by −14°
    tilt = Rotation.from_euler("x", -np.radians(14.0))
    tilted = motion.rotations @ (a.T @ tilt.as_matrix() @ a)      # R_k T in capture axes
    moved = type(motion)(**{**vars(motion), "rotations": tilted})
    again = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU,
                            motion=moved).sequence.values
    before, after = (capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU, motion=mo,
                                     head_pose="neutral").sequence.values for mo in (motion, moved))
    assert np.median(np.abs(again[:, 47] - vals[:, 47])) <= 175.0      # 0.1°
    assert np.median(after[:, 47] - before[:, 47]) == pytest.approx(-np.radians(14.0) / 1e-5,
                                                                    rel=0.05)
    with pytest.raises(CaptureError, match="head pose"):
        capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU, motion=motion,
                        head_pose="first")


def test_scaling_to_a_larger_head(capture):
    sc, motion, comp = capture
    ms = default_markerset("paper23")
    base = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(), FAPU)
    big = capture_to_faps(comp, sc.labels, sc.rate, ms, _head(1.5), FAPU)
    assert np.allclose(big.scaling.upper, np.array(base.scaling.upper) * 1.5)
    assert np.allclose(big.scaling.lower, np.array(base.scaling.lower) * 1.5)
    assert np.allclose(big.displacements, base.displacements * 1.5, equal_nan=True)


def test_missing_marker_unmasks_its_faps(capture):
    sc, motion, comp = capture
    comp = comp.copy()
    chin = sc.labels.index("chin")
    comp[100:110, chin] = np.nan
    seq = capture_to_faps(comp, sc.labels, sc.rate, default_markerset("paper23"), _head(),
                          FAPU).sequence
    assert not seq.mask[100:110, 2].any() and seq.mask[:100, 2].all()
    assert seq.mask[100:110, 52].all()


def test_key_frames_pick_the_apex(capture):
    sc, motion, comp = capture
    seq = capture_to_faps(comp, sc.labels, sc.rate, default_markerset("paper23"), _head(),
                          FAPU).sequence
    keys = extract_key_frames(seq, [{"start": 1.0, "end": 2.0, "viseme": "aa"},
                                    {"start": 0.0, "end": 0.4, "expression": 0}])
    assert keys[0].number == 10 and keys[0].kind == "viseme"
    t = seq.timestamps
    inside = np.flatnonzero((t >= 1.0) & (t <= 2.0))
    assert keys[0].frame in inside and keys[0].faps[3] == seq.values[keys[0].frame, 2]
    assert keys[1].number == 0 and keys[1].faps == {}       # neutral start: no offsets
    with pytest.raises(CaptureError, match="no frame"):
        extract_key_frames(seq, [{"start": 50.0, "end": 51.0, "viseme": 1}])
    with pytest.raises(CaptureError, match="viseme"):
        extract_key_frames(seq, [{"start": 0.0, "end": 1.0, "viseme": "zz"}])


def test_resample_and_head_distances():
    seq = capture_to_faps(np.repeat(np.array([list(NEUTRAL.values())]), 120, axis=0),
                          list(NEUTRAL), 60.0, default_markerset("paper23"), _head(),
                          FAPU).sequence
    out = resample(seq, 25.0)
    assert len(out) == 50 and out.frame_rate == 25.0
    d = head_distances(_head())
    assert d["mouth_width_x"] == pytest.approx(50.0)
    assert scaling(d, d).upper == (1.0, 1.0, 1.0)
    with pytest.raises(CaptureError, match="lacks"):
        head_distances({"3.3": (0, 0, 0)})
