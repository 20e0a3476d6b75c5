"""Rate–distortion of the FAP codecs: our rate-controlled FBA encoder, our plain encoder, the
reference encoder and the DCT profile, on the same sequences (issue 19; issue 4 for DCT).

Bit rate is the whole ``.fba``/raw stream (headers, start codes, stuffing, end code) over
the sequence's duration. Errors are measured against the input on what the face shows
(``rate_control.shown``: skipped frames and FAPs left out of a mask keep their last value):
*max error* in quantiser steps (low-level FAPs in QP, blend/intensities in units; 1 = the
error of fap_quant 2), *RMS* over every masked low-level value in FAPU (rotations in AU).

* rate control — ``encode_rate_controlled`` at several budgets, an intra frame at least
  every 2 s (and, for comparison with the reference encoder, with one intra frame);
* plain — ``FbaEncoder`` at several fap_quant, an intra frame every 2 s;
* reference — the reference encoder (VisageSDK ``CFBAEncoder``): on the Xface files its own
  streams in ``tests/data/third_party/fba/visage-ref``; on the talks our EPF path, which
  writes its streams byte for byte (tests/test_codec_visage.py), driven by an EPF with one
  intra frame and its default ranges;
* DCT — the mpeg4fa DCT profile with its defaults (an intra segment every 2 s, i.e. every
  48 frames at 25–30 fps: at 60 frames, 16 + 16 + 16 + 12, the extra segment costs more than
  the intra segments save; the frame rate only in the first intra plane), rate-controlled
  to several RMS budgets (``max_rms``) and to the RMS of the arithmetic mode's max error 1;
  "dct, rounding" — the same without the rate–distortion choice of levels, over fap_quant;
  "dct, plane per frame" — the earlier stream layout (header-only planes inside segments,
  docs/formats/fap-dct.md §2) at the arithmetic mode's RMS.

Targets (issue 19), on the 20 s 9-FAP talk and the lip sync of the demo speech at max error
1 with an intra frame every ≤ 2 s: arithmetic ≤ 1.0 kbit/s; DCT ≤ 0.6 kbit/s at an RMS no
worse than the arithmetic mode's. Curves: ``docs/img/fap-rd.png``; tables: the ``fap_rd``
section of ``docs/benchmarks.md``. The rate controller's constants (placement estimate,
table look-ahead) were chosen on the synthetic talk; the demo lip sync, the Xface files and
the tests' other talks were not used to choose them (docs/formats/fba.md).

Run: ``.venv/bin/python benchmarks/fap_rd.py [--json] [--no-docs]``; ``fap_codec.py`` runs
it too.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.errors import FapRangeError, ParameterError  # noqa: E402
from mpeg4fa.fap.dct.coder import DctEncoderOptions, DctFbaEncoder  # noqa: E402
from mpeg4fa.fap.dct.transform import SEGMENT_LENGTH  # noqa: E402
from mpeg4fa.fap.fapfile import read_fap  # noqa: E402
from mpeg4fa.fap.fba.decoder import decode_fba  # noqa: E402
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions, frame_rate_fields  # noqa: E402
from mpeg4fa.fap.fba.epf import encode_with_epf, parse_epf  # noqa: E402
from mpeg4fa.fap.fba.rate_control import (  # noqa: E402
    RateControlOptions,
    encode_rate_controlled,
    error_steps,
    hold_skipped,
    shown,
)
from mpeg4fa.fap.raw import decode_raw, encode_raw  # noqa: E402
from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.fap.synthetic import full_face, talking_head  # noqa: E402
from mpeg4fa.fap.tables import GROUP_BOUNDS, NUM_GROUPS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / "tests" / "data" / "third_party"
PLOT = ROOT / "docs" / "img" / "fap-rd.png"
BUDGETS = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 8.0)
PLAIN_QUANTS = (1, 2, 3, 4, 6, 8, 16)
REF_QUANTS = (1, 2, 4, 8, 16, 31)
DCT_QUANTS = (1, 2, 4, 6, 8, 12, 16, 31)
DCT_RMS = (5.0, 10.0, 20.0, 40.0, 80.0, 160.0)
TALK = "talk (20 s, 9 FAPs, 30 fps)"
DEMO = "demo lip sync (9 FAPs, 30 fps)"
STYLES = {"rate control": {"marker": "o", "color": "tab:red"},
          "rate control, 1 intra": {"marker": "o", "color": "tab:pink", "ls": "--"},
          "plain": {"marker": "^", "color": "tab:blue"},
          "reference": {"marker": "s", "color": "black"},
          "dct": {"marker": "D", "color": "tab:green"},
          "dct, rounding": {"marker": "d", "color": "tab:olive", "ls": "--"},
          "dct, plane per frame": {"marker": "x", "color": "tab:cyan", "ls": ""},
          "raw": {"marker": "x", "color": "tab:gray"}}


def demo_talk() -> FapSequence:
    """The paper's nine FAPs of the pipeline on the demo speech (lip sync + idle motion)."""
    from mpeg4fa.pipeline import LIPSYNC_RATE, demo_speech, paper_faps
    from mpeg4fa.speech.audio import load_audio
    from mpeg4fa.speech.lipsync import lipsync

    path, text = demo_speech()
    return paper_faps(lipsync(load_audio(path, LIPSYNC_RATE), text, fps=30.0))


