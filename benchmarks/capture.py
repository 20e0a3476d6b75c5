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
import os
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
#: seeds the defaults were chosen on (11, 5) and held-out ones, never used to choose anything
TUNED_SEEDS = (11, 5)
HELD_OUT_SEEDS = (23, 37, 41)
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
                         "iterations": motion.iterations, "converged": motion.converged,
                         "evaluations": sum(h["pivot_evaluations"] for h in motion.history)})
    return rows


def held_out_summary(rows: list[dict]) -> tuple[list[str], list[list]]:
    """Per method, on the held-out seeds only: mean residual at each noise level (with and
    without translation together), mean and worst pivot error, slowest CPU time."""
    cols = ["method (held-out seeds)", "residual 0 mm noise", "residual 0.1 mm",
            "residual 0.5 mm", "pivot error mean / max (mm)", "converged",
            "max CPU s per min"]
    out = []
    for name in METHODS:
        mine = [r for r in rows if r["method"] == name and "tuned" not in r["scenario"]]

        def mean_res(tag: str, mine: list[dict] = mine) -> float:
            return float(np.mean([r["residual_mm"] for r in mine if r["scenario"].endswith(tag)]))
        piv = [r["pivot_error_mm"] for r in mine]
        out.append([name, mean_res("noise 0"), mean_res("noise 0.1 mm"),
                    mean_res("noise 0.5 mm"), f"{np.mean(piv):.3g} / {max(piv):.3g}",
                    f"{sum(r['converged'] for r in mine)} of {len(mine)}",
                    max(r["seconds_per_minute_60fps"] for r in mine)])
    return cols, out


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
    held = [r for r in rows if "tuned" not in r["scenario"]]
    for noise in ("noise 0.1 mm", "noise 0.5 mm"):
        means = {name: float(np.mean([r["residual_mm"] for r in held if r["method"] == name
                                      and r["scenario"].endswith(noise)])) for name in METHODS}
        best = min(means, key=lambda k: means[k])
        out.append(f"* best measured residual at {noise} on the held-out seeds "
                   f"{', '.join(map(str, HELD_OUT_SEEDS))}: {best} ({means[best]:.3g} mm); "
                   f"the default: {means[DEFAULT]:.3g} mm — **"
                   + ("the default is the best" if best == DEFAULT or
                      means[DEFAULT] <= 1.02 * means[best] else "the default is NOT the best")
                   + "** (within 2 %)")
    for name in METHODS:
        secs = [r["seconds_per_minute_60fps"] for r in rows if r["method"] == name]
        label = {PAPER: "the paper's method", DEFAULT: "the default (ours)"}.get(name, name)
        out.append(f"* speed, {label}: **{'met' if max(secs) <= SPEED_TARGET_S else 'MISSED'}"
                   f"** ({min(secs):.2f}–{max(secs):.2f} s CPU per minute at 60 fps, target "
                   f"≤ {SPEED_TARGET_S:g} s)")
    return "Verdicts against issue #16's targets:\n\n" + "\n".join(out)


