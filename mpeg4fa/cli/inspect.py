"""``mpeg4fa inspect FILE [--show-frames] [--json]``: describe a file, like ffprobe.

The format is detected from the file's bytes (``mpeg4fa.probe``); every format module
supplies the description as a dict, printed here as JSON (full precision, the probers'
units: seconds, bytes, bit/s, Hz) or as a readable summary (units written out, numbers
rounded; a table that would not fit the terminal becomes one wrapped line per row).
"""

from __future__ import annotations

import argparse
import json
import textwrap
from collections.abc import Callable

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from mpeg4fa.probe import probe

__all__ = ["UNITS", "register", "run", "text"]


def _seconds(v: float) -> str:
    return f"{v:.3f} s"


def _hertz(v: float) -> str:
    return f"{v:g} Hz"


def _bytes(v: float) -> str:
    return f"{v} bytes"


#: How the summary writes the probers' numbers, by key (the same key means the same unit
#: in every prober: bit/s, seconds, Hz, bytes).
UNITS: dict[str, Callable[[float], str]] = {
    "bitrate": lambda v: f"{v / 1000:.2f} kbit/s",
    "duration": _seconds, "pts": _seconds, "send_time": _seconds,
    "frame_rate": lambda v: f"{v:g} fps",
    "rate": _hertz, "sample_rate": _hertz,
    "size": _bytes, "packet_size": _bytes,
    "valid_fraction": lambda v: f"{100 * v:.1f} %",
}


def _scalar(v: object) -> bool:
    return isinstance(v, (str, int, float, bool)) or v is None


def text(key: str, value: object) -> str:
    """One value as the summary shows it: with its unit, floats to 4 significant digits,
    lists and records as compact JSON."""
    if isinstance(value, bool) or value is None:
        return "" if value is None else str(value).lower()
    if isinstance(value, (int, float)) and key in UNITS:
        return UNITS[key](value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if _scalar(value):
        return str(value)
    return json.dumps(value, separators=(", ", ": "))


def _rows(console: Console, key: str, rows: list[dict]) -> None:
    """A list of records: a table if it fits the console, else one wrapped line per row."""
    cols = list(dict.fromkeys(k for row in rows for k in row))
    cells = [[text(c, row[c]) if c in row else "" for c in cols] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(cols)]
    if sum(widths) + 3 * len(cols) + 1 <= console.width:  # cells, padding and rules
        table = Table(title=key)
        for c in cols:
            table.add_column(c, no_wrap=True)
        for r in cells:
            table.add_row(*map(escape, r))
        console.print(table)
        return
    console.print(f"[bold]{escape(key)}[/bold]:")
    for i, row in enumerate(rows):
        label = row.get("index", i)
        body = ", ".join(f"{k}={text(k, v)}" for k, v in row.items() if k != "index")
        console.print(escape(textwrap.fill(f"{label}: {body}", console.width,
                                           initial_indent="  ", subsequent_indent="     ")),
                      soft_wrap=True)


def _print_summary(info: dict) -> None:
    console = Console()
    for key, value in info.items():
        if _scalar(value):
            console.print(f"[bold]{escape(key)}[/bold]: {escape(text(key, value))}")
        elif isinstance(value, list) and all(_scalar(v) for v in value):
            console.print(f"[bold]{escape(key)}[/bold]: "
                          + escape(" ".join(text(key, v) for v in value) or "none"))
    for key, value in info.items():
        if isinstance(value, dict) and value and all(_scalar(v) for v in value.values()):
            console.print(f"[bold]{escape(key)}[/bold]: "
                          + escape(", ".join(f"{k}={text(k, v)}" for k, v in value.items())))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            _rows(console, key, value)


def run(args: argparse.Namespace) -> int:
    info = probe(args.file, args.show_frames)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        _print_summary(info)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("inspect")
    p.add_argument("file")
    p.add_argument("--show-frames", action="store_true", help="list every frame / packet")
    p.add_argument("--json", action="store_true",
                   help="print JSON (full precision; seconds, bytes, bit/s, Hz)")
    p.set_defaults(func=run)
