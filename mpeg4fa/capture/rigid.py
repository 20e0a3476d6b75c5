"""Rigid motion of the head per frame: the paper's linear method (eq. 1–2) and the
least-squares SVD method (Kabsch/Umeyama without scale).

Both take a reference configuration ``ref`` ``(m, 3)`` (marker positions in the reference
frame, mm) and the current positions ``cur`` ``(n, m, 3)`` (NaN = missing) with per-marker
weights, and return for every frame the rotation ``R`` ``(n, 3, 3)`` and translation ``t``
``(n, 3)`` with ``cur ≈ R @ ref + t``, plus ``ok`` ``(n,)``: False where the frame had fewer
than three usable markers or a degenerate (collinear) configuration. ``R``/``t`` of frames
that are not ok are identity/zero; :func:`interpolate_motion` fills them from neighbours.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mpeg4fa.errors import CaptureError

__all__ = ["BASES", "DEGENERATE_RATIO", "FITTERS", "fit_linear", "fit_svd", "interpolate_motion",
           "nearest_rotation", "rotation_angle", "rotation_matrices", "rotation_vectors"]

#: Frames whose configuration is flatter than this (ratio of the smallest to the largest
#: eigenvalue of the normal matrix, or of singular values for SVD) are degenerate.
DEGENERATE_RATIO = 1e-8


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation closest to each 3×3 matrix in Frobenius norm (polar decomposition by SVD:
    ``U diag(1, 1, det(U Vᵀ)) Vᵀ``)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=np.float64))
    d = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u[..., :, 2] *= d[..., None]
    return u @ vt


def _weights(cur: np.ndarray, weights: np.ndarray | float) -> np.ndarray:
    """Per-frame weights ``(n, m)``: the given weights, zero where a marker is missing."""
    n, m = cur.shape[:2]
    w = np.broadcast_to(np.asarray(weights, dtype=np.float64), (n, m)).copy()
    w[~np.isfinite(cur).all(axis=2)] = 0.0
    w[w < 0] = 0.0
    return w


def _translation(ref: np.ndarray, cur: np.ndarray, w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Eq. 2 by substitution: the weighted mean of ``cur - R ref`` over the markers."""
    cur0 = np.nan_to_num(cur)
    resid = cur0 - ref @ np.transpose(r, (0, 2, 1))       # R ref for every frame
    total = w.sum(axis=1)
    return (w[:, :, None] * resid).sum(axis=1) / np.where(total > 0, total, 1.0)[:, None]


def _unit(d: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 1e-12)


