"""Capture benchmark: head-motion compensation on synthetic ground truth and on
Facial-Sing.c3d.

Synthetic: 60 s at 60 fps of the 23-marker face (``mpeg4fa.capture.synthetic``), head
rotating about a known pivot (±8°/±12°/±4° pitch/yaw/roll), 2 mm translation (none in the
"pure rotation" case), speech-like non-rigid motion, Gaussian noise 0 / 0.1 / 0.5 mm.
Reported per method: mean rotation error (degrees), pivot error (mm), residual non-rigid
error (per-axis RMS after one rigid alignment of the whole sequence, mm, face markers) and
the time to estimate and compensate the minute.

Run: ``.venv/bin/python benchmarks/capture.py [--json]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.capture.c3d_io import read_c3d  # noqa: E402
from mpeg4fa.capture.compensate import (  # noqa: E402
    CompensationOptions,
    compensate,
    compensate_capture,
    estimate_head_motion,
    rigidity,
)
from mpeg4fa.capture.markerset import default_markerset  # noqa: E402
from mpeg4fa.capture.pivot import PaperWeights  # noqa: E402
from mpeg4fa.capture.rigid import rotation_angle  # noqa: E402
from mpeg4fa.capture.synthetic import generate, residual_error  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FACIAL_SING = ROOT / "tests" / "data" / "third_party" / "c3d" / "Facial-Sing.c3d"
PLOT = ROOT / "docs" / "img" / "capture-facial-sing.png"

_PAPER = {"smooth": 0.0, "quasi_rigid": False}
PAPER = "paper: linear (consecutive), per frame, paper eq. 4"
DEFAULT = "DEFAULT: svd + filter + quasi-rigid, our eq. 4"
METHODS = {
    PAPER: CompensationOptions(
        method="linear", pivot_weights=PaperWeights(), **_PAPER),
    "linear (anchor basis), per frame, our eq. 4": CompensationOptions(
        method="linear", basis="anchor", **_PAPER),
    "svd, per frame, our eq. 4": CompensationOptions(method="svd", **_PAPER),
    "linear + filter + quasi-rigid, our eq. 4": CompensationOptions(method="linear"),
    "svd + filter + quasi-rigid, paper eq. 4": CompensationOptions(
        pivot_weights=PaperWeights()),
    DEFAULT: CompensationOptions(),
}
#: a seed the defaults were chosen on (11; also 5) and a held-out one (23)
TUNED_SEEDS = (11,)
HELD_OUT_SEEDS = (23,)
SCENARIOS = [  # name, noise mm, translation mm, residual target mm, pivot target mm
    ("pure rotation, noise 0", 0.0, 0.0, 0.05, 1.0),
    ("pure rotation, noise 0.1 mm", 0.1, 0.0, 0.2, 1.0),
    ("pure rotation, noise 0.5 mm", 0.5, 0.0, 0.7, None),
    ("2 mm translation, noise 0", 0.0, 2.0, None, None),
    ("2 mm translation, noise 0.1 mm", 0.1, 2.0, 0.2, 2.0),
    ("2 mm translation, noise 0.5 mm", 0.5, 2.0, 0.7, None),
]
SPEED_TARGET_S = 1.0


def _timed(fn, repeats: int):
    """Result and best-of CPU time of this process (the machine is shared, so wall-clock
    time measures the neighbours too) and best wall-clock time, in seconds."""
    best, wall, out = np.inf, np.inf, None
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.process_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
    return out, best, wall


def synthetic_rows(repeats: int) -> list[dict]:
    rows = []
    for seed, (scen, noise, trans, r_target, p_target) in [
            (seed, s) for seed in TUNED_SEEDS + HELD_OUT_SEEDS for s in SCENARIOS]:
        sc = generate(60.0, 60.0, noise, translation_mm=trans, seed=seed)
        scen = f"seed {seed}{'' if seed in HELD_OUT_SEEDS else ' (tuned)'}: {scen}"
        ref = sc.reference_indices()
        face = [j for j in range(len(sc.labels)) if j not in ref]
        for name, opt in METHODS.items():
            def run(opt=opt, sc=sc, ref=ref):
                motion = estimate_head_motion(sc.points, ref, sc.rate, opt)
                return motion, compensate(sc.points, motion)
            (motion, comp), secs, wall = _timed(run, repeats)
            rot = float(np.degrees(rotation_angle(np.einsum(
                "nij,nkj->nik", motion.rotations, sc.rotations))).mean())
            resid = residual_error(comp, sc.nonrigid, face)
            pivot = float(np.linalg.norm(motion.pivot - sc.pivot))
            ok = (r_target is None or resid <= r_target) and \
                (p_target is None or pivot <= p_target)
            rows.append({"scenario": scen, "method": name, "rotation_error_deg": rot,
                         "pivot_error_mm": pivot, "residual_mm": resid,
                         "residual_target_mm": r_target, "pivot_target_mm": p_target,
                         "meets_target": ok if (r_target or p_target) else None,
                         "seconds_per_minute_60fps": secs, "wall_seconds": wall,
                         "iterations": motion.iterations})
    return rows


def verdicts(rows: list[dict]) -> str:
    """One line per target of issue #16: the default's accuracy, both methods' speed."""
    out = []
    default = [r for r in rows if r["method"] == DEFAULT]
    for what, key, target in (("residual", "residual_mm", "residual_target_mm"),
                              ("pivot error", "pivot_error_mm", "pivot_target_mm")):
        judged = [r for r in default if r[target] is not None]
        missed = [r for r in judged if r[key] > r[target]]
        worst = max(judged, key=lambda r: r[key] / r[target])
        out.append(f"* default, {what}: **{'met' if not missed else 'MISSED'}** in "
                   f"{len(judged) - len(missed)} of {len(judged)} scenarios with a target "
                   f"(closest: {worst['scenario']}, {worst[key]:.3g} mm vs ≤ "
                   f"{worst[target]:g} mm)"
                   + ("" if not missed else "; missed: " + "; ".join(
                       f"{r['scenario']} {r[key]:.3g} mm" for r in missed)))
    for name, label in ((PAPER, "the paper's method"), (DEFAULT, "the default (ours)")):
        secs = [r["seconds_per_minute_60fps"] for r in rows if r["method"] == name]
        out.append(f"* speed, {label}: **{'met' if max(secs) <= SPEED_TARGET_S else 'MISSED'}"
                   f"** ({min(secs):.2f}–{max(secs):.2f} s CPU per minute at 60 fps, target "
                   f"≤ {SPEED_TARGET_S:g} s)")
    return "Verdicts against issue #16's targets:\n\n" + "\n".join(out)


