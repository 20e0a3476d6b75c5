"""How far the rate-controlled FBA encoder is from what the syntax allows (issue 19 item 3).

On the 20 s talk and the demo lip sync at max error 1, fap_quant 2, an access point at
least every 2 s: the stream our encoder writes, and the lower bounds of
``mpeg4fa.fap.fba.bound.rate_bound`` — *strict* (any encoder), *per segment* (encoders
that code only the frames they must; ties: likeliest symbol) and *coder* (the same
encoders, each segment's bits as the arithmetic coder writes them) — over the cheapest
placement and over the placement our encoder chose. Then where the model resets cost:
each coded field's adaptive-model bits in the stream (models uniform at every intra
frame, §4.5) against one model over the whole stream and against the entropy of its
symbols (item 1 of the issue's last round).

Run: ``.venv/bin/python benchmarks/fba_bound.py [--json] [--no-docs]`` (writes the
``fba_bound`` section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402
from fap_rd import DEMO, TALK, demo_talk  # noqa: E402

from mpeg4fa.fap.fba.bound import rate_bound  # noqa: E402
from mpeg4fa.fap.fba.decoder import FbaDecodeResult, decode_fba  # noqa: E402
from mpeg4fa.fap.fba.rate_control import encode_rate_controlled  # noqa: E402
from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.fap.synthetic import talking_head  # noqa: E402
from mpeg4fa.fap.tables import QP  # noqa: E402

#: (name, model size at fap_quant 2, column getter, quantiser step) of the fields priced
FIELDS = (("viseme_select1", 29, lambda s: s.viseme[:, 0], 1),
          ("viseme_select2", 29, lambda s: s.viseme[:, 1], 1),
          ("viseme_blend", 65, lambda s: s.viseme[:, 2], 2),
          ("head pitch (FAP 48)", 0, lambda s: s.values[:, 47], 2 * int(QP[47])),
          ("head yaw (FAP 49)", 0, lambda s: s.values[:, 48], 2 * int(QP[48])),
          ("head roll (FAP 50)", 0, lambda s: s.values[:, 49], 2 * int(QP[49])))


def _adaptive(symbols: list[int], m: int) -> float:
    """Bits of ``symbols`` from a uniform adaptive model of ``m`` symbols (§4.5)."""
    n = len(symbols)
    fact = sum(math.lgamma(c + 1) for c in Counter(symbols).values())
    return (math.lgamma(m + n) - math.lgamma(m) - fact) / math.log(2)


def _tight(symbols: list[int]) -> int:
    """Model size of the tightest P range codes (steps of 30 levels at fap_quant 2)."""
    side = [-(-v // 30) * 30 for v in (max(0, *symbols), max(0, *(-s for s in symbols)))]
    return side[0] + side[1] + 1


def field_costs(d: FbaDecodeResult) -> list[list[object]]:
    """Per field: adaptive bits per intra period as in the stream, with one model over the
    whole stream, and the entropy of its symbols (bits; P frames only)."""
    s = d.sequence
    starts = [*np.flatnonzero(d.is_intra).tolist(), len(s)]
    rows = []
    for name, size, column, step in FIELDS:
        col = column(s).astype(np.int64)
        periods = [[int(v) for v in (col[a + 1:b] - col[a:b - 1]) // step]
                   for a, b in zip(starts[:-1], starts[1:], strict=True) if b - a > 1]
        every = [v for p in periods for v in p]
        if not every:
            continue
        sizes = [size or _tight(p) for p in periods]
        reset = sum(_adaptive(p, m) for p, m in zip(periods, sizes, strict=True))
        entropy = -sum(c * math.log2(c / len(every)) for c in Counter(every).values())
        rows.append([name, round(reset / d.duration, 1),
                     round(_adaptive(every, max(sizes)) / d.duration, 1),
                     round(entropy / d.duration, 1), len(Counter(every))])
    return rows


def measure(name: str, seq: FapSequence) -> dict:
    res = encode_rate_controlled(seq)
    d = decode_fba(res.data)
    frames = np.flatnonzero(d.is_intra)
    access = [row for row, k in zip(res.intra_frames, frames, strict=True) if d.start_code[k]]
    best = rate_bound(seq)
    mine = rate_bound(seq, intra=res.intra_frames, access=access)
    kbps = 8 * len(res.data) / d.duration / 1e3
    return {"sequence": name, "kbps": kbps, "bits": 8 * len(res.data),
            "intra": len(res.intra_frames), "seconds": d.duration,
            "bounds": [[what, b.strict_kbps, b.rounded_kbps, b.coder_kbps, len(b.coder_intra)]
                       for what, b in (("cheapest placement", best),
                                       ("our encoder's placement", mine))],
            "fields": field_costs(d)}


def run() -> list[dict]:
    return [measure(TALK, talking_head(600, 30.0, seed=0)), measure(DEMO, demo_talk())]


def markdown(data: list[dict]) -> str:
    parts = ["Lower bounds of the stream size at max error 1, fap_quant 2, an access point "
             "at least every 2 s (`mpeg4fa.fap.fba.bound`, method in docs/formats/fba.md, "
             "*A lower bound*); kbit/s:"]
    rows = [[m["sequence"], what, round(s, 3), round(r, 3), round(c, 3),
             round(m["kbps"], 3) if what.startswith("our") else "-", n]
            for m in data for what, s, r, c, n in m["bounds"]]
    parts.append(_report.markdown_table(["sequence", "placement", "strict (any encoder)",
                                         "per segment", "coder", "written", "intra frames"],
                                        rows))
    parts.append("Where the model resets cost (P frames; bit/s): each field's adaptive "
                 "bits as in the stream (uniform models at every intra frame), with one "
                 "model over the whole stream, and the entropy of its symbols:")
    parts.append(_report.markdown_table(
        ["sequence", "field", "as coded", "one model", "entropy", "distinct symbols"],
        [[m["sequence"], *r] for m in data for r in m["fields"]]))
    return "\n\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.add_argument("--no-docs", action="store_true", help="do not write docs/benchmarks.md")
    args = parser.parse_args(argv)
    data = run()
    if args.json:
        print(json.dumps(data, indent=2, default=float))
    else:
        print(markdown(data))
    if not args.no_docs:
        _report.update_section("fba_bound", markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
