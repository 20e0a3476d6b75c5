"""Per-frame rigid fits: the paper's linear method (eq. 1–2) and Kabsch/Umeyama."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mpeg4fa.capture.rigid import (
    fit_linear,
    fit_svd,
    interpolate_motion,
    nearest_rotation,
    rotation_angle,
)


@pytest.fixture
def motion():
    rng = np.random.default_rng(5)
    ref = rng.normal(size=(6, 3)) * 60.0
    r = Rotation.random(40, random_state=2).as_matrix()
    t = rng.normal(size=(40, 3)) * 20.0
    cur = np.einsum("nij,mj->nmi", r, ref) + t[:, None]
    return ref, cur, r, t


@pytest.mark.parametrize("fit", [fit_linear, fit_svd])
@pytest.mark.parametrize("m", [3, 4, 6])
def test_exact_recovery(motion, fit, m):
    ref, cur, r, t = motion
    r_est, t_est, ok = fit(ref[:m], cur[:, :m])
    assert ok.all()
    assert np.allclose(r_est, r, atol=1e-9) and np.allclose(t_est, t, atol=1e-7)


@pytest.mark.parametrize("basis", ["consecutive", "anchor"])
def test_linear_is_papers_equation_for_three_markers(motion, basis):
    ref, cur, _, _ = motion
    noisy = cur[:, :3] + np.random.default_rng(1).normal(0, 0.5, cur[:, :3].shape)

    def vectors(p):
        u1 = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
        # eq. 2: consecutive differences p_{i+1} − p_i (the paper) or both from p_1 (ours)
        second = p[2] - (p[1] if basis == "consecutive" else p[0])
        u2 = second / np.linalg.norm(second)
        return np.column_stack([u1, u2, np.cross(u1, u2)])

    r_est, t_est, _ = fit_linear(ref[:3], noisy, basis=basis)
    for k in range(len(noisy)):
        r_lin = vectors(noisy[k]) @ np.linalg.inv(vectors(ref[:3]))      # eq. 1
        r_orth = nearest_rotation(r_lin)
        assert np.allclose(r_est[k], r_orth, atol=1e-9)
        assert np.allclose(t_est[k], (noisy[k] - ref[:3] @ r_orth.T).mean(axis=0))  # eq. 2


def test_nearest_rotation_is_proper():
    rng = np.random.default_rng(0)
    m = rng.normal(size=(50, 3, 3))
    r = nearest_rotation(m)
    assert np.allclose(r @ np.transpose(r, (0, 2, 1)), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    q = Rotation.random(5, random_state=1).as_matrix()
    assert np.allclose(nearest_rotation(q), q)


@pytest.mark.parametrize("fit", [fit_linear, fit_svd])
def test_degenerate_and_missing_frames_are_flagged(motion, fit):
    ref, cur, r, t = motion
    ref3, cur3 = ref[:3].copy(), cur[:, :3].copy()
    cur3[5, 1] = np.nan                                   # only two markers left
    collinear = np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0]])
    r_c, _, ok_c = fit(collinear, collinear[None] + 1.0)
    assert not ok_c[0] and np.allclose(r_c[0], np.eye(3))
    r_est, t_est, ok = fit(ref3, cur3)
    assert not ok[5] and ok.sum() == len(ok) - 1
    assert np.isfinite(r_est).all() and np.isfinite(t_est).all()
    r_f, t_f = interpolate_motion(r_est, t_est, ok)
    assert np.isfinite(r_f).all() and np.allclose(r_f[ok], r_est[ok])
    # with six markers one missing marker does not lose the frame
    cur6 = cur.copy()
    cur6[5, 1] = np.nan
    r6, _, ok6 = fit(ref, cur6)
    assert ok6.all() and np.allclose(r6[5], r[5], atol=1e-9)


def test_interpolation_between_good_frames():
    angles = np.radians(np.arange(11) * 2.0)
    r = Rotation.from_rotvec(np.outer(angles, [0, 1.0, 0])).as_matrix()
    t = np.outer(np.arange(11.0), [1, 0, 0])
    ok = np.ones(11, dtype=bool)
    ok[4:7] = False
    r_bad, t_bad = r.copy(), t.copy()
    r_bad[~ok], t_bad[~ok] = np.eye(3), 0.0
    r_f, t_f = interpolate_motion(r_bad, t_bad, ok)
    assert np.allclose(r_f, r, atol=1e-12) and np.allclose(t_f, t)
    assert np.allclose(np.degrees(rotation_angle(r_f)), np.arange(11) * 2.0)
    with pytest.raises(ValueError):
        interpolate_motion(r, t, np.zeros(11, dtype=bool))
