"""FaceAnimator.rig(): the exported deformation rig describes what the animator does."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.animation import FaceAnimator
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.fdp.fapu import ANGLE_UNIT


@pytest.fixture(scope="module")
def anim() -> FaceAnimator:
    return FaceAnimator(default_head())


def test_fields_and_controls_cover_every_vertex_once(anim):
    rig = anim.rig()
    n = len(anim.neutral)
    assert np.array_equal(rig.controls, np.unique(rig.controls))
    count = np.zeros(n, int)
    count[rig.controls] += 1
    for f in rig.fields:
        count[f.targets] += 1
        assert f.controls.max() < len(rig.controls)
    assert (count == 1).all()
    np.testing.assert_allclose(rig.cavity_points, anim.deform(np.zeros(68))[1], atol=1e-12)
    # a copy: changing it leaves the animator alone
    rig.controls[:] = 0
    assert anim.rig().controls.any()


def test_eye_rows_match_the_feature_points(anim):
    rig, fp = anim.rig(), anim.head.feature_points
    for eye, (pupil, top, bottom) in zip(rig.eyes, (("3.5", "3.1", "3.3"),
                                                    ("3.6", "3.2", "3.4")), strict=True):
        assert [rig.controls[eye.pupil], rig.controls[eye.top], rig.controls[eye.bottom]] == \
            [fp[pupil], fp[top], fp[bottom]]
        assert eye.pupil in eye.middle
        assert eye.middle_offset.shape == (len(eye.middle), 3)
        y = anim.neutral[rig.controls, 1]
        assert eye.gap == y[eye.top] - y[eye.bottom] > 0


def test_pupil_limits_are_the_ones_applied(anim):
    rig = anim.rig()
    for eye in rig.eyes:
        v = np.zeros(68)
        v[eye.yaw_fap] = 0.5 / ANGLE_UNIT  # r·sin(0.5 rad) is past the limit
        d = anim.control_displacements(v)[eye.pupil]
        assert d[0] == rig.pupil_limit_x * eye.half_width
        v[eye.pitch_fap] = -0.5 / ANGLE_UNIT
        d = anim.control_displacements(v)[eye.pupil]
        assert d[1] == pytest.approx(rig.pupil_limit_y * eye.gap, abs=1e-12)
        v[eye.pitch_fap] = 0.02 / ANGLE_UNIT  # within: the eyeball radius
        d = anim.control_displacements(v)[eye.pupil]
        assert d[1] == pytest.approx(-rig.eyeball_radius * np.sin(0.02), abs=1e-12)


def test_displacements_are_linear_until_the_lids_overlap_then_clamped(anim):
    """The rig's documented model: linear in the FAP values, except that past closure
    (s > 1) the middle row gains (s − 1)·middle_offset over the linear extrapolation."""
    rig = anim.rig()
    closed = np.zeros(68)
    closed[18:22] = 512.0  # each lid half way: s = 1 in both eyes (1024 IRISD = the gap)
    at_closure = anim.control_displacements(closed)
    for s in (1.0, 1.5, 2.5):
        d = anim.control_displacements(s * closed)
        want = s * at_closure
        for eye in rig.eyes:
            want[eye.middle] += (s - 1.0) * eye.middle_offset
        np.testing.assert_allclose(d, want, rtol=0, atol=1e-9)
    past = anim.control_displacements(2.0 * closed)
    assert np.abs(past - 2.0 * at_closure).max() > 0.1  # the clamp is not a no-op


def test_interior_moves_by_its_linear_map_and_the_pupils(anim):
    """The rig's interior model: cavity_linear · values, plus each eyeball's pupil
    displacement; the upper teeth (points no FAP moves) stay with the head."""
    rig = anim.rig()
    rng = np.random.default_rng(7)
    v = np.zeros(68)
    v[[2, 13, 14, 42, 43, 44, 45]] = rng.uniform(-300, 300, 7)
    v[[22, 23, 24, 25]] = rng.uniform(-20000, 20000, 4)
    want = rig.cavity_points + (rig.cavity_linear @ v).reshape(-1, 3)
    ctrl = anim.control_displacements(v)
    for eye, ball in zip(rig.eyes, rig.eyeballs, strict=True):
        want[ball] += ctrl[eye.pupil]
    np.testing.assert_allclose(anim.deform(v)[1], want, rtol=0, atol=1e-9)
    # the upper teeth (13 × 3 points) and the back wall's upper rows stay with the skull,
    # only following the lip corners sideways
    lin = rig.cavity_linear.reshape(-1, 3, 68)
    still = ~np.any(lin[:, 1:] != 0, axis=(1, 2))
    still[np.concatenate(rig.eyeballs)] = False
    assert still.sum() >= 39 + 27
    # the mask leaves out exactly the eye openings' triangles
    middle = np.concatenate([rig.controls[e.middle] for e in rig.eyes])
    drawn = ~np.isin(anim.head.triangles, middle).any(axis=1)
    assert np.array_equal(rig.mask_triangles, anim.head.triangles[drawn])
    assert 0 < (~drawn).sum() <= 48
