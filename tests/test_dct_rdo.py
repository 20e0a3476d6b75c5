"""The DCT encoder's rate–distortion choice of levels (``dct.rdo``): its bit costs are the
writer's, and its choices are the least ``D + λ·R`` by exhaustive search."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mpeg4fa.fap.bitio import BitWriter
from mpeg4fa.fap.dct.codec import write_segment
from mpeg4fa.fap.dct.model import DctSegment, SegmentContext
from mpeg4fa.fap.dct.rdo import ac_bits, choose_ac, choose_dc, choose_track, dc_bits
from mpeg4fa.fap.dct.transform import forward, reconstruct

_MASK = np.zeros(68, dtype=bool)
_MASK[18] = True  # one track: fap19, QP 1, so fap_quant q gives DC step q


def _written(levels: np.ndarray, previous_dc: int | None) -> tuple[int, int]:
    """(dc_bits, ac_bits) of a one-track segment as the writer writes it."""
    seg = DctSegment(previous_dc is None, 0, 16, _MASK, 3, levels.reshape(1, 16))
    ctx = None if previous_dc is None else SegmentContext(np.array([previous_dc]), None, None)
    bits = write_segment(BitWriter(), seg, ctx)
    return bits.tracks[0].dc_bits, bits.tracks[0].ac_bits


def test_costs_are_the_writers_bits():
    rng = np.random.default_rng(4)
    for _ in range(200):
        levels = rng.integers(-40, 41, 16) * (rng.random(16) < 0.3)
        prev = None if rng.random() < 0.5 else int(rng.integers(-300, 300))
        assert _written(levels, prev) == (dc_bits(int(levels[0]), prev), ac_bits(levels[1:]))


@pytest.mark.parametrize("seed", range(6))
def test_ac_trellis_finds_the_least_cost(seed):
    """Four coefficients of 0.6..3.4 steps, the rest zero: every choice of magnitude (0 up
    to the rounded value, signs as the coefficient's) is tried; costs by the writer."""
    rng = np.random.default_rng(seed)
    step, lam = 2.0, float(rng.choice([0.5, 2.0, 8.0]))
    coeffs = np.zeros(15)
    where = np.sort(rng.choice(15, 4, replace=False))
    coeffs[where] = rng.uniform(0.6, 3.4, 4) * step * rng.choice([-1, 1], 4)

    def cost(ac: np.ndarray) -> float:
        return float(np.sum((coeffs - ac * step) ** 2)) + lam * _written(
            np.concatenate([[0], ac]), None)[1]

    best = np.inf
    ranges = [range(int(np.floor(abs(c) / step + 0.5)) + 1) for c in coeffs[where]]
    for mags in itertools.product(*ranges):
        ac = np.zeros(15, dtype=np.int64)
        ac[where] = np.array(mags) * np.sign(coeffs[where]).astype(np.int64)
        best = min(best, cost(ac))
    assert cost(choose_ac(coeffs, step, lam)) == pytest.approx(best)


def test_dc_choice_is_the_least_cost():
    rng = np.random.default_rng(1)
    for _ in range(100):
        step, lam = 6.0, float(rng.choice([1.0, 10.0, 100.0]))
        coeff = float(rng.uniform(-400, 400))
        prev = None if rng.random() < 0.3 else int(rng.integers(-80, 80))

        def cost(v: int, coeff=coeff, prev=prev, step=step, lam=lam) -> float:
            return (coeff - v * step) ** 2 + lam * _written(
                np.array([v] + [0] * 15), prev)[0]

        best = min(cost(v) for v in range(-200, 201))
        assert cost(choose_dc(coeff, step, lam, prev)) == pytest.approx(best)


def test_a_track_keeps_its_error_bound():
    """A blink-like track: with a huge λ the levels would flatten it; the bound (FAPU)
    makes the choice fall back until the decoded values are within it."""
    values = np.array([0, 0, 1, 18, 164, 599, 899, 555, 141, 15, 1, 0, 0, 0, 0, 0], float)
    coeffs = forward(values[None, :])[0]
    free = choose_track(values, coeffs, 6, 1e6, None, np.inf)
    bounded = choose_track(values, coeffs, 6, 1e6, None, 40.0)
    err = np.abs(reconstruct(bounded[None, :], np.array([6]))[0] - values)
    assert err.max() <= 40
    assert np.abs(reconstruct(free[None, :], np.array([6]))[0] - values).max() > 40