def sequences() -> dict[str, FapSequence]:
    """The benchmark sequences: the 20 s synthetic talk (the tuning input), the demo lip
    sync and two Xface animations (held out)."""
    seqs = {TALK: talking_head(600, 30.0, seed=0), DEMO: demo_talk()}
    for name in ("anger", "joy"):
        seq = read_fap(SHARED / "fap" / "xface" / f"{name}.fap")
        seqs[f"Xface {name} ({len(seq.faps_used())} FAPs, 25 fps)"] = seq
    return seqs


def as_shown(decoded: FapSequence, source: FapSequence) -> FapSequence:
    """What the face shows on the source's frame grid."""
    fn = source.frame_numbers - source.frame_numbers[0]
    return shown(hold_skipped(decoded, fn))


def rms_error(face: FapSequence, source: FapSequence) -> float:
    """RMS of shown − source over the masked low-level FAPs (FAPU)."""
    low = source.mask.copy()
    low[:, :2] = False
    diff = (face.values.astype(np.float64) - source.values)[low]
    return float(np.sqrt(np.mean(diff ** 2))) if diff.size else 0.0


def _point(codec: str, setting: str, data: bytes, decoded: FapSequence,
           source: FapSequence) -> dict:
    face = as_shown(decoded, source)
    ref = source.copy()
    ref.frame_numbers = face.frame_numbers
    worst = error_steps(face, ref)
    return {"codec": codec, "setting": setting, "kbps": 8 * len(data) / source.duration / 1e3,
            "max_steps": worst if math.isfinite(worst) else None,
            "rms": rms_error(face, source), "bytes": len(data)}


def reference_epf(seq: FapSequence, quant: int) -> str:
    """An EPF for the reference encoder: one intra frame (and one per mask change), its
    default ranges (zero FIX/FIN/FPX/FPN), the sequence's frame rate."""
    rate = " ".join(map(str, frame_rate_fields(seq.frame_rate)))
    zeros = " ".join(["0"] * 66)
    lines = []
    for k in range(len(seq)):
        intra = k == 0 or bool(np.any(seq.mask[k] != seq.mask[k - 1]))
        lines += ["FBM 1", f"FFR {int(seq.frame_numbers[k])}", f"ISI {int(intra)}"]
        if intra:
            fmt = []
            for g in range(NUM_GROUPS):
                bits = seq.mask[k, GROUP_BOUNDS[g]:GROUP_BOUNDS[g + 1]]
                fmt += ["3"] if bits.all() else ["0"] if not bits.any() else \
                    ["1"] + [str(int(b)) for b in bits]
            lines += [f"FRR {rate}", f"FQU {quant}", "FMT " + " ".join(fmt)]
            lines += [f"{tag} {zeros}" for tag in ("FIX", "FIN", "FPX", "FPN")]
    return "\n".join(lines) + "\n"