def facial_sing(repeats: int) -> list[dict]:
    if not FACIAL_SING.exists():
        return []
    data = read_c3d(FACIAL_SING)
    ms = default_markerset("facial-sing")
    ref = [data.index(r) for r in ms.reference]
    rows = []
    pair = rigidity(data.points, ref)
    raw_spread = float(np.nanmean(np.nanstd(data.points[:, ref], axis=0)))
    for name, opt in METHODS.items():
        (out, motion), secs, wall = _timed(
            lambda opt=opt: compensate_capture(data, ms.reference, opt), repeats)
        spread = float(np.nanmean(np.nanstd(out.points[:, ref], axis=0)))
        face = [j for j in range(data.n_markers) if j not in ref and
                data.labels[j] != "Unlabeled1"]
        rows.append({"method": name, "root_spread_raw_mm": raw_spread,
                     "root_spread_compensated_mm": spread,
                     "root_pair_distance_std_mean_mm": pair["mean_std_mm"],
                     "root_pair_distance_std_max_mm": pair["max_std_mm"],
                     "face_spread_compensated_mm": float(np.nanmean(np.nanstd(
                         out.points[:, face], axis=0))),
                     "pivot": [round(float(v), 1) for v in motion.pivot],
                     "seconds": secs, "wall_seconds": wall, "frames": data.n_frames})
        if name == "svd, per frame, our eq. 4":
            from mpeg4fa.cli.capture import plot_trajectories

            PLOT.parent.mkdir(parents=True, exist_ok=True)
            plot_trajectories(data, out, ms.reference, str(PLOT),
                              ["root-1", "section7-2", "section14-2"])
    return rows


SHEET = ROOT / "docs" / "img" / "capture-facial-sing-frames.png"


