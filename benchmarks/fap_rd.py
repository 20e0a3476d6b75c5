"""Rate–distortion of the FAP codecs: raw stream, predictive arithmetic coding and the DCT
mode (mpeg4fa DCT profile) at several quantisers, on the same sequences.

Bit rate is the whole ``.fba``/raw stream (headers, start codes, stuffing, end code) over
the sequence's duration; the error is the RMS over every masked low-level FAP value of
``decoded − source`` in FAPU (rotations in AU), the quantity both coders trade for bits.
The curves go to ``docs/img/fap-rd.png`` and the table to the ``fap_rd`` section of
``docs/benchmarks.md``. Target (issue 4): on the 9-FAP 30 fps talking sequence, DCT at
≤ 0.6 kbit/s with an RMS error no worse than the arithmetic coder's at ≤ 1.0 kbit/s.

Run: ``.venv/bin/python benchmarks/fap_rd.py [--json] [--no-docs]``; ``fap_codec.py`` runs
it too.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.fap.dct.coder import DctEncoderOptions, DctFbaEncoder  # noqa: E402
from mpeg4fa.fap.dct.transform import SEGMENT_LENGTH  # noqa: E402
from mpeg4fa.fap.fapfile import read_fap  # noqa: E402
from mpeg4fa.fap.fba.decoder import decode_fba  # noqa: E402
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions  # noqa: E402
from mpeg4fa.fap.raw import decode_raw, encode_raw  # noqa: E402
from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.fap.synthetic import talking_head  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / "tests" / "data" / "third_party" / "fap"
PLOT = ROOT / "docs" / "img" / "fap-rd.png"
ARITH_QUANTS = (1, 2, 4, 8, 16, 31)
DCT_QUANTS = (1, 2, 4, 8, 12, 16, 24, 31)
#: Intra periods of the arithmetic coder: the one fap_codec.py uses (60) and the DCT
#: default (128).
ARITH_PERIODS = (60, 128)
DCT_PERIOD = DctEncoderOptions().intra_period
TALK = "talking head (9 FAPs, 30 fps)"
STYLES = {"raw": {"marker": "s", "color": "tab:gray"},
          "arith intra 60": {"marker": "^", "color": "tab:blue"},
          "arith intra 128": {"marker": "^", "color": "tab:green"}}


def sequences() -> dict[str, FapSequence]:
    """The benchmark sequences: fap_codec.py's synthetic talking head (30 s) and two Xface
    animations."""
    seqs = {TALK: talking_head(900, 30.0, seed=0)}
    for name in ("anger", "joy"):
        path = SHARED / "xface" / f"{name}.fap"
        if path.exists():
            seqs[f"Xface {name} ({len(read_fap(path).faps_used())} FAPs, 25 fps)"] = \
                read_fap(path)
    return seqs


def rms_error(decoded: FapSequence, source: FapSequence) -> float:
    """RMS of decoded − source over the masked low-level FAPs (FAPU)."""
    low = source.mask.copy()
    low[:, :2] = False
    diff = (decoded.values.astype(np.float64) - source.values)[low]
    return float(np.sqrt(np.mean(diff ** 2))) if diff.size else 0.0


def _point(codec: str, setting: str, data: bytes, decoded: FapSequence,
           source: FapSequence) -> dict:
    return {"codec": codec, "setting": setting, "kbps": 8 * len(data) / source.duration / 1e3,
            "rms": rms_error(decoded, source), "bytes": len(data)}


def measure(seq: FapSequence, talking: bool) -> list[dict]:
    """Every codec/quantiser point on ``seq`` (raw only for the 9-FAP talking head)."""
    points = []
    if talking:
        data = encode_raw(seq)
        points.append(_point("raw", "-", data, decode_raw(data), seq))
    for period in ARITH_PERIODS:
        for q in ARITH_QUANTS:
            data = FbaEncoder(FbaEncoderOptions(quant=q, intra_period=period)).encode(seq).data
            points.append(_point(f"arith intra {period}", f"q={q}", data,
                                 decode_fba(data).sequence, seq))
    for q in DCT_QUANTS:
        data = DctFbaEncoder(DctEncoderOptions(quant=q)).encode(seq).data
        points.append(_point(f"dct intra {DCT_PERIOD}", f"q={q}", data,
                             decode_fba(data).sequence, seq))
    return points


def target(points: list[dict]) -> dict:
    """The issue-4 target on the talking head: best RMS of the arithmetic coder at ≤ 1.0
    kbit/s (any intra period) against the best DCT RMS at ≤ 0.6 kbit/s."""
    arith = [p for p in points if p["codec"].startswith("arith") and p["kbps"] <= 1.0]
    dct = [p for p in points if p["codec"].startswith("dct") and p["kbps"] <= 0.6]
    best_a = min(arith, key=lambda p: p["rms"]) if arith else None
    best_d = min(dct, key=lambda p: p["rms"]) if dct else None
    met = bool(best_a and best_d and best_d["rms"] <= best_a["rms"])
    return {"arith": best_a, "dct": best_d, "met": met}


def plot(results: dict[str, list[dict]], path: Path = PLOT) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.2 * len(results), 4.2), squeeze=False)
    for ax, (name, points) in zip(axes[0], results.items(), strict=True):
        for codec in dict.fromkeys(p["codec"] for p in points):
            pts = sorted((p for p in points if p["codec"] == codec), key=lambda p: p["rms"])
            style = STYLES.get(codec, {"marker": "o", "color": "tab:red"})
            label = "raw (lossless, drawn at 0.1)" if codec == "raw" else codec
            ax.plot([max(p["rms"], 0.1) for p in pts], [p["kbps"] for p in pts],
                    label=label, **style)
        if name == TALK:
            ax.axhline(0.6, color="grey", lw=0.8, ls=":")
            ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("RMS error (FAPU, rotations in AU)")
        ax.set_ylabel("kbit/s")
        ax.set_title(name, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("FAP codecs: rate vs distortion (DCT: 16-frame encoder look-ahead)",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def latency_ms(frame_rate: float) -> float:
    """Encoder look-ahead of the DCT mode: a segment's frames must all be known before its
    first plane is written."""
    return 1000.0 * SEGMENT_LENGTH / frame_rate


def dct_speed(seq: FapSequence) -> dict:
    """DCT encode and decode speed at the default options, frames per CPU second."""
    encoder = DctFbaEncoder(DctEncoderOptions())
    t = time.process_time()
    data = encoder.encode(seq).data
    t_enc = time.process_time() - t
    t = time.process_time()
    decode_fba(data)
    t_dec = time.process_time() - t
    return {"encode_fps": len(seq) / t_enc, "decode_fps": len(seq) / t_dec}


def run() -> dict:
    seqs = sequences()
    results = {name: measure(seq, name == TALK) for name, seq in seqs.items()}
    return {"machine": _report.machine(), "results": results,
            "dct_speed": {name: dct_speed(seq) for name, seq in seqs.items()},
            "target": target(results[TALK]),
            "dct_lookahead_frames": SEGMENT_LENGTH,
            "dct_lookahead_ms_30fps": latency_ms(30.0),
            "dct_lookahead_ms_25fps": latency_ms(25.0)}


def markdown(data: dict) -> str:
    cols = ["sequence", "codec", "setting", "kbit/s", "RMS error (FAPU)"]
    rows = [[name, p["codec"], p["setting"], round(p["kbps"], 3), round(p["rms"], 1)]
            for name, points in data["results"].items() for p in points]
    t = data["target"]
    verdict = "met" if t["met"] else "NOT met"

    def describe(p: dict | None) -> str:
        if p is None:
            return "no point in range"
        return f"{p['codec']} {p['setting']}: {p['kbps']:.3f} kbit/s, RMS {p['rms']:.1f}"

    return (f"Target on the talking head ({verdict}): best arithmetic at ≤ 1.0 kbit/s — "
            f"{describe(t['arith'])}; best DCT at ≤ 0.6 kbit/s — {describe(t['dct'])}.\n\n"
            f"DCT encoder latency: a {data['dct_lookahead_frames']}-frame look-ahead "
            f"({data['dct_lookahead_ms_30fps']:.0f} ms at 30 fps, "
            f"{data['dct_lookahead_ms_25fps']:.0f} ms at 25 fps); the arithmetic and raw "
            f"coders have none. Curves: `docs/img/fap-rd.png`.\n\n"
            + _report.markdown_table(cols, rows) + "\n\nDCT speed (default options, one "
            "core, frames per CPU second; Python bit syntax, no numba):\n\n"
            + _report.markdown_table(["sequence", "encode fps", "decode fps"], [
                [name, round(v["encode_fps"]), round(v["decode_fps"])]
                for name, v in data["dct_speed"].items()]))


def show(data: dict) -> None:
    """Print the curves as tables and the target verdict."""
    for name, points in data["results"].items():
        _report.print_table(f"Rate-distortion: {name}", ["codec", "setting", "kbit/s",
                                                          "RMS (FAPU)"],
                            [[p["codec"], p["setting"], p["kbps"], p["rms"]] for p in points])
    print(markdown(data).split("\n\n")[0])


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
        _report.emit_json(data)
    else:
        show(data)
    if not args.no_docs:
        publish(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