def alternation_rows() -> list[dict]:
    """Why the paper's method (per-frame linear fit, paper eq. 4, the §3.3 offsets) puts the
    pivot tens of mm off on noisy captures, on the held-out seeds (pure rotation): the pivot
    of one eq. 4 search without offsets, of one alternation round started at the true
    pivot, and of the whole alternation; the contraction of the round map ``F`` (moduli of
    the eigenvalues of its Jacobian, differences over 5 mm), whose fixed point amplifies a
    round's error by about 1 / (1 − κ); and the largest local ratio
    ``|F(c + δ) − F(c)| / δ`` over three random directions and δ = 0.001…5 mm for both
    costs (above 1: the map does not contract there)."""
    from mpeg4fa.capture.compensate import _pivot_alternation
    from mpeg4fa.capture.pivot import PivotWeights, estimate_pivot
    from mpeg4fa.capture.rigid import fit_linear

    rows = []
    for seed in HELD_OUT_SEEDS:
        for noise in (0.1, 0.5):
            sc = generate(60.0, 60.0, noise, translation_mm=0.0, seed=seed)
            ref = sc.reference_indices()
            q, p = sc.points[0, ref], np.ascontiguousarray(sc.points[:, ref])
            r, t, _ = fit_linear(q, p, np.ones(3))
            w, origin = np.ones((len(p), 3)), q.mean(axis=0)
            row: dict = {"seed": seed, "noise_mm": noise}
            for cost, weights in (("paper", PaperWeights()), ("ours", PivotWeights())):
                opt = CompensationOptions(method="linear", smooth=0.0, quasi_rigid=False,
                                          pivot_weights=weights)

                def round_map(c, opt=opt, q=q, p=p, r=r, t=t, w=w, origin=origin,
                              rate=sc.rate):
                    return _pivot_alternation(q, p, r, t, w, origin, c, opt,
                                              int(round(opt.offset_window * rate)), 10 ** 6,
                                              max_iter=1)[0].pivot
                f0 = round_map(sc.pivot)
                jac = np.stack([(round_map(sc.pivot + 5.0 * e) - f0) / 5.0 for e in np.eye(3)],
                               axis=1)
                rng = np.random.default_rng(1)
                c0 = sc.pivot + np.array([3.0, -2.0, 4.0])
                fc = round_map(c0)
                ratios = []
                for d in (0.001, 0.01, 0.1, 1.0, 5.0):
                    for _ in range(3):
                        e = rng.normal(size=3)
                        ratios.append(float(np.linalg.norm(
                            round_map(c0 + d * e / np.linalg.norm(e)) - fc)) / d)
                row[f"{cost}_lipschitz_max"] = max(ratios)
                if cost == "paper":
                    single = estimate_pivot(q, p, r, w, origin, weights=weights,
                                            max_evals=5000).pivot
                    full = estimate_head_motion(sc.points, ref, sc.rate, METHODS[PAPER])
                    row.update({
                        "no_offsets_mm": float(np.linalg.norm(single - sc.pivot)),
                        "one_round_mm": float(np.linalg.norm(f0 - sc.pivot)),
                        "kappa": sorted(np.abs(np.linalg.eigvals(jac)).tolist())[::-1],
                        "alternation_mm": float(np.linalg.norm(full.pivot - sc.pivot)),
                        "converged": full.converged})
            rows.append(row)
    return rows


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
                     "converged": motion.converged,
                     "evaluations": sum(h["pivot_evaluations"] for h in motion.history),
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
    load_start = os.getloadavg()[0]
    syn = synthetic_rows(args.repeats)
    load_end = os.getloadavg()[0]
    real = facial_sing(args.repeats)
    alt = alternation_rows()
    result = {"machine": _report.machine(), "synthetic": syn, "facial_sing": real,
              "alternation": alt, "speed_target_s": SPEED_TARGET_S,
              "load_average_1min": [load_start, load_end]}
    if args.json:
        _report.emit_json(result)
    cols = ["scenario", "method", "rotation error (deg)", "pivot error (mm)",
            "residual (mm)", "target", "converged (eq. 4 evaluations)",
            "CPU s for 1 min @60 fps", "wall s"]
    rows = [[r["scenario"], r["method"], r["rotation_error_deg"], r["pivot_error_mm"],
             r["residual_mm"],
             "" if r["meets_target"] is None else
             ("met" if r["meets_target"] else "MISSED") + " (" + ", ".join(
                 f"{k} ≤ {v}" for k, v in (("residual", r["residual_target_mm"]),
                                           ("pivot", r["pivot_target_mm"])) if v) + ")",
             f"{'yes' if r['converged'] else 'NO'} ({r['evaluations']})",
             r["seconds_per_minute_60fps"], r["wall_seconds"]] for r in syn]
    cols_real = ["method", "root spread raw (mm)", "root spread compensated (mm)",
                 "root pair-distance std mean / max (mm)", "face spread compensated (mm)",
                 "pivot (mm)", "converged (eq. 4 evaluations)", "CPU s", "wall s"]
    rows_real = [[r["method"], r["root_spread_raw_mm"], r["root_spread_compensated_mm"],
                  f"{r['root_pair_distance_std_mean_mm']:.2f} / "
                  f"{r['root_pair_distance_std_max_mm']:.2f}",
                  r["face_spread_compensated_mm"], str(r["pivot"]),
                  f"{'yes' if r['converged'] else 'NO'} ({r['evaluations']})", r["seconds"],
                  r["wall_seconds"]]
                 for r in real]
    cols_sum, rows_sum = held_out_summary(syn)
    if not args.json:
        _report.print_table("Capture: synthetic ground truth (60 s, 60 fps, 23 markers)",
                            cols, rows)
        _report.print_table("Capture: held-out seeds, per method", cols_sum, rows_sum)
        if real:
            _report.print_table("Capture: Facial-Sing.c3d (3000 frames, 100 Hz, 6 root "
                                "markers)", cols_real, rows_real)
    md = ("Synthetic ground truth: 60 s at 60 fps, 23 markers (`paper23`), pivot at the upper "
          "neck, rotation ±8°/±12°/±4°, 2 mm translation except in the pure-rotation case, "
          "speech-like non-rigid motion. Residual = per-axis RMS (face markers) between "
          "compensated and true non-rigid positions after one rigid alignment of the whole "
          "sequence; it includes the markers' own noise. Times are the best of "
          f"{args.repeats} runs, CPU time of the process (target ≤ {SPEED_TARGET_S} s) and "
          "wall-clock time, on a 2-core machine shared with other jobs (1-minute load "
          f"average {load_start:.1f} when the synthetic runs began, {load_end:.1f} when "
          "they ended).\n\n"
          + _report.markdown_table(cols, rows) + "\n\nSummary on the held-out seeds "
          f"({', '.join(map(str, HELD_OUT_SEEDS))}; residuals are means over the "
          "with/without-translation scenarios):\n\n"
          + _report.markdown_table(cols_sum, rows_sum) + "\n\n" + verdicts(syn))
    if not args.json:
        print(verdicts(syn))
    if real:
        md += ("\n\nFacial-Sing.c3d: spread = mean standard deviation of the six root "
               "markers' positions over the 3000 frames (raw: head motion; compensated: what "
               "is left). Pairwise distances between the roots are unchanged by the "
               "per-frame rigid transforms, so their spread (the markers' own non-rigidity) "
               "is the same before and after. Plot: `docs/img/capture-facial-sing.png`.\n\n"
               + _report.markdown_table(cols_real, rows_real))
    cols_alt = ["seed, noise", "paper: no offsets (mm)", "paper: one round from the truth (mm)",
                "paper: whole alternation (mm)", "paper: eigenvalue moduli of J_F",
                "paper: max local ratio", "ours: max local ratio"]
    rows_alt = [[f"{a['seed']}, {a['noise_mm']:g} mm", a["no_offsets_mm"], a["one_round_mm"],
                 f"{a['alternation_mm']:.3g} ({'converged' if a['converged'] else 'stalled'})",
                 " / ".join(f"{k:.3f}" for k in a["kappa"]), a["paper_lipschitz_max"],
                 a["ours_lipschitz_max"]] for a in alt]
    if not args.json:
        _report.print_table("Capture: the paper's method's pivot and the §3.3 alternation",
                            cols_alt, rows_alt)
    md += ("\n\nThe paper's method's pivot error (pure rotation, held-out seeds; "
           "`alternation_rows`): eq. 4 alone (no offsets), one round of the §3.3 alternation "
           "started at the true pivot, the whole alternation; the moduli of the eigenvalues "
           "of the round map's Jacobian (its contraction κ: the fixed point amplifies a "
           "round's error by about 1/(1 − κ)); the largest local ratio |F(c + δ) − F(c)|/δ "
           "(δ = 0.001–5 mm) for the paper's cost and ours (above 1: no contraction there).\n\n"
           + _report.markdown_table(cols_alt, rows_alt))
    _report.update_section("capture", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
