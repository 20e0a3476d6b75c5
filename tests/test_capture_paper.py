"""The capture stack against the paper (Sections 3.1–3.3): eq. 4 as written, why the pivot
cannot change a free rigid fit, the §3.3 alternation, and the default command's accuracy on
synthetic captures it was not tuned on (the defaults were chosen on seeds 11 and 5)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mpeg4fa.capture.c3d_io import C3DData, read_c3d, write_c3d
from mpeg4fa.capture.compensate import CompensationOptions, compensate, estimate_head_motion
from mpeg4fa.capture.pivot import PaperWeights, estimate_pivot, pivot_cost
from mpeg4fa.capture.synthetic import generate, residual_error
from mpeg4fa.cli import main

Q = np.array([[-50.0, 75, 55], [50, 75, 55], [0, 95, 70]])
C_TRUE = np.array([3.0, -75.0, -30.0])


def _rotations(n=600):
    t = np.arange(n) / 60.0
    rv = np.stack([0.15 * np.sin(1.3 * t), 0.2 * np.sin(0.7 * t + 1),
                   0.08 * np.sin(2.1 * t + 2)], axis=1)
    return Rotation.from_rotvec(rv).as_matrix()


def test_paper_cost_gradient_matches_finite_differences():
    r = _rotations(200)
    p = np.einsum("nij,mj->nmi", r, Q - C_TRUE) + C_TRUE
    p += np.random.default_rng(0).normal(0, 0.3, p.shape)
    w = np.ones((200, 3))
    wts = PaperWeights(1.0, 0.5, 1.0, 100.0, eps=0.5)
    c = np.array([10.0, -50.0, 0.0])
    origin = Q.mean(axis=0)
    _, g = pivot_cost(c, Q, p, None, w, origin, wts)
    h = 1e-5
    num = [(pivot_cost(c + h * e, Q, p, None, w, origin, wts)[0]
            - pivot_cost(c - h * e, Q, p, None, w, origin, wts)[0]) / (2 * h) for e in np.eye(3)]
    assert np.allclose(g, num, rtol=1e-5, atol=1e-9)


def test_paper_cost_is_zero_at_the_pivot_of_a_rotation():
    r = _rotations()
    p = np.einsum("nij,mj->nmi", r, Q - C_TRUE) + C_TRUE
    origin = Q.mean(axis=0)
    wts = PaperWeights()
    # angles between consecutive pivot edges and the edge lengths are those of frame 0
    cost, _ = pivot_cost(C_TRUE, Q, p, None, np.ones((600, 3)), origin, wts)
    length = float(np.linalg.norm(Q - origin, axis=1).mean())
    floor = wts.eps * (wts.w2 + wts.w1) + wts.w3 / wts.C * np.hypot(
        np.linalg.norm(C_TRUE - origin), wts.eps)
    assert cost == pytest.approx(floor, rel=1e-6) and length > 0
    res = estimate_pivot(Q, p, None, np.ones((600, 3)), origin, weights=wts)
    assert res.converged and np.linalg.norm(res.pivot - C_TRUE) < 0.01


def test_free_rigid_fit_is_the_same_for_any_pivot():
    """p = R q + t = R (q − c) + c + T with T = t + (R − I) c (eq. 3) for every c: the
    compensation R_kᵀ (p_k − t_k) never sees the pivot."""
    sc = generate(10.0, 60.0, 0.1, seed=31)
    ref = sc.reference_indices()
    opts = [CompensationOptions(smooth=0.0, quasi_rigid=False, pivot_guess=g)
            for g in (sc.pivot, sc.pivot + np.array([0.0, 300.0, -200.0]))]
    motions = [estimate_head_motion(sc.points, ref, sc.rate, o) for o in opts]
    comp = [compensate(sc.points, m) for m in motions]
    assert np.abs(comp[0] - comp[1]).max() < 1e-9
    for m in motions:      # both decompositions reproduce the same motion
        c = m.pivot
        lhs = np.einsum("nij,j->ni", m.rotations, -c) + c + m.pivot_translations
        assert np.allclose(lhs, m.translations, atol=1e-9)


@pytest.mark.parametrize("seed", [23, 37])
def test_pivot_with_head_translation_and_noise(seed):
    """§3.3's alternation (translation offsets ↔ pivot) with the default options: ≤ 2 mm
    with 2 mm of head translation and 0.1 mm marker noise, and it does alternate."""
    sc = generate(30.0, 60.0, 0.1, translation_mm=2.0, seed=seed)
    ref = sc.reference_indices()
    motion = estimate_head_motion(sc.points, ref, sc.rate)
    assert np.linalg.norm(motion.pivot - sc.pivot) <= 2.0
    assert sum(h["pivot_alternations"] for h in motion.history) > len(motion.history)


@pytest.mark.parametrize("noise, target", [(0.1, 0.2), (0.5, 0.7)])
def test_default_command_meets_residual_targets(tmp_path, noise, target):
    sc = generate(20.0, 60.0, noise, translation_mm=2.0, seed=41)
    path = tmp_path / "in.c3d"
    write_c3d(C3DData(sc.points, sc.labels, sc.rate, "mm"), path)
    out, report = tmp_path / "out.c3d", tmp_path / "out.json"
    assert main(["capture", "compensate", str(path), "--markers", "paper23", "-o", str(out),
                 "--report", str(report)]) == 0
    comp = read_c3d(out).points
    face = [j for j in range(len(sc.labels)) if j not in sc.reference_indices()]
    assert residual_error(comp, sc.nonrigid, face) <= target
    rep = json.loads(report.read_text())
    assert np.linalg.norm(np.array(rep["pivot"]) - sc.pivot) <= 2.0
    # the paper's per-frame setting misses the target on the same data
    assert main(["capture", "compensate", str(path), "--markers", "paper23", "-o", str(out),
                 "--report", str(report), "--method", "linear", "--smooth", "0",
                 "--no-quasi-rigid", "--pivot-cost", "paper"]) == 0
    assert residual_error(read_c3d(out).points, sc.nonrigid, face) > target


def test_facial_sing_retargeted_lips_never_cross_or_fold(shared_data, tmp_path):
    """`capture to-fap` on a real capture: every FAP within the face ranges, and in every
    frame the deformed lips keep their orientation (no folded triangle in the lips or the
    rest of the face) and the upper lip contour stays above the lower one."""
    from mpeg4fa.animation import FaceAnimator
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.capture.adjust import FACE_RANGES
    from mpeg4fa.fap.fapfile import read_fap
    from mpeg4fa.fdp.head_model import FACE, LOWER_LIP, UPPER_LIP

    out = tmp_path / "sing.fap"
    assert main(["capture", "to-fap", str(shared_data / "c3d" / "Facial-Sing.c3d"),
                 "--markers", "facial-sing", "--head-rotation", "--fps", "25",
                 "-o", str(out)]) == 0
    seq = read_fap(out)
    assert len(seq) == 750
    for f in seq.faps_used():
        lo, hi = FACE_RANGES.get(f, (-300, 300))
        vals = seq.values[seq.mask[:, f - 1], f - 1]
        assert lo <= vals.min() and vals.max() <= hi, f
    assert seq.values[:, 2].max() > 100            # the singer does open the mouth
    head = default_head()
    anim = FaceAnimator(head)
    reg = head.regions[head.triangles]
    tri = head.triangles[np.isin(reg, [UPPER_LIP, LOWER_LIP, FACE]).all(axis=1)]
    fp = head.feature_points
    pairs = [(fp[u], fp[lo]) for u, lo in (("2.2", "2.3"), ("2.6", "2.8"), ("2.7", "2.9"),
                                           ("8.1", "8.2"), ("8.5", "8.7"), ("8.6", "8.8"))]
    for k, frame in enumerate(seq):
        v, _ = anim.deform(anim.low_level(frame))
        a, b, c = v[tri[:, 0], :2], v[tri[:, 1], :2], v[tri[:, 2], :2]
        area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                      - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        assert area.min() > 0.0, f"frame {k}: a lip/face triangle folds"
        assert all(v[u, 1] >= v[lo, 1] - 1e-6 for u, lo in pairs), f"frame {k}: lips cross"