def _anchor_basis(ref: np.ndarray, cur: np.ndarray, w: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors from the heaviest valid marker to every other, and their cross products
    with the one to the second heaviest (ours)."""
    n, m = cur.shape[:2]
    rows = np.arange(n)
    anchor = np.argmax(w, axis=1)
    ua = _unit(np.broadcast_to(ref, (n, m, 3)) - ref[anchor][:, None, :])
    ub = _unit(cur - cur[rows, anchor][:, None, :])
    wu = w.copy()
    wu[rows, anchor] = 0.0
    second = np.argmax(wu, axis=1)
    ca = np.cross(ua, ua[rows, second][:, None, :])
    cb = np.cross(ub, ub[rows, second][:, None, :])
    wc = np.sqrt(wu * wu[rows, second][:, None])
    wc[rows, second] = 0.0
    return (np.concatenate([ua, ca], axis=1), np.concatenate([ub, cb], axis=1),
            np.concatenate([wu, wc], axis=1))


def _consecutive_basis(ref: np.ndarray, cur: np.ndarray, w: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's eq. 2 vectors ``m̂_i = unit(p_{i+1} − p_i)`` of consecutive markers and
    the pseudo-correspondences ``m̂_i × m̂_{i+1}``."""
    n = cur.shape[0]
    ua = _unit(ref[1:] - ref[:-1])          # the reference's: once, not per frame
    ub = _unit(cur[:, 1:] - cur[:, :-1])
    wu = np.sqrt(w[:, 1:] * w[:, :-1])
    ca = np.cross(ua[:-1], ua[1:])
    cb = np.cross(ub[:, :-1], ub[:, 1:])
    wc = np.sqrt(wu[:, :-1] * wu[:, 1:])
    return (np.broadcast_to(np.concatenate([ua, ca]), (n, 2 * len(ua) - 1, 3)),
            np.concatenate([ub, cb], axis=1), np.concatenate([wu, wc], axis=1))


#: Bases of the linear method: the paper's consecutive differences, or ours from an anchor.
BASES = {"consecutive": _consecutive_basis, "anchor": _anchor_basis}


def fit_linear(ref: np.ndarray, cur: np.ndarray, weights: np.ndarray | float = 1.0,
               basis: str = "consecutive") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's translation-invariant linear method (eq. 1–2).

    ``basis="consecutive"`` (the paper): ``m̂_i = unit(p_{i+1} − p_i)`` for consecutive
    markers in both frames, and the pseudo-correspondence ``m̂_i × m̂_{i+1}``
    (``R(a × b) = Ra × Rb``); for three markers exactly ``m̂_1, m̂_2, m̂_3 = m̂_1 × m̂_2``.
    ``basis="anchor"`` (ours): unit vectors from the heaviest valid marker of the frame to
    every other, crossed with the one to the second heaviest. ``R`` solves
    ``R Σ w m̂ m̂ᵀ = Σ w m̂' m̂ᵀ`` (for three markers the 3×3 system of eq. 1), is
    re-orthonormalised to the nearest rotation (:func:`nearest_rotation`), and ``t``
    follows by substitution (eq. 2).
    """
    ref = np.asarray(ref, dtype=np.float64)
    cur = np.asarray(cur, dtype=np.float64)
    n = cur.shape[0]
    w = _weights(cur, weights)
    a, b, wa = BASES[basis](ref, np.nan_to_num(cur), w)
    wa = wa[:, :, None]
    g = np.matmul(np.transpose(wa * a, (0, 2, 1)), a)      # Σ w a aᵀ
    h = np.matmul(np.transpose(wa * b, (0, 2, 1)), a)      # Σ w b aᵀ
    eig = np.linalg.eigvalsh(g)
    ok = ((w > 0).sum(axis=1) >= 3) & (eig[:, 0] > DEGENERATE_RATIO * np.maximum(eig[:, 2],
                                                                                1e-300))
    r = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    if ok.any():
        # eq. 1: R G = H  ⇔  Gᵀ Rᵀ = Hᵀ (G symmetric)
        sol = np.linalg.solve(g[ok], np.transpose(h[ok], (0, 2, 1)))
        r[ok] = nearest_rotation(np.transpose(sol, (0, 2, 1)))
    t = _translation(ref, cur, w, r)
    t[~ok] = 0.0
    return r, t, ok


def fit_svd(ref: np.ndarray, cur: np.ndarray, weights: np.ndarray | float = 1.0
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted least-squares rigid fit (Kabsch/Umeyama, no scale) of every frame:
    minimises ``Σ w |R ref + t - cur|²``."""
    ref = np.asarray(ref, dtype=np.float64)
    cur = np.asarray(cur, dtype=np.float64)
    n, m = cur.shape[:2]
    w = _weights(cur, weights)
    total = w.sum(axis=1)
    safe = np.where(total > 0, total, 1.0)
    cur0 = np.nan_to_num(cur)
    ref_c = (w @ ref) / safe[:, None]
    cur_c = np.einsum("nm,nmi->ni", w, cur0) / safe[:, None]
    a = ref[None] - ref_c[:, None]
    b = cur0 - cur_c[:, None]
    h = np.matmul(np.transpose(w[:, :, None] * b, (0, 2, 1)), a)      # Σ w b aᵀ
    u, s, vt = np.linalg.svd(h)
    ok = ((w > 0).sum(axis=1) >= 3) & (s[:, 1] > DEGENERATE_RATIO * np.maximum(s[:, 0], 1e-300))
    d = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    u[:, :, 2] *= d[:, None]
    r = u @ vt
    r[~ok] = np.eye(3)
    t = cur_c - np.einsum("nij,nj->ni", r, ref_c)
    t[~ok] = 0.0
    return r, t, ok


FITTERS = {"linear": fit_linear, "svd": fit_svd}


def rotation_vectors(r: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (radians) of ``(n, 3, 3)`` rotations."""
    return Rotation.from_matrix(r).as_rotvec()


def rotation_matrices(v: np.ndarray) -> np.ndarray:
    """Rotations ``(n, 3, 3)`` of axis-angle vectors (radians)."""
    return Rotation.from_rotvec(v).as_matrix()


def rotation_angle(r: np.ndarray) -> np.ndarray:
    """The rotation angle of each ``(…, 3, 3)`` rotation, in radians."""
    c = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def interpolate_motion(r: np.ndarray, t: np.ndarray, ok: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Fill frames where ``ok`` is False by linear interpolation of the axis-angle vector and
    the translation between the nearest good frames (held constant past the ends)."""
    if ok.all():
        return r, t
    good = np.flatnonzero(ok)
    if good.size == 0:
        raise CaptureError("no frame has a usable reference configuration")
    frames = np.arange(len(ok))
    v = rotation_vectors(r[good])
    # head rotations relative to the reference pose stay well below 180°, where axis-angle
    # vectors are continuous, so component-wise interpolation is smooth
    v_new = np.stack([np.interp(frames, good, v[:, i]) for i in range(3)], axis=1)
    t_new = np.stack([np.interp(frames, good, t[good, i]) for i in range(3)], axis=1)
    r_out = r.copy()
    t_out = t.copy()
    bad = ~ok
    r_out[bad] = rotation_matrices(v_new[bad])
    t_out[bad] = t_new[bad]
    return r_out, t_out
