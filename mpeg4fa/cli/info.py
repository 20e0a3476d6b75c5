"""``mpeg4fa info faps|visemes|expressions|fdps|fapus [--json]``: the reference tables."""

from __future__ import annotations

import argparse
import json

from rich.console import Console
from rich.table import Table

from mpeg4fa.errors import UnknownNameError
from mpeg4fa.fap.tables import EXPRESSIONS, FAPS, VISEMES
from mpeg4fa.fdp.points import FEATURE_POINTS

__all__ = ["FAPU_DEFINITIONS", "register", "run", "table_rows"]

# Definitions of §7 (facts): what each distance FAPU measures on the neutral face.
FAPU_DEFINITIONS = (
    ("IRISD", "IRISD0 = 3.1.y - 3.3.y (iris diameter: upper to lower eyelid)", 1 / 1024),
    ("ES", "ES0 = 3.5.x - 3.6.x (eye separation: pupil centres)", 1 / 1024),
    ("ENS", "ENS0 = 3.5.y - 9.15.y (eye to nose separation)", 1 / 1024),
    ("MNS", "MNS0 = 9.15.y - 2.2.y (mouth to nose separation)", 1 / 1024),
    ("MW", "MW0 = 8.3.x - 8.4.x (mouth width: outer lip corners)", 1 / 1024),
    ("AU", "angle unit", 1e-5),
)


def table_rows(name: str) -> list[dict]:
    """The rows of table ``name`` as JSON-ready dicts."""
    if name == "faps":
        return [{
            "number": f.number, "name": f.name, "description": f.description,
            "unit": f.unit, "bidirectional": f.bidirectional, "direction": f.direction,
            "group": f.group, "feature_point": f.feature_point, "quant_step": f.quant_step,
            # FAP 1/2 have no min/max tables: their sub-field ranges are in `info visemes`.
            **({"i_min": None, "i_max": None, "p_min": None, "p_max": None} if f.high_level
               else {"i_min": -f.i_max, "i_max": f.i_max, "p_min": -f.p_max, "p_max": f.p_max}),
        } for f in FAPS]
    if name == "visemes":
        return [{"number": v.number, "name": v.name, "phonemes": list(v.phonemes),
                 "examples": list(v.examples)} for v in VISEMES]
    if name == "expressions":
        return [{"number": e.number, "name": e.name, "description": e.description}
                for e in EXPRESSIONS]
    if name == "fdps":
        return [{"label": p.label, "group": p.group, "index": p.index, "name": p.name,
                 "region": p.region, "named": p.named, "faps": list(p.faps)}
                for p in FEATURE_POINTS]
    if name == "fapus":
        return [{"name": n, "definition": d, "unit": "1e-5 rad" if n == "AU" else
                 f"{n}0/1024", "scale": s,
                 "faps": [f.number for f in FAPS if f.unit == n]}
                for n, d, s in FAPU_DEFINITIONS]
    raise UnknownNameError(name)


def run(args: argparse.Namespace) -> int:
    rows = table_rows(args.table)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    table = Table(title=f"MPEG-4 {args.table}")
    for key in rows[0]:
        table.add_column(key)
    for row in rows:
        table.add_row(*("" if v is None else ", ".join(map(str, v)) if isinstance(v, list)
                        else str(v) for v in row.values()))
    Console().print(table)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info")
    p.add_argument("table", choices=["faps", "visemes", "expressions", "fdps", "fapus"])
    p.add_argument("--json", action="store_true", help="JSON instead of a table")
    p.set_defaults(func=run)