def reference_points(name: str, seq: FapSequence) -> list[dict]:
    """The reference encoder's points: its own streams for the Xface files, the EPF path
    (one intra frame, default ranges) for the talks."""
    points = []
    if name.startswith("Xface"):
        stem = "xface_" + name.split()[1]
        for path in sorted((SHARED / "fba" / "visage-ref").glob(f"{stem}.q*.fba")):
            data = path.read_bytes()
            q = path.name.split(".")[1]
            setting = f"{q} " + ("1 intra" if q == "q1" else "intra 10")
            points.append(_point("reference", setting, data, decode_fba(data).sequence, seq))
        return points
    for q in REF_QUANTS:
        try:
            data = encode_with_epf(parse_epf(reference_epf(seq, q)), seq)
        except FapRangeError:
            continue  # its default ranges do not hold this talk at this fap_quant
        points.append(_point("reference", f"q={q}, 1 intra", data,
                             decode_fba(data).sequence, seq))
    return points


def measure(name: str, seq: FapSequence) -> list[dict]:
    """Every codec point on ``seq``."""
    points = []
    if name == TALK:
        data = encode_raw(seq)
        points.append(_point("raw", "-", data, decode_raw(data), seq))
    two = int(2 * seq.frame_rate)
    for budget in BUDGETS:
        res = encode_rate_controlled(seq, RateControlOptions(max_error=budget))
        points.append(_point("rate control", f"max {budget:g}, q={res.quants[0]}", res.data,
                             decode_fba(res.data).sequence, seq))
    for budget in (1.0, 2.0, 4.0):
        res = encode_rate_controlled(seq, RateControlOptions(max_error=budget,
                                                             intra_seconds=1e6))
        points.append(_point("rate control, 1 intra", f"max {budget:g}", res.data,
                             decode_fba(res.data).sequence, seq))
    for q in PLAIN_QUANTS:
        data = FbaEncoder(FbaEncoderOptions(quant=q, intra_period=two)).encode(seq).data
        points.append(_point("plain", f"q={q}", data, decode_fba(data).sequence, seq))
    points += reference_points(name, seq)
    arith = next(p for p in points if p["codec"] == "rate control"
                 and p["setting"].startswith("max 1,"))
    for budget in sorted({*DCT_RMS, round(arith["rms"], 1)}):
        try:
            res = DctFbaEncoder(DctEncoderOptions(max_rms=budget)).encode(seq)
        except ParameterError:
            continue  # not even fap_quant 1 rounds this finely
        points.append(_point("dct", f"rms ≤ {budget:g}, q={res.quants[0]}", res.data,
                             decode_fba(res.data).sequence, seq))
    # the earlier stream layout (a plane for every frame) at the arithmetic mode's RMS
    budget = round(arith["rms"], 1)
    res = DctFbaEncoder(DctEncoderOptions(max_rms=budget, plane_per_frame=True)).encode(seq)
    points.append(_point("dct, plane per frame", f"rms ≤ {budget:g}, q={res.quants[0]}",
                         res.data, decode_fba(res.data).sequence, seq))
    for q in DCT_QUANTS:
        data = DctFbaEncoder(DctEncoderOptions(quant=q, rd_lambda=0, rd_lambda_high=0)
                             ).encode(seq).data
        points.append(_point("dct, rounding", f"q={q}", data, decode_fba(data).sequence, seq))
    return points


