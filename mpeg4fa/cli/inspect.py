"""``mpeg4fa inspect FILE [--show-frames] [--json]``: describe a file, like ffprobe.

The format is detected from the file's bytes (``mpeg4fa.probe``); every format module
supplies the description as a dict, printed here as JSON or as a readable summary.
"""

from __future__ import annotations

import argparse
import json

from rich.console import Console
from rich.table import Table

from mpeg4fa.probe import probe


def _scalar(v: object) -> bool:
    return isinstance(v, (str, int, float, bool)) or v is None


def _print_summary(info: dict) -> None:
    console = Console()
    for key, value in info.items():
        if _scalar(value):
            console.print(f"[bold]{key}[/bold]: {value}")
        elif isinstance(value, list) and all(_scalar(v) for v in value):
            console.print(f"[bold]{key}[/bold]: {' '.join(map(str, value))}")
    for key, value in info.items():
        if isinstance(value, dict) and value and all(_scalar(v) for v in value.values()):
            console.print(f"[bold]{key}[/bold]: " + ", ".join(f"{k}={v}"
                                                              for k, v in value.items()))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            table = Table(title=key)
            cols = list(dict.fromkeys(k for row in value for k in row))
            for c in cols:
                table.add_column(c)
            for row in value:
                table.add_row(*(json.dumps(row.get(c)) if not _scalar(row.get(c))
                                else str(row.get(c, "")) for c in cols))
            console.print(table)


def run(args: argparse.Namespace) -> int:
    info = probe(args.file, args.show_frames)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        _print_summary(info)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("inspect", help="describe a .fap/.fba/.vrt/.asf/.c3d file (like ffprobe)")
    p.add_argument("file")
    p.add_argument("--show-frames", action="store_true", help="list every frame / packet")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)
