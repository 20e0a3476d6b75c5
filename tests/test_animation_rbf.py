"""RBF interpolation with the affine term (eq. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.animation.rbf import PHI_RADIUS, RbfSystem, apply, phi, warp


def _centres(n=40, seed=1):
    return np.random.default_rng(seed).uniform(-60, 60, size=(n, 3))


def test_phi_is_the_papers_exponential():
    assert PHI_RADIUS == 64.0
    np.testing.assert_allclose(phi([0.0, 64.0, 128.0]), [1.0, np.exp(-1), np.exp(-2)])


def test_system_size_is_n_plus_4_in_3d():
    c = _centres()
    assert RbfSystem.fit(c).size == len(c) + 4


def test_interpolates_the_centres_and_reproduces_affine_fields():
    c = _centres()
    rng = np.random.default_rng(2)
    values = rng.normal(size=(len(c), 3))
    s = RbfSystem.fit(c)
    coeff = s.coefficients(values)
    np.testing.assert_allclose(s.evaluate(coeff, c), values, atol=1e-8)
    # side conditions: Σw = 0 and Σ w c = 0
    w = coeff[:len(c)]
    np.testing.assert_allclose(w.sum(axis=0), 0, atol=1e-8)
    np.testing.assert_allclose(c.T @ w, 0, atol=1e-6)
    # an affine field is reproduced exactly everywhere (the affine term of eq. 7)
    m, t = rng.normal(size=(3, 3)), rng.normal(size=3)
    pts = rng.uniform(-80, 80, size=(25, 3))
    coeff = s.coefficients(c @ m + t)
    np.testing.assert_allclose(s.evaluate(coeff, pts), pts @ m + t, atol=1e-6)


def test_influence_matrix_is_the_per_frame_product():
    c = _centres()
    pts = np.random.default_rng(3).uniform(-70, 70, size=(50, 3))
    s = RbfSystem.fit(c)
    b = s.influence(pts)
    assert b.shape == (50, len(c))
    values = np.random.default_rng(4).normal(size=(len(c), 3))
    np.testing.assert_allclose(apply(b, values), s.evaluate(s.coefficients(values), pts),
                               atol=1e-6)
    np.testing.assert_allclose(apply(b, values), b @ values, rtol=0, atol=1e-12)


def test_coincident_centres_are_rejected():
    c = _centres()
    c[5] = c[6]
    with pytest.raises(ValueError, match="singular"):
        RbfSystem.fit(c)


def test_warp_moves_sources_onto_targets():
    src = np.random.default_rng(5).uniform(0, 100, size=(12, 2))
    dst = src * 1.5 + np.array([3.0, -2.0]) + np.random.default_rng(6).normal(0, 1, (12, 2))
    np.testing.assert_allclose(warp(src, dst, src), dst, atol=1e-7)