#: The ways of issue 19, each switched off alone (budget 1, intra ≤ 2 s).
ABLATIONS = {"all (default)": {}, "no skip_frames": {"skip_frames": False},
             "no per-period masks": {"masks": False},
             "intra every 2 s (no placement search)": {"placement": "fixed"},
             "all min/max tables in every intra frame": {"tables": False},
             "no trellis": {"trellis": False},
             "a start code before every intra frame": {"access_points": False},
             "fap_quant 1 only": {"quants": (1,)}, "fap_quant 2 only": {"quants": (2,)}}


def ablations(seqs: dict[str, FapSequence]) -> list[list[object]]:
    rows = []
    for name in (TALK, DEMO):
        seq = seqs[name]
        for what, kw in ABLATIONS.items():
            res = encode_rate_controlled(seq, RateControlOptions(**kw))
            rows.append([name, what, round(8 * len(res.data) / seq.duration / 1e3, 3),
                         len(res.coded), len(res.intra_frames)])
    return rows


def speed() -> dict:
    """Rate-controlled encoding speed on 68 FAPs at 30 fps (frames per CPU second; the goal
    is ≥ 30× real time = 900)."""
    seq = full_face(1500, 30.0, seed=0, amplitude=100)
    encode_rate_controlled(seq.slice(0, 60))  # compile
    t = time.process_time()
    encode_rate_controlled(seq)
    fps = len(seq) / (time.process_time() - t)
    return {"frames": len(seq), "encode_fps": fps, "realtime": fps / seq.frame_rate}


def _best(points: list[dict], codec: str, **where) -> dict | None:
    pts = [p for p in points if p["codec"] == codec and all(
        p.get(k) is not None and p[k] <= v for k, v in where.items())]
    return min(pts, key=lambda p: p["kbps"]) if pts else None


def targets(results: dict[str, list[dict]]) -> list[dict]:
    """Issue 19's verdicts on the talk and the demo lip sync."""
    out = []
    for name in (TALK, DEMO):
        pts = results[name]
        rc = next(p for p in pts if p["codec"] == "rate control" and
                  p["setting"].startswith("max 1,"))
        ref = next((p for p in pts if p["codec"] == "reference" and
                    p["setting"].startswith("q=2,")), None)
        one = next(p for p in pts if p["codec"] == "rate control, 1 intra" and
                   p["setting"] == "max 1")
        dct = _best(pts, "dct", rms=rc["rms"])
        out.append({"sequence": name, "arith_kbps": rc["kbps"], "arith_rms": rc["rms"],
                    "arith_met": rc["kbps"] <= 1.0,
                    "one_intra_kbps": one["kbps"],
                    "reference_q2_kbps": None if ref is None else ref["kbps"],
                    "dct": dct, "dct_met": bool(dct and dct["kbps"] <= 0.6)})
    return out


