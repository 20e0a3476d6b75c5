"""The rotation pivot of the head: the paper's eq. 4 as written (:class:`PaperWeights`,
selectable) and ours (:class:`PivotWeights`, the default: it measures better, see
``docs/capture.md`` and ``docs/benchmarks.md``).

Paper (eq. 4), for a candidate pivot ``O`` and rigid points ``P_1 … P_m`` (taken cyclically)::

    E(O) = w1 · l · mean_ij |θ_j⁰ − θ_jⁱ| + w2 · mean_ij |l_j⁰ − l_jⁱ| + w3 · |O − o| / C

``θ_jⁱ`` is the angle between ``OP_j`` and ``OP_{j+1}`` in frame ``i``, ``l_jⁱ = |OP_j|``,
frame 0 the reference frame; ``l`` is a constant length (the paper's second data-dependent
parameter; default: the mean ``|oP_j|`` of the reference frame) that turns the angle change
into an arc length in mm. Our readings: means instead of sums (so that ``C`` does not
depend on the recording's length), ``o`` the pivot guess (the paper's origin), and every
``|x|`` differentiated as ``sqrt(x² + ε²)`` (ε = 1e-3 mm, or 1e-3 mm / l for angles).

Ours: a reference marker with head-frame position ``q_i`` (the reference frame's pose)
appears in frame ``k`` at ``p_ki = R_k (q_i - c) + c + T_k``: a rotation about the pivot
``c`` plus a small translation ``T_k``. Given the per-frame rotations, the pivot minimises

    E(c) = 1/S Σ_k Σ_i w_ki [ w1 · l_i² · θ_ki² + w2 · (|p_ki - c| - l_i)² ] + w3 · C · |c - o|²

with ``l_i = |q_i - c|`` (edge length from the pivot), ``θ_ki`` the angle between the edge
``p_ki - c`` seen in frame ``k`` and the rotated reference edge ``R_k (q_i - c)`` (angle
variation, weighted by ``l`` so that it is an arc length in mm), ``|p_ki - c| - l_i`` the
edge-length variation, ``o`` the origin of the pull (the pivot guess) and ``S = Σ w``.
Both data terms vanish at the true pivot when ``T_k = 0``; the pull only decides the
direction the data leave free (rotation about a single axis).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import CaptureError

__all__ = ["COSTS", "MAX_MOVE_MM", "MIN_MOVE_MM", "OPTIMIZERS", "SEARCH_RADIUS_MM", "PaperWeights",
           "PivotResult",
           "PivotWeights", "estimate_pivot", "pivot_cost"]


@dataclass(frozen=True)
class PivotWeights:
    """Weights of eq. 4: ``w1`` angle term, ``w2`` edge-length term, ``w3`` pull; ``C``
    scales the pull (1/mm²·mm² = dimensionless per mm² of offset)."""

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0
    C: float = 1e-6


@dataclass(frozen=True)
class PaperWeights:
    """Weights of the paper's eq. 4: ``w1`` angle term, ``w2`` edge-length term, ``w3``
    pull ``|O − o| / C`` (``C`` dimensionless: the pull costs ``w3/C`` mm per mm of
    offset); ``l`` the angle term's length in mm (None: the mean reference edge from the
    pivot guess); ``eps`` (mm) smooths ``|·|`` for the gradient."""

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0
    C: float = 1000.0
    l: float | None = None
    eps: float = 1e-3


#: The eq. 4 variants by name (``--pivot-cost``).
COSTS = {"paper": PaperWeights, "ours": PivotWeights}


@dataclass
class PivotResult:
    pivot: np.ndarray          # (3,) mm, capture coordinates
    cost: float                # E at the pivot, mm²
    iterations: int
    converged: bool
    evaluations: int = 0       # of eq. 4 (cost and gradient)


Objective = Callable[[np.ndarray], tuple[float, np.ndarray, np.ndarray]]


def _objective(q: np.ndarray, p: np.ndarray, r: np.ndarray | None, w: np.ndarray,
               origin: np.ndarray, weights: PivotWeights | PaperWeights) -> Objective:
    """``c ↦ (E(c), ∇E(c), H(c))`` of the chosen eq. 4 variant (contiguous float64 inputs):
    ``H`` is the positive semi-definite curvature model of the Newton-type search (Gauss–Newton
    for our squared terms, the IRLS majoriser for the paper's absolute values)."""
    from mpeg4fa.capture._pivot_kernels import _cost_grad, _paper

    if isinstance(weights, PaperWeights):
        length = weights.l
        if length is None:      # mean reference edge from the guess: fixed during the search
            length = float(np.linalg.norm(q - origin, axis=1).mean())
        w1l = weights.w1 * length
        pull = weights.w3 / weights.C
        eps = weights.eps

        def f(c: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
            return _paper(c, q, p, w, w1l, weights.w2, pull, eps / length, eps, origin)
        return f
    if r is None:
        raise CaptureError("our eq. 4 variant needs the per-frame rotations")
    r = np.ascontiguousarray(r, dtype=np.float64)
    pull = weights.w3 * weights.C

    def g(c: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        return _cost_grad(c, q, p, r, w, weights.w1, weights.w2, pull, origin)
    return g


def pivot_cost(c: np.ndarray, q: np.ndarray, p: np.ndarray, r: np.ndarray | None,
               w: np.ndarray, origin: np.ndarray,
               weights: PivotWeights | PaperWeights = PivotWeights()
               ) -> tuple[float, np.ndarray]:
    """Eq. 4 and its gradient at ``c``: ``q`` ``(m, 3)`` reference-pose markers, ``p``
    ``(n, m, 3)`` observed (NaN allowed where ``w`` is 0), ``r`` ``(n, 3, 3)`` (only our
    variant uses it), ``w`` ``(n, m)``."""
    f = _objective(np.ascontiguousarray(q, dtype=np.float64),
                   np.nan_to_num(np.ascontiguousarray(p, dtype=np.float64)), r,
                   np.ascontiguousarray(w, dtype=np.float64),
                   np.asarray(origin, dtype=np.float64), weights)
    cost, grad, _ = f(np.asarray(c, dtype=np.float64))
    return float(cost), grad


#: Longest trial move of the pivot in one descent step (mm, our choice): a head is ~250 mm,
#: so a Barzilai–Borwein step beyond this is a flat direction, not the way to the minimum.
MAX_MOVE_MM = 100.0
#: A trial move shorter than this (mm) is no move: backtracking stops, the pivot is stationary.
MIN_MOVE_MM = 1e-9
#: Radius of the neighbourhood of the origin the pivot is searched in (mm, our choice: §3.2
#: "we only search the neighbor of the origin … instead of searching in the whole
#: three-dimension space"). A head is ~250 mm tall; the neck joint lies within 200 mm of any
#: head marker (181 mm from the forehead triangle of the synthetic face). Where the data
#: leave a direction free and the pull is weak (the paper's L1 cost on Facial-Sing.c3d), the
#: unbounded search walks hundreds of mm away; bounded, it stops on the sphere.
SEARCH_RADIUS_MM = 250.0


#: The searches of :func:`estimate_pivot` (``--optimizer``).
OPTIMIZERS = ("gn", "gd", "scipy")


def estimate_pivot(q: np.ndarray, p: np.ndarray, r: np.ndarray | None, w: np.ndarray,
                   origin: np.ndarray, start: np.ndarray | None = None,
                   weights: PivotWeights | PaperWeights = PivotWeights(), *,
                   optimizer: str = "gn", tol: float = 1e-6, gtol: float = 1e-6,
                   max_iter: int = 500, max_evals: int = 2000,
                   radius: float = SEARCH_RADIUS_MM) -> PivotResult:
    """Minimise eq. 4 from ``start`` (default ``origin``) over the ball of ``radius`` mm
    about ``origin`` (:data:`SEARCH_RADIUS_MM`; ``inf``: all of space).

    ``optimizer="gn"`` (the default): projected Newton-type descent, each step ``−H⁻¹∇E``
    with ``H`` the Gauss–Newton matrix of our squared terms or, for the paper's absolute
    values, the curvature of the quadratic that majorises each smoothed ``|d|`` at the
    current point (iteratively reweighted least squares: on an L1 cost's flat valley a
    gradient step has no scale, this one has the scale of the data), the model scaled by the
    curvature the last step measured (secant ratio; the IRLS model overstates it near the
    kinks), tried at full length first; ``"gd"``: projected gradient descent with
    Barzilai–Borwein steps. Both cap each trial move at :data:`MAX_MOVE_MM`, project it onto
    the ball and backtrack (Armijo), stopping when a step moves the pivot by less than
    ``tol`` mm and the projected gradient ``c − P(c − ∇E)`` is below ``gtol`` × max(1, E) (a
    small step alone is no proof of convergence along the flat directions of eq. 4; the
    gradient of a large cost cannot get below its rounding), or when no trial move longer
    than :data:`MIN_MOVE_MM` descends; at most ``max_iter`` steps and ``max_evals``
    evaluations of eq. 4 (each costs frames × markers), so damaged data cannot make it run
    long; ``"scipy"``: ``scipy.optimize.minimize`` (L-BFGS-B, the ball as a box of the same
    half-width) with the same cost and gradient. A cost that is not finite at the start is a
    :class:`CaptureError`.
    """
    if optimizer not in OPTIMIZERS:
        raise CaptureError(f"optimizer must be one of {', '.join(OPTIMIZERS)}, "
                           f"not {optimizer!r}")
    origin = np.asarray(origin, dtype=np.float64)
    f = _objective(np.ascontiguousarray(q, dtype=np.float64),
                   np.nan_to_num(np.ascontiguousarray(p, dtype=np.float64)), r,
                   np.ascontiguousarray(w, dtype=np.float64), origin, weights)
    c = np.array(origin if start is None else start, dtype=np.float64)

    def project(x: np.ndarray) -> np.ndarray:
        d = x - origin
        dn = float(np.sqrt(d @ d))
        return x if dn <= radius else origin + d * (radius / dn)

    c = project(c)
    if optimizer == "scipy":
        from scipy.optimize import minimize

        bounds = None if not np.isfinite(radius) else [(o - radius, o + radius) for o in origin]
        res = minimize(lambda x: f(x)[:2], c, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": max_iter, "maxfun": max_evals, "ftol": 1e-15,
                                "gtol": 1e-12})
        return PivotResult(np.asarray(res.x), float(res.fun), int(res.nit), bool(res.success),
                           int(res.nfev))
    cost, g, h = f(c)
    evals = 1
    if not (np.isfinite(cost) and np.isfinite(g).all()):
        raise CaptureError(f"eq. 4 is not finite at the pivot "
                           f"{', '.join(f'{v:.1f}' for v in c)} mm: damaged marker data")
    step = 1.0
    b = h       # the "gn" search's curvature: the model, rescaled along each step
    for it in range(1, max_iter + 1):
        gn = float(np.sqrt(g @ g))
        if gn == 0.0:
            return PivotResult(c, float(cost), it - 1, True, evals)
        direction = _newton_direction(g, b) if optimizer == "gn" else None
        if direction is None:       # gradient step of Barzilai–Borwein length
            direction, step = -g, min(step, MAX_MOVE_MM / gn)
        else:
            step = min(1.0, MAX_MOVE_MM / float(np.sqrt(direction @ direction)))
        size = float(np.sqrt(direction @ direction))
        while True:   # Armijo backtracking (NaN/inf trials fail the test)
            c_new = project(c + step * direction)
            cost_new, g_new, h_new = f(c_new)
            evals += 1
            if cost_new <= cost + 1e-4 * float(g @ (c_new - c)) and np.isfinite(g_new).all():
                break
            step *= 0.5
            if step * size < MIN_MOVE_MM:    # no descent left at this precision: stationary
                return PivotResult(c, float(cost), it, True, evals)
            if evals >= max_evals:
                return PivotResult(c, float(cost), it, False, evals)
        dc, dg = c_new - c, g_new - g
        moved = float(np.sqrt(dc @ dc))
        c, cost, g = c_new, cost_new, g_new
        curv = float(dc @ dg)
        model = float(dc @ h @ dc)
        # the model at the new point, scaled by the curvature measured along the step
        # (secant): the IRLS model overstates the curvature of an L1 sum near its kinks
        scale = min(max(curv / model, 1e-3), 1e3) if curv > 0 and model > 0 else 1.0
        b, h = h_new * scale, h_new
        pg = c - project(c - g)       # the gradient, less what points out of the ball
        if moved < tol and float(np.sqrt(pg @ pg)) < gtol * max(1.0, cost):
            return PivotResult(c, float(cost), it, True, evals)
        if evals >= max_evals:
            break
        step = float(dc @ dc) / curv if curv > 0 else step * 2.0
    return PivotResult(c, float(cost), it, False, evals)


def _newton_direction(g: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """``−H⁻¹ g``, or None where ``H`` gives no descent direction (singular, not finite)."""
    try:
        d = -np.linalg.solve(h, g)
    except np.linalg.LinAlgError:
        return None
    return d if np.isfinite(d).all() and float(g @ d) < 0.0 else None
