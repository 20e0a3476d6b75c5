"""Global head-motion estimation and compensation (paper Section 3).

:func:`estimate_head_motion` alternates (up to convergence):

1. per-frame rigid fit of the head template to the markers that count as rigid
   (:mod:`mpeg4fa.capture.rigid`, linear or SVD); frames with too few or degenerate
   reference markers are flagged and interpolated;
2. the rotation pivot from eq. 4 given those rotations (:mod:`mpeg4fa.capture.pivot`);
3. the residual translation about the pivot by eq. 3,
   ``T_k = t_k + R_k c - c`` (so that ``p = R_k (q - c) + c + T_k``);
4. optionally (our additions, off in the paper's setting): a zero-phase Savitzky–Golay
   filter of the rotation (axis-angle) and of ``T_k`` over time, and the quasi-rigid
   refinement, which re-estimates the head template as the mean compensated shape and
   weights every marker by how rigid it proved (spread of its compensated position), so
   that markers such as the nose bridge help and lips never do.

:func:`compensate` applies the inverse transforms: compensated positions are in the
coordinates of the reference frame's head pose.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import uniform_filter1d

from mpeg4fa.capture.c3d_io import C3DData
from mpeg4fa.capture.pivot import PaperWeights, PivotResult, PivotWeights, estimate_pivot
from mpeg4fa.capture.rigid import (
    BASES,
    FITTERS,
    fit_linear,
    fit_svd,
    interpolate_motion,
    rotation_angle,
    rotation_matrices,
    rotation_vectors,
)
from mpeg4fa.errors import CaptureError, ParameterError

__all__ = ["MAX_COORD", "SPREAD_FLOOR", "CompensationOptions", "HeadMotion", "compensate",
           "compensate_capture", "estimate_head_motion", "rigidity"]

#: Smallest marker spread (mm) the quasi-rigid weighting distinguishes (noise-free data).
SPREAD_FLOOR = 0.01

#: Largest coordinate magnitude a capture can hold (the file's units: a kilometre in mm). A
#: value beyond it is damage, not motion (our choice), and its square would swamp eq. 4.
MAX_COORD = 1e6


@dataclass
class CompensationOptions:
    """How :func:`estimate_head_motion` works. The defaults are the best measured setting
    (``docs/benchmarks.md``, section ``capture``); the paper's is ``method="linear",
    smooth=0, quasi_rigid=False, pivot_weights=PaperWeights()``.

    ``basis`` is the linear method's (:data:`mpeg4fa.capture.rigid.BASES`);
    ``smooth`` is the Savitzky–Golay window in seconds (0: per-frame motion, the paper);
    ``quasi_rigid`` enables the template/weight refinement; markers whose spread exceeds
    ``rigidity_cut`` times the reference markers' spread get weight 0. ``pivot_weights``
    selects the eq. 4 variant (:class:`PaperWeights`: the paper's; :class:`PivotWeights`:
    ours); ``offset_window`` (s) is the moving average that makes the per-frame translation
    offsets the pivot step removes (§3.3; 0: none, the pivot then minimises the raw motion).
    The outer alternation stops when, from one iteration to the next, the pivot moves less
    than ``tol_mm``, no frame's rotation changes by more than ``tol_deg`` (0.005°: under
    0.01 mm at a marker 100 mm from the axis) and no quasi-rigid weight by more than
    ``tol_weight`` (our choices: far below the 0.1 mm noise of a marker).
    ``optimizer`` is the pivot search (:data:`mpeg4fa.capture.pivot.OPTIMIZERS`).
    ``max_iter`` bounds the outer iterations and ``max_evals`` the evaluations of eq. 4 over
    the whole estimate (each costs frames × reference markers; a clean capture needs a few
    hundred to a few thousand): the estimate then stops, ``converged`` False, not a hang.
    """

    method: str = "svd"
    basis: str = "consecutive"
    ref_frame: int = 0
    smooth: float = 0.3
    smooth_order: int = 3
    quasi_rigid: bool = True
    rigidity_cut: float = 2.0
    pivot_guess: np.ndarray | None = None
    pivot_weights: PaperWeights | PivotWeights = field(default_factory=PivotWeights)
    offset_window: float = 2.0
    optimizer: str = "gn"
    tol_mm: float = 1e-2
    tol_deg: float = 5e-3
    tol_weight: float = 5e-3
    max_iter: int = 30
    max_evals: int = 20000


@dataclass
class HeadMotion:
    """Per-frame head motion relative to the reference frame: ``p_k = R_k p_ref + t_k``
    (mm, capture coordinates), and ``p_k = R_k (p_ref - c) + c + T_k`` about the pivot."""

    rotations: np.ndarray            # (n, 3, 3)
    translations: np.ndarray         # (n, 3) t_k
    pivot: np.ndarray                # (3,) c
    pivot_translations: np.ndarray   # (n, 3) T_k (eq. 3)
    interpolated: np.ndarray         # (n,) bool: frame had no usable reference
    weights: np.ndarray              # (m,) final marker weights (0 = not used)
    template: np.ndarray             # (m, 3) head shape in the reference pose (NaN unknown)
    iterations: int
    converged: bool
    history: list[dict]
    method: str
    ref_frame: int

    def report(self, labels: list[str] | None = None) -> dict:
        """The JSON report of ``mpeg4fa capture compensate``."""
        out = {
            "method": self.method,
            "ref_frame": self.ref_frame,
            "pivot": [float(v) for v in self.pivot],
            "iterations": self.iterations,
            "converged": self.converged,
            "history": self.history,
            "interpolated_frames": [int(k) for k in np.flatnonzero(self.interpolated)],
            "frames": [{"frame": k, "R": np.round(self.rotations[k], 9).tolist(),
                        "t": np.round(self.translations[k], 6).tolist(),
                        "T": np.round(self.pivot_translations[k], 6).tolist(),
                        "interpolated": bool(self.interpolated[k])}
                       for k in range(len(self.rotations))],
        }
        if labels is not None:
            out["weights"] = {lab: float(w) for lab, w in zip(labels, self.weights,
                                                               strict=True)}
        return out


def compensate(points: np.ndarray, motion: HeadMotion) -> np.ndarray:
    """Remove the head motion: ``R_kᵀ (p_k - t_k)`` for every frame (NaN stays NaN)."""
    # row vectors: (p − t) R is Rᵀ (p − t) for every marker
    return (points - motion.translations[:, None, :]) @ motion.rotations


def _smooth(x: np.ndarray, window: int, order: int) -> np.ndarray:
    # imported here: scipy.signal takes seconds to import, and `mpeg4fa --help` imports this
    from scipy.signal import savgol_filter

    if window <= order + 1 or len(x) < window:
        return x
    return savgol_filter(x, window, order, axis=0, mode="interp")


def estimate_head_motion(points: np.ndarray, reference: list[int], rate: float,
                         options: CompensationOptions | None = None,
                         labels: list[str] | None = None) -> HeadMotion:
    """Estimate the head motion of ``points`` ``(n, m, 3)`` (mm, NaN = missing) from the
    reference markers (column indices ``reference``), frame rate ``rate`` Hz; ``labels``
    name the markers in error messages."""
    opt = options or CompensationOptions()
    if opt.method not in FITTERS:
        raise CaptureError(f"method must be one of {', '.join(FITTERS)}, not {opt.method!r}")
    points = np.asarray(points, dtype=np.float64)
    n, m = points.shape[:2]
    if n == 0:
        raise CaptureError("no frames")
    if len(reference) < 3:
        raise CaptureError("at least three reference markers are needed")
    if not 0 <= opt.ref_frame < n:
        raise CaptureError(f"reference frame {opt.ref_frame} outside 0..{n - 1}")
    ref = np.asarray(reference)
    valid = np.isfinite(points).all(axis=2)
    far = valid & (np.abs(points) > MAX_COORD).any(axis=2)
    if far.any():
        k, j = np.argwhere(far)[0]
        raise CaptureError(f"frame {k}, marker {labels[j] if labels else j}: coordinate "
                           f"{np.abs(points[k, j]).max():.3g} lies beyond ±{MAX_COORD:g} "
                           f"(a kilometre in mm): the capture is damaged")
    missing = [labels[j] if labels else str(j) for j in ref if not valid[opt.ref_frame, j]]
    if missing:
        good = np.flatnonzero(valid[:, ref].all(axis=1))
        hint = f" (first complete frame: {good[0]})" if good.size else ""
        raise CaptureError(f"reference frame {opt.ref_frame}: reference marker(s) "
                           f"{', '.join(missing)} missing; choose another reference "
                           f"frame{hint}")
    if opt.basis not in BASES:
        raise CaptureError(f"basis must be one of {', '.join(BASES)}, not {opt.basis!r}")
    fit = (functools.partial(fit_linear, basis=opt.basis) if opt.method == "linear"
           else FITTERS[opt.method])
    weights = np.zeros(m)
    weights[ref] = 1.0
    template = np.where(valid[opt.ref_frame][:, None], points[opt.ref_frame], np.nan)
    origin = (np.asarray(opt.pivot_guess, dtype=np.float64) if opt.pivot_guess is not None
              else template[ref].mean(axis=0))
    if not opt.smooth >= 0:
        raise ParameterError(f"smoothing window {opt.smooth:g} s: must be >= 0 (0 = per frame)")
    window = int(round(opt.smooth * rate)) | 1 if opt.smooth > 0 else 0
    if window and not opt.smooth_order + 1 < window <= n:
        # savgol_filter needs more samples than its order; a window beyond the capture
        # would leave the motion unsmoothed without saying so.
        raise CaptureError(f"smoothing window {opt.smooth:g} s is {window} frames at "
                           f"{rate:g} Hz: it must span {opt.smooth_order + 2}..{n} frames")

    seen_sets: list[frozenset[int]] = []     # quasi-rigid marker sets, iteration by iteration
    members: np.ndarray | None = None        # the frozen set, once a set has come back
    pivot = origin.copy()
    evals = 0           # of eq. 4 over all iterations: bounded by opt.max_evals
    r_prev = None
    history: list[dict] = []
    converged = False
    it = 0
    for it in range(1, opt.max_iter + 1):
        used = np.flatnonzero(weights > 0)
        r, t, ok = fit(template[used], points[:, used], weights[used])
        if not ok.any():
            raise CaptureError("no frame has three usable, non-collinear reference markers")
        r, t = interpolate_motion(r, t, ok)
        # eq. 4 over the reference markers (the paper's rigid triangle)
        w_frames = np.where(valid[:, ref], weights[ref], 0.0)
        w_frames[~ok] = 0.0
        res, inner, used_evals, settled = _pivot_alternation(
            template[ref], points[:, ref], r, t, w_frames, origin, pivot, opt,
            int(round(opt.offset_window * rate)), opt.max_evals - evals)
        evals += used_evals
        # out of budget, or the pivot alternation stalled: the estimate stops, not converged
        out_of_budget = evals >= opt.max_evals or not settled
        step_mm = float(np.linalg.norm(res.pivot - pivot))
        pivot = res.pivot
        big_t = t + np.einsum("nij,j->ni", r, pivot) - pivot          # eq. 3
        if window:
            r = rotation_matrices(_smooth(rotation_vectors(r), window, opt.smooth_order))
            big_t = _smooth(big_t, window, opt.smooth_order)
        t = pivot + big_t - np.einsum("nij,j->ni", r, pivot)
        step_deg = (float(np.degrees(rotation_angle(
            np.einsum("nij,nkj->nik", r, r_prev)).max())) if r_prev is not None else np.inf)
        w_step = 0.0
        if opt.quasi_rigid:
            comp = (points - t[:, None, :]) @ r            # Rᵀ (p − t), row vectors
            comp[~ok] = np.nan
            shape, new_w = _rigidity_weights(comp, ref, opt.rigidity_cut, members)
            used_set = frozenset(np.flatnonzero(new_w > 0).tolist())
            if members is None and used_set in seen_sets[:-1]:
                # the set has come back: the markers on the cut flip in and out with each
                # other's weight (one lip marker at 1.97 / 2.01 × the reference spread on
                # seed 37 at 0.5 mm noise: 30 iterations, never converged). Freeze it to the
                # markers the whole cycle agreed on; from now on their weights follow their
                # spreads without the cut, a continuous map that settles.
                cycle = seen_sets[seen_sets.index(used_set):]
                members = np.zeros(m, dtype=bool)
                members[sorted(frozenset.intersection(*cycle))] = True
                shape, new_w = _rigidity_weights(comp, ref, opt.rigidity_cut, members)
            seen_sets.append(used_set)
            # keep the template's pose (the mean shape is only defined up to a rigid motion;
            # without this the smoothed fits let it drift a little every iteration)
            both = np.flatnonzero((new_w > 0) & np.isfinite(template).all(axis=1))
            r_fix, t_fix, _ = fit_svd(shape[both], template[None, both], new_w[both])
            template = shape @ r_fix[0].T + t_fix[0]
            w_step = float(np.abs(new_w - weights).max())
            weights = new_w
        history.append({"iteration": it, "pivot": [float(v) for v in pivot],
                        "pivot_cost": res.cost, "pivot_step_mm": step_mm,
                        "rotation_step_deg": None if r_prev is None else step_deg,
                        "descent_iterations": res.iterations,
                        "pivot_alternations": inner, "pivot_evaluations": used_evals,
                        "pivot_settled": settled, "weight_step": w_step,
                        "markers_used": int((weights > 0).sum())})
        r_prev = r
        if out_of_budget:
            break
        if it > 1 and step_mm < opt.tol_mm and step_deg < opt.tol_deg and \
                w_step < opt.tol_weight:
            converged = True
            break

    # express everything relative to the reference frame's (estimated) pose
    r0, t0 = r[opt.ref_frame], t[opt.ref_frame]
    rot = np.einsum("nij,kj->nik", r, r0)
    trans = t - np.einsum("nij,j->ni", rot, t0)
    template = template @ r0.T + t0
    big_t = trans + np.einsum("nij,j->ni", rot, pivot) - pivot
    return HeadMotion(rot, trans, pivot, big_t, ~ok, weights, template, it, converged,
                      history, opt.method, opt.ref_frame)


def _pivot_alternation(q: np.ndarray, p: np.ndarray, r: np.ndarray, t: np.ndarray,
                       w: np.ndarray, origin: np.ndarray, start: np.ndarray,
                       opt: CompensationOptions, window: int, budget: int, max_iter: int = 200,
                       patience: int = 8) -> tuple[PivotResult, int, int, bool]:
    """§3.3's alternation for the pivot: the translation about the current pivot (eq. 3),
    ``T_k = t_k + (R_k − I) c``, its moving average over ``window`` frames as each frame's
    translation offset, eq. 4 on the rigid points with those offsets removed, until the pivot
    moves less than ``opt.tol_mm`` or 1 % of its first move, whichever is larger. A free
    per-frame fit lets ``T_k`` absorb any pivot, so only the slow part is removed (our
    choice: the head's translation — posture, trunk sway — is slower than its rotation);
    the fixed point is the pivot about which what is left of the translation is smallest.

    The plain alternation ``c ← F(c)`` contracts by ``1 − (fast part of the rotation)``
    per round: 0.7–0.9 on the synthetic captures, 0.975 on Facial-Sing.c3d (the singer's
    head turns mostly slowly), i.e. 40–300 rounds. It is accelerated by Anderson mixing
    (depth 3: on a map that is nearly affine in 3-D, the secant solve of its last four
    rounds), safeguarded: a round whose move ``|F(c) − c|`` is not smaller than the best
    round's so far is discarded, and the iteration continues plainly from the best round's
    image. Where the searches' answers themselves scatter by more than the tolerance (the
    paper's L1 cost on Facial-Sing.c3d: 0.1–0.3 mm from nearby starts), no round beats the
    best one for ``patience`` rounds and the rounds go nowhere: the alternation has stalled
    and stops there.

    Returns the best round's pivot search, the number of rounds (at most ``max_iter``), the
    evaluations of eq. 4 used (it stops once ``budget`` is spent) and whether it converged
    (False when stalled, out of rounds or out of budget)."""
    pivot = np.asarray(start, dtype=np.float64)
    xs: list[np.ndarray] = []     # iterates c_i and their images F(c_i) = the pivot search's
    fs: list[np.ndarray] = []
    best: tuple[float, np.ndarray, PivotResult] | None = None   # (|F(c) − c|, c, F(c))
    best_moved = np.inf
    since_best = 0
    images: list[np.ndarray] = []
    moves: list[float] = []
    evals = 0
    res = None
    moved = np.inf
    for it in range(1, max_iter + 1):
        # inexact fixed-point iteration: each search stops once its steps are a little
        # shorter than the pivot's last move (never less than 1e-6 mm); its gradient test
        # stays strict (on a flat L1 cost a loose one stops at once wherever it starts)
        tol = max(1e-6, 1e-3 * moved) if np.isfinite(moved) else 1e-6
        if window > 1:
            big_t = t + np.einsum("nij,j->ni", r, pivot) - pivot            # eq. 3
            offsets = uniform_filter1d(big_t, min(window, len(t)), axis=0, mode="nearest")
        else:
            offsets = np.zeros_like(t)
        res = estimate_pivot(q, p - offsets[:, None, :], r, w, origin, start=pivot,
                             weights=opt.pivot_weights, optimizer=opt.optimizer,
                             tol=tol, max_evals=max(1, budget - evals))
        evals += res.evaluations
        moved = float(np.linalg.norm(res.pivot - pivot))
        if it == 1:
            # inexact alternation: the motion it is given changes in the next outer iteration,
            # so it need not settle far below the distance it starts from (1 % of its first
            # move); the outer loop converges only once that first move is below tol_mm too
            stop = max(opt.tol_mm, 1e-2 * moved)
        if window <= 1 or moved < stop:
            return res, it, evals, True
        if moved < best_moved:
            best_moved, since_best, top = moved, 0, res
        else:
            since_best += 1
        # stalled: no better round for `patience` rounds, and the accepted rounds go nowhere
        # (their images move less in all than two of their steps; a slow crawl towards a
        # distant fixed point, 0.2 mm a round in one direction, is not a stall)
        stalled = since_best >= patience and len(images) >= patience and float(
            np.linalg.norm(images[-1] - images[-patience])) < 2.0 * float(
                np.mean(moves[-patience:]))
        if evals >= budget or stalled:
            return top, it, evals, False
        if best is not None and moved >= best[0]:
            # the accelerated point did no better than the best round: drop it and go on
            # plainly from the best round's image
            xs, fs = [best[1]], [best[2].pivot]
            pivot = best[2].pivot
            best = None
            continue
        best = (moved, pivot, res)
        images.append(res.pivot)
        moves.append(moved)
        xs = [*xs[-3:], pivot]
        fs = [*fs[-3:], res.pivot]
        pivot = _anderson(xs, fs)
    return top, max_iter, evals, False


def _anderson(xs: list[np.ndarray], fs: list[np.ndarray]) -> np.ndarray:
    """The next iterate of Anderson acceleration (type II) of ``c = F(c)`` from the last
    iterates ``xs`` and their images ``fs``: ``F(c_k) − ΔF γ`` with ``γ`` the least-squares
    combination of the residual differences that cancels the residual ``F(c_k) − c_k``
    (the plain ``F(c_k)`` if that is not finite). No bound on the extrapolation: at a
    contraction of 0.975 the fixed point lies 40 residuals beyond ``F(c_k)``; a bad
    extrapolation is caught by the caller's safeguard and the search ball."""
    f = np.asarray(fs)
    g = f - np.asarray(xs)
    if len(xs) < 2:
        return f[-1]
    dg = np.diff(g, axis=0).T          # (3, depth)
    df = np.diff(f, axis=0).T
    gamma = np.linalg.lstsq(dg, g[-1], rcond=None)[0]
    out = f[-1] - df @ gamma
    return out if np.isfinite(out).all() else f[-1]


def _rigidity_weights(comp: np.ndarray, ref: np.ndarray, cut: float,
                      members: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Head template (mean compensated shape) and rigidity weights in [0, 1]: markers
    spreading beyond ``cut`` × the reference markers' median spread get 0, or, once the set
    is frozen, every marker outside ``members`` (bool mask) and none inside."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # markers never seen: NaN, weight 0
        template = np.nanmean(comp, axis=0)
        spread = np.sqrt(np.nanmean(((comp - template) ** 2).sum(axis=2), axis=0) / 3.0)
    spread_ref = max(float(np.median(spread[ref])), SPREAD_FLOOR)
    spread = np.where(np.isfinite(spread), spread, np.inf)
    w = (spread_ref / np.maximum(spread, spread_ref)) ** 2
    if members is None:
        w[spread > cut * spread_ref] = 0.0
    else:
        w[~members] = 0.0
    w[ref] = np.maximum(w[ref], 1e-3)
    w[~np.isfinite(template).all(axis=1)] = 0.0
    return template, w


def compensate_capture(data: C3DData, reference: list[str],
                       options: CompensationOptions | None = None
                       ) -> tuple[C3DData, HeadMotion]:
    """Estimate and remove the head motion of a C3D recording; ``reference`` are marker
    labels. Returns the compensated recording (same labels, rate, validity) and the motion."""
    try:
        ref = [data.index(lab) for lab in reference]
    except KeyError as exc:
        raise CaptureError(str(exc.args[0])) from None
    motion = estimate_head_motion(data.points, ref, data.rate, options, data.labels)
    out = C3DData(compensate(data.points, motion), list(data.labels), data.rate, data.units,
                  data.residuals.copy(), data.cameras.copy(), data.first_frame,
                  processor="intel", storage="float", scale=-1.0)
    return out, motion


def rigidity(points: np.ndarray, columns: list[int]) -> dict:
    """Spread of the pairwise distances of the markers ``columns`` over time (mm): the
    standard deviation of every pair's distance, and their mean and maximum."""
    p = points[:, columns]
    i, j = np.triu_indices(len(columns), 1)
    d = np.linalg.norm(p[:, i] - p[:, j], axis=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sd = np.nanstd(d, axis=0)
    return {"pair_std_mm": [float(v) for v in sd], "mean_std_mm": float(np.nanmean(sd)),
            "max_std_mm": float(np.nanmax(sd))}