def plot(results: dict[str, list[dict]], path: Path = PLOT) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(results)
    fig, axes = plt.subplots(2, cols, figsize=(4.6 * cols, 8.0), squeeze=False)
    for c, (name, points) in enumerate(results.items()):
        for row, (key, label) in enumerate((("max_steps", "max error (quantiser steps)"),
                                            ("rms", "RMS error (FAPU, rotations in AU)"))):
            ax = axes[row][c]
            for codec, style in STYLES.items():
                pts = sorted((p for p in points if p["codec"] == codec
                              and p[key] is not None), key=lambda p: p[key])
                if not pts:
                    continue
                floor = 0.05 if key == "max_steps" else 0.1
                ax.plot([max(p[key], floor) for p in pts], [p["kbps"] for p in pts],
                        label=codec, **style)
            if name in (TALK, DEMO):
                ax.axhline(1.0, color="grey", lw=0.8, ls="--")
                ax.axhline(0.6, color="grey", lw=0.8, ls=":")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("kbit/s")
            ax.set_title(name, fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("FAP codecs: rate vs error (intra ≤ 2 s unless noted; reference: 1 intra)",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run() -> dict:
    seqs = sequences()
    results = {name: measure(name, seq) for name, seq in seqs.items()}
    return {"machine": _report.machine(), "results": results, "targets": targets(results),
            "ablations": ablations(seqs), "speed": speed(),
            "dct_lookahead_frames": SEGMENT_LENGTH}


def _fmt(v: float | None, digits: int = 3) -> object:
    return "-" if v is None else round(v, digits)


def markdown(data: dict) -> str:
    parts = []
    for t in data["targets"]:
        d = t["dct"]
        ref = t["reference_q2_kbps"]
        parts.append(
            f"**{t['sequence']}** — arithmetic, rate control at max error 1, intra ≤ 2 s: "
            f"**{t['arith_kbps']:.3f} kbit/s** (target ≤ 1.0: "
            f"{'met' if t['arith_met'] else 'NOT met'}; RMS {t['arith_rms']:.1f}); with one "
            f"intra frame {t['one_intra_kbps']:.3f} kbit/s against the reference encoder's "
            + (f"{ref:.3f}" if ref is not None else "-")
            + " at its fap_quant 2 (one intra frame). DCT at an RMS ≤ "
            f"{t['arith_rms']:.1f}: "
            + (f"{d['setting']}, **{d['kbps']:.3f} kbit/s**, RMS {d['rms']:.1f}, max error "
               f"{_fmt(d['max_steps'], 1)} steps" if d else "no point")
            + f" (target ≤ 0.6: {'met' if t['dct_met'] else 'NOT met'}).")
    s = data["speed"]
    parts.append(f"Rate-controlled encoding of 68 FAPs at 30 fps ({s['frames']} frames): "
                 f"{s['encode_fps']:.0f} frames per CPU second = {s['realtime']:.0f}× real "
                 f"time (goal ≥ 30×: {'met' if s['realtime'] >= 30 else 'NOT met'}).")
    parts.append("Each way of issue 19 switched off alone (max error 1, intra ≤ 2 s):\n\n"
                 + _report.markdown_table(["sequence", "rate control", "kbit/s",
                                           "coded frames", "intra frames"],
                                          data["ablations"]))
    cols = ["sequence", "codec", "setting", "kbit/s", "max error (steps)", "RMS (FAPU)"]
    rows = [[name, p["codec"], p["setting"], _fmt(p["kbps"]), _fmt(p["max_steps"], 2),
             round(p["rms"], 1)] for name, points in data["results"].items() for p in points]
    parts.append("Curves: `docs/img/fap-rd.png`. All points (max error in quantiser "
                 "steps against the input, on what the face shows; \"-\": a select, a flag or "
                 "the FAP 1/2 mask differs):\n\n" + _report.markdown_table(cols, rows))
    parts.append(f"DCT encoder latency: a {data['dct_lookahead_frames']}-frame look-ahead; the "
                 "rate-controlled arithmetic encoder plans a whole intra period (≤ 2 s) before "
                 "writing it, the plain and raw coders have none.")
    return "\n\n".join(parts)


def show(data: dict) -> None:
    """Print the curves as tables and the verdicts."""
    for name, points in data["results"].items():
        _report.print_table(f"Rate-distortion: {name}",
                            ["codec", "setting", "kbit/s", "max steps", "RMS (FAPU)"],
                            [[p["codec"], p["setting"], p["kbps"], _fmt(p["max_steps"], 2),
                              p["rms"]] for p in points])
    _report.print_table("Rate control, each way off alone", ["sequence", "rate control",
                                                              "kbit/s", "coded", "intra"],
                        data["ablations"])
    print("\n\n".join(markdown(data).split("\n\n")[:3]))


def publish(data: dict) -> None:
    """The plot (docs/img/fap-rd.png) and the ``fap_rd`` section of docs/benchmarks.md."""
    plot(data["results"])
    _report.update_section("fap_rd", markdown(data))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.add_argument("--no-docs", action="store_true",
                        help="do not write docs/benchmarks.md and docs/img/fap-rd.png")
    args = parser.parse_args(argv)
    data = run()
    if args.json:
        print(json.dumps(data, indent=2, default=float))
    else:
        show(data)
    if not args.no_docs:
        publish(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