def facial_sing_sheet(times: tuple[float, ...] = (0.5, 2.5, 4.5, 6.5, 8.5, 10.5, 12.5, 14.5,
                                                  16.5, 17.7, 20.5, 22.5, 24.5, 26.5, 28.5,
                                                  29.9)) -> Path | None:
    """`capture to-fap --head-rotation` of Facial-Sing.c3d rendered on the default head at a
    few times: a contact sheet to judge the retargeted motion by eye."""
    if not FACIAL_SING.exists():
        return None
    import tempfile

    from mpeg4fa._tools.contact_sheet import sheet
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.cli import main as cli
    from mpeg4fa.decoder.renderer import FaceRenderer
    from mpeg4fa.fap.fapfile import read_fap

    with tempfile.TemporaryDirectory() as tmp:
        fap = Path(tmp) / "sing.fap"
        cli(["capture", "to-fap", str(FACIAL_SING), "--markers", "facial-sing",
             "--head-rotation", "--fps", "25", "-o", str(fap)])
        seq = read_fap(fap)
    renderer = FaceRenderer(default_head(), 160)
    frames = [min(int(round(t * seq.frame_rate)), len(seq) - 1) for t in times]
    pictures = [renderer.frame(seq[k]) for k in frames]
    sheet(pictures, [f"{seq.timestamps[k]:.1f} s" for k in frames], 8).save(SHEET)
    return SHEET


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--repeats", type=int, default=1, help="timing repeats (best of)")
    parser.add_argument("--sheet-only", action="store_true",
                        help="only draw docs/img/capture-facial-sing-frames.png")
    args = parser.parse_args()
    facial_sing_sheet()
    if args.sheet_only:
        return 0
    syn = synthetic_rows(args.repeats)
    real = facial_sing(args.repeats)
    result = {"machine": _report.machine(), "synthetic": syn, "facial_sing": real,
              "speed_target_s": SPEED_TARGET_S}
    if args.json:
        _report.emit_json(result)
    cols = ["scenario", "method", "rotation error (deg)", "pivot error (mm)",
            "residual (mm)", "target", "CPU s for 1 min @60 fps", "wall s"]
    rows = [[r["scenario"], r["method"], r["rotation_error_deg"], r["pivot_error_mm"],
             r["residual_mm"],
             "" if r["meets_target"] is None else
             ("met" if r["meets_target"] else "MISSED") + " (" + ", ".join(
                 f"{k} ≤ {v}" for k, v in (("residual", r["residual_target_mm"]),
                                           ("pivot", r["pivot_target_mm"])) if v) + ")",
             r["seconds_per_minute_60fps"], r["wall_seconds"]] for r in syn]
    cols_real = ["method", "root spread raw (mm)", "root spread compensated (mm)",
                 "root pair-distance std mean / max (mm)", "face spread compensated (mm)",
                 "pivot (mm)", "CPU s", "wall s"]
    rows_real = [[r["method"], r["root_spread_raw_mm"], r["root_spread_compensated_mm"],
                  f"{r['root_pair_distance_std_mean_mm']:.2f} / "
                  f"{r['root_pair_distance_std_max_mm']:.2f}",
                  r["face_spread_compensated_mm"], str(r["pivot"]), r["seconds"],
                  r["wall_seconds"]]
                 for r in real]
    if not args.json:
        _report.print_table("Capture: synthetic ground truth (60 s, 60 fps, 23 markers)",
                            cols, rows)
        if real:
            _report.print_table("Capture: Facial-Sing.c3d (3000 frames, 100 Hz, 6 root "
                                "markers)", cols_real, rows_real)
    md = ("Synthetic ground truth: 60 s at 60 fps, 23 markers (`paper23`), pivot at the upper "
          "neck, rotation ±8°/±12°/±4°, 2 mm translation except in the pure-rotation case, "
          "speech-like non-rigid motion. Residual = per-axis RMS (face markers) between "
          "compensated and true non-rigid positions after one rigid alignment of the whole "
          "sequence; it includes the markers' own noise. Times are the best of "
          f"{args.repeats} runs, CPU time of the process (target ≤ {SPEED_TARGET_S} s) and "
          "wall-clock time, on a 2-core machine shared with other jobs.\n\n"
          + _report.markdown_table(cols, rows) + "\n\n" + verdicts(syn))
    if not args.json:
        print(verdicts(syn))
    if real:
        md += ("\n\nFacial-Sing.c3d: spread = mean standard deviation of the six root "
               "markers' positions over the 3000 frames (raw: head motion; compensated: what "
               "is left). Pairwise distances between the roots are unchanged by the "
               "per-frame rigid transforms, so their spread (the markers' own non-rigidity) "
               "is the same before and after. Plot: `docs/img/capture-facial-sing.png`.\n\n"
               + _report.markdown_table(cols_real, rows_real))
    _report.update_section("capture", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
