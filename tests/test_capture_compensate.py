"""Head-motion estimation and compensation on synthetic ground truth and Facial-Sing.c3d."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.capture.c3d_io import read_c3d
from mpeg4fa.capture.compensate import (
    CompensationOptions,
    compensate,
    compensate_capture,
    estimate_head_motion,
    rigidity,
)
from mpeg4fa.capture.markerset import default_markerset
from mpeg4fa.capture.rigid import rotation_angle
from mpeg4fa.capture.synthetic import generate, residual_error
from mpeg4fa.errors import CaptureError

#: the paper's per-frame setting (the default adds the temporal filter and quasi-rigid weights)
PER_FRAME = {"smooth": 0.0, "quasi_rigid": False}


def _score(sc, motion):
    ref = sc.reference_indices()
    face = [j for j in range(len(sc.labels)) if j not in ref]
    comp = compensate(sc.points, motion)
    rot = np.degrees(rotation_angle(np.einsum("nij,nkj->nik", motion.rotations,
                                              sc.rotations))).mean()
    return residual_error(comp, sc.nonrigid, face), rot, np.linalg.norm(motion.pivot - sc.pivot)


@pytest.mark.parametrize("method", ["linear", "svd"])
def test_noise_free_pure_rotation_is_exact(method):
    sc = generate(8.0, 60.0, 0.0, translation_mm=0.0, seed=1)
    motion = estimate_head_motion(sc.points, sc.reference_indices(), sc.rate,
                                  CompensationOptions(method=method, **PER_FRAME))
    resid, rot, pivot_err = _score(sc, motion)
    assert resid <= 0.05 and rot < 1e-6 and pivot_err <= 1.0
    # a per-frame fit does not depend on the pivot: the passes after the first only finish
    # the pivot's alternation (the first stops at 1 % of its first move) and confirm it
    assert motion.converged and 2 <= motion.iterations <= 3
    assert motion.history[-1]["rotation_step_deg"] < 1e-5       # the same fit (rounding)
    assert np.allclose(motion.rotations[0], np.eye(3)) and np.allclose(motion.translations[0], 0)
    # the eq. 3 translation about the pivot vanishes for a pure rotation (up to the pivot
    # error times the rotation: 0.05 mm × 0.25 rad)
    assert np.abs(motion.pivot_translations).max() < 2e-2


def test_default_smoothing_and_quasi_rigid_beat_per_frame_svd():
    sc = generate(20.0, 60.0, 0.5, seed=2)
    ref = sc.reference_indices()
    plain = estimate_head_motion(sc.points, ref, sc.rate, CompensationOptions(method="svd",
                                                                             **PER_FRAME))
    ours = estimate_head_motion(sc.points, ref, sc.rate)
    r_plain, _, _ = _score(sc, plain)
    r_ours, _, _ = _score(sc, ours)
    assert r_ours <= 0.7 < r_plain
    assert ours.converged
    lab = dict(zip(sc.labels, ours.weights, strict=True))
    assert lab["nose_bridge"] > 0.5 and lab["chin"] == 0.0 and lab["lip_lower"] == 0.0


def test_missing_reference_markers_are_interpolated():
    sc = generate(4.0, 60.0, 0.0, translation_mm=0.0, seed=4)
    pts = sc.points.copy()
    pts[50:60, 1] = np.nan                       # a reference marker occluded
    motion = estimate_head_motion(pts, sc.reference_indices(), sc.rate,
                                  CompensationOptions(**PER_FRAME))
    assert motion.interpolated[50:60].all() and motion.interpolated.sum() == 10
    assert np.isfinite(motion.rotations).all() and np.isfinite(motion.translations).all()
    err = np.degrees(rotation_angle(np.einsum("nij,nkj->nik", motion.rotations,
                                              sc.rotations)))
    assert err[50:60].max() < 0.2          # linear interpolation of a smooth motion
    comp = compensate(pts, motion)
    assert np.isnan(comp[50:60, 1]).all() and np.isfinite(comp[50:60, 0]).all()


def test_bad_input_is_reported():
    sc = generate(1.0, 60.0, 0.0, seed=0)
    pts = sc.points.copy()
    pts[0, 0] = np.nan
    with pytest.raises(CaptureError, match="reference frame 0"):
        estimate_head_motion(pts, sc.reference_indices(), sc.rate)
    with pytest.raises(CaptureError, match="three reference"):
        estimate_head_motion(sc.points, [0, 1], sc.rate)
    with pytest.raises(CaptureError, match="method"):
        estimate_head_motion(sc.points, [0, 1, 2], sc.rate, CompensationOptions(method="x"))
    pts = sc.points.copy()
    pts[:, 2] = 0.5 * (pts[:, 0] + pts[:, 1])          # collinear reference markers
    with pytest.raises(CaptureError, match="no frame"):
        estimate_head_motion(pts, [0, 1, 2], sc.rate)


def test_coordinates_beyond_a_kilometre_are_damage_not_motion():
    sc = generate(0.5, 60.0, 0.0, seed=0)
    pts = sc.points.copy()
    pts[10, 5, 2] = 2.6e38          # a float32 whose exponent bits were flipped
    with pytest.raises(CaptureError, match=f"frame 10, marker {sc.labels[5]}: .*damaged"):
        estimate_head_motion(pts, sc.reference_indices(), sc.rate, labels=sc.labels)


def test_the_pivot_search_is_bounded_by_its_evaluation_budget():
    sc = generate(1.0, 60.0, 0.1, seed=0, translation_mm=2.0)
    motion = estimate_head_motion(sc.points, sc.reference_indices(), sc.rate)
    used = sum(h["pivot_evaluations"] for h in motion.history)
    assert motion.converged and used <= CompensationOptions().max_evals
    short = estimate_head_motion(sc.points, sc.reference_indices(), sc.rate,
                                 CompensationOptions(max_evals=used // 2))
    assert not short.converged
    assert sum(h["pivot_evaluations"] for h in short.history) <= used // 2 + 1


def test_facial_sing_root_markers_become_still(shared_data):
    data = read_c3d(shared_data / "c3d" / "Facial-Sing.c3d")
    ms = default_markerset("facial-sing")
    out, motion = compensate_capture(data, ms.reference, CompensationOptions(**PER_FRAME))
    ref = [data.index(r) for r in ms.reference]
    raw_spread = np.nanstd(data.points[:, ref], axis=0).mean()
    comp_spread = np.nanstd(out.points[:, ref], axis=0).mean()
    assert raw_spread > 15.0 and comp_spread < 0.6
    # the default filter lags the singer's fast head a little (docs/capture.md)
    smoothed, _ = compensate_capture(data, ms.reference)
    assert np.nanstd(smoothed.points[:, ref], axis=0).mean() < 0.9
    # pairwise distances are invariant under the per-frame rigid transforms
    assert rigidity(out.points, ref)["mean_std_mm"] == pytest.approx(
        rigidity(data.points, ref)["mean_std_mm"], abs=1e-6)
    assert np.array_equal(out.valid, data.valid)
    report = motion.report(data.labels)
    assert len(report["frames"]) == 3000 and len(report["pivot"]) == 3
    assert np.allclose(report["frames"][0]["R"], np.eye(3))


#: every real capture here with a rigid marker cluster: the face's head band, and the gait
#: captures' right-foot triangle (sample02's first complete frame is 10)
REAL = [("Facial-Sing.c3d", ["--markers", "facial-sing"]),
        ("sample01_Eb015pr.c3d", ["--reference", "RFT1,RFT2,RFT3"]),
        ("sample02_dec_real.c3d", ["--reference", "RFT1,RFT2,RFT3", "--ref-frame", "10"]),
        ("sample02_sgi_int.c3d", ["--reference", "RFT1,RFT2,RFT3", "--ref-frame", "10"])]


@pytest.mark.parametrize("name, select", REAL)
def test_the_default_alternation_converges_on_real_captures(shared_data, tmp_path, name,
                                                             select):
    import json

    from mpeg4fa.cli import main

    report = tmp_path / "r.json"
    assert main(["capture", "compensate", str(shared_data / "c3d" / name), *select, "-q",
                 "-o", str(tmp_path / "o.c3d"), "--report", str(report)]) == 0
    r = json.loads(report.read_text())
    used = sum(h["pivot_evaluations"] for h in r["history"])
    # converged, and far inside the budget (Facial-Sing took 4,350 evaluations of eq. 4 with
    # the bounded Anderson step, and the paper's cost there ran out of all 20,000)
    assert r["converged"] and all(h["pivot_settled"] for h in r["history"])
    assert used < 1000, used
    assert r["history"][-1]["pivot_step_mm"] < CompensationOptions().tol_mm
    # the paper's L1 cost: its searches scatter by 0.1–0.3 mm from nearby starts, so its
    # alternation stalls — the estimate stops within the budget and says so
    assert main(["capture", "compensate", str(shared_data / "c3d" / name), *select, "-q",
                 "--pivot-cost", "paper", "-o", str(tmp_path / "p.c3d"), "--report",
                 str(report)]) == 0
    r = json.loads(report.read_text())
    assert r["converged"] == all(h["pivot_settled"] for h in r["history"])
    assert sum(h["pivot_evaluations"] for h in r["history"]) <= CompensationOptions().max_evals


def test_a_quasi_rigid_marker_set_that_comes_back_is_frozen():
    """Seed 37 at 0.5 mm noise with the linear fit: the lower lip's spread lies on the cut
    (2.01 × the reference spread when used, 1.97 × when not). Before the freeze its set
    flipped between 21 and 22 markers in every pass and all 30 passes ran; now the set is
    frozen to the markers the cycle shared and the estimate converges."""
    sc = generate(60.0, 60.0, 0.5, translation_mm=2.0, seed=37)
    ref = sc.reference_indices()
    motion = estimate_head_motion(sc.points, ref, sc.rate, CompensationOptions(method="linear"))
    used = [h["markers_used"] for h in motion.history]
    # the set came back (21, 22, 21 markers), then stays
    flip = next(i for i in range(2, len(used)) if used[i] == used[i - 2] != used[i - 1])
    assert len(set(used[flip:])) == 1
    assert motion.converged and motion.iterations <= 12
    lip = sc.labels.index("lip_lower")
    assert motion.weights[lip] == 0.0            # the doubtful marker stays out
    resid, _, pivot_err = _score(sc, motion)
    assert resid <= 0.7 and pivot_err < 10.0     # the residual target at 0.5 mm noise
