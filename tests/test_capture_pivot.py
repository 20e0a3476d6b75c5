"""The rotation pivot (eq. 4): gradient, recovery, optimisers, the pull."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mpeg4fa.capture.pivot import PivotWeights, estimate_pivot, pivot_cost
from mpeg4fa.errors import CaptureError

Q = np.array([[-50.0, 75, 55], [50, 75, 55], [0, 95, 70], [0, 10, 95]])
C_TRUE = np.array([3.0, -75.0, -30.0])


def rotations(n=600, axes=(1.0, 1.0, 1.0)):
    t = np.arange(n) / 60.0
    rv = np.stack([axes[0] * 0.15 * np.sin(1.3 * t), axes[1] * 0.2 * np.sin(0.7 * t + 1),
                   axes[2] * 0.08 * np.sin(2.1 * t + 2)], axis=1)
    return Rotation.from_rotvec(rv).as_matrix()


def observe(r, c=C_TRUE):
    return np.einsum("nij,mj->nmi", r, Q - c) + c


def test_gradient_matches_finite_differences():
    r = rotations(200)
    p = observe(r) + np.random.default_rng(0).normal(0, 0.3, (200, 4, 3))
    w = np.ones((200, 4))
    origin = Q.mean(axis=0)
    wts = PivotWeights(1.0, 0.5, 1.0, 1e-3)
    c = np.array([10.0, -50.0, 0.0])
    _, g = pivot_cost(c, Q, p, r, w, origin, wts)
    h = 1e-5
    num = [(pivot_cost(c + h * e, Q, p, r, w, origin, wts)[0]
            - pivot_cost(c - h * e, Q, p, r, w, origin, wts)[0]) / (2 * h) for e in np.eye(3)]
    assert np.allclose(g, num, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("optimizer", ["gn", "gd", "scipy"])
def test_recovers_pivot_of_pure_rotation(optimizer):
    r = rotations()
    origin = Q.mean(axis=0)
    res = estimate_pivot(Q, observe(r), r, np.ones((600, 4)), origin, optimizer=optimizer)
    assert res.converged
    assert np.linalg.norm(res.pivot - C_TRUE) < 0.05
    pull = PivotWeights().C * float(np.sum((res.pivot - origin) ** 2))
    assert res.cost == pytest.approx(pull, abs=1e-4)     # the data terms vanish


def test_single_axis_pull_picks_closest_point_on_axis():
    r = rotations(axes=(0.0, 1.0, 0.0))           # yaw only: the axis is x = 3, z = -30
    origin = np.array([0.0, 40.0, 0.0])
    res = estimate_pivot(Q, observe(r), r, np.ones((600, 4)), origin,
                         weights=PivotWeights(C=1e-5))
    assert res.pivot[0] == pytest.approx(3.0, abs=0.05)
    assert res.pivot[2] == pytest.approx(-30.0, abs=0.05)
    assert res.pivot[1] == pytest.approx(40.0, abs=0.5)   # free along the axis: the pull


def test_zero_weights_ignore_samples():
    r = rotations(100)
    p = observe(r)
    w = np.ones((100, 4))
    p[10:20, 2] = np.nan
    w[10:20, 2] = 0.0
    res = estimate_pivot(Q, p, r, w, Q.mean(axis=0))
    assert np.linalg.norm(res.pivot - C_TRUE) < 0.1


def test_unknown_optimizer():
    r = rotations(10)
    with pytest.raises(ValueError):
        estimate_pivot(Q, observe(r), r, np.ones((10, 4)), np.zeros(3), optimizer="newton")


def test_descent_is_bounded_by_its_evaluation_budget():
    r = rotations(100)
    res = estimate_pivot(Q, observe(r), r, np.ones((100, 4)), Q.mean(axis=0) + 40.0,
                         max_evals=5)
    assert res.evaluations <= 5 and not res.converged
    full = estimate_pivot(Q, observe(r), r, np.ones((100, 4)), Q.mean(axis=0) + 40.0)
    assert full.converged and full.evaluations > 5


def test_a_cost_that_is_not_finite_at_the_start_is_a_capture_error():
    r = rotations(10)
    p = observe(r)
    p[3, 1] = 1e300          # its square overflows eq. 4's sums
    with pytest.raises(CaptureError, match="not finite"):
        estimate_pivot(Q, p, r, np.ones((10, 4)), Q.mean(axis=0))


@pytest.mark.parametrize("optimizer", ["gn", "gd", "scipy"])
def test_the_search_stays_in_the_neighbourhood_of_the_origin(optimizer):
    """§3.2: "we only search the neighbor of the origin". The true pivot lies 170 mm from
    the markers' centroid; a search ball of 100 mm stops on its sphere (the box of scipy at
    its faces), at the point of the ball where eq. 4 is least, nearer the truth than the start."""
    r = rotations()
    origin = Q.mean(axis=0)
    res = estimate_pivot(Q, observe(r), r, np.ones((600, 4)), origin, optimizer=optimizer,
                         radius=100.0)
    d = res.pivot - origin
    if optimizer != "scipy":
        assert np.linalg.norm(d) == pytest.approx(100.0, abs=1e-6)
    else:
        assert np.abs(d).max() == pytest.approx(100.0, abs=1e-6)
    assert np.linalg.norm(res.pivot - C_TRUE) < np.linalg.norm(origin - C_TRUE) - 80.0
    free = estimate_pivot(Q, observe(r), r, np.ones((600, 4)), origin, optimizer=optimizer)
    assert np.linalg.norm(free.pivot - C_TRUE) < 0.05       # 250 mm by default: inside


def test_gauss_newton_matrix_is_the_hessian_where_the_residuals_vanish():
    """Our eq. 4's edge-length term and pull at the true pivot of a noise-free rotation:
    every residual is 0, so the Gauss–Newton matrix the search uses is the exact Hessian
    (central differences of the analytic gradient). (The angle term's model is Gauss–Newton
    in θ, one rank per term: θ is not differentiable where it vanishes, θ² is.)"""
    from mpeg4fa.capture.pivot import _objective

    r = rotations(200)
    wts = PivotWeights(0.0, 0.5, 1.0, 1e-3)
    f = _objective(Q, np.ascontiguousarray(observe(r)), r, np.ones((200, 4)), Q.mean(axis=0),
                   wts)
    _, _, h = f(C_TRUE)
    step = 1e-4
    num = np.stack([(f(C_TRUE + step * e)[1] - f(C_TRUE - step * e)[1]) / (2 * step)
                    for e in np.eye(3)])
    assert np.allclose(h, h.T) and np.allclose(h, num, rtol=1e-4, atol=1e-8)


@pytest.mark.parametrize("cost", ["ours", "paper"])
def test_newton_type_search_finds_the_same_minimum_in_fewer_evaluations(cost):
    """The default search (Gauss–Newton / IRLS curvature, secant-rescaled) against the
    Barzilai–Borwein gradient descent on a noisy capture: the same pivot, and on the
    paper's L1 cost a fraction of the evaluations (158 → 21 on a minute of seed 37)."""
    from mpeg4fa.capture.pivot import PaperWeights
    from mpeg4fa.capture.rigid import fit_linear
    from mpeg4fa.capture.synthetic import generate

    sc = generate(20.0, 60.0, 0.5, translation_mm=2.0, seed=37)
    ref = sc.reference_indices()
    q, p = sc.points[0, ref], np.ascontiguousarray(sc.points[:, ref])
    r, _, _ = fit_linear(q, p, np.ones(3))
    w = np.ones((len(p), 3))
    wts = PaperWeights() if cost == "paper" else PivotWeights()
    gd, gn = (estimate_pivot(q, p, r, w, q.mean(axis=0), weights=wts, optimizer=o,
                             max_evals=5000) for o in ("gd", "gn"))
    assert gd.converged and gn.converged
    assert np.linalg.norm(gn.pivot - gd.pivot) < 1e-3 and gn.cost <= gd.cost + 1e-9
    assert gn.evaluations < (gd.evaluations / 3 if cost == "paper" else gd.evaluations)
