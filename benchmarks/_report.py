"""Shared output for the benchmark scripts: a rich table on stdout, JSON on request, and
one marked section per benchmark in ``docs/benchmarks.md``."""

from __future__ import annotations

import json
import platform
import re
import sys
import time
from collections.abc import Callable
from datetime import date
from pathlib import Path

from rich.console import Console
from rich.table import Table

BENCHMARKS_MD = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"


def best_cpu(fn: Callable[[], object], repeat: int = 3) -> float:
    """Least CPU seconds of ``repeat`` calls of ``fn``: the code is single-threaded, and CPU
    time is what one core spends even when other processes share the machine."""
    best = float("inf")
    for _ in range(repeat):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best


def machine() -> str:
    """One line naming the machine and Python the numbers were measured on."""
    return f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}"


def print_table(title: str, columns: list[str], rows: list[list[object]]) -> None:
    """Print ``rows`` as a rich table."""
    table = Table(title=title)
    for col in columns:
        table.add_column(col)
    for row in rows:
        table.add_row(*(f"{c:.4g}" if isinstance(c, float) else str(c) for c in row))
    Console().print(table)


def markdown_table(columns: list[str], rows: list[list[object]]) -> str:
    """``rows`` as a GitHub markdown table."""
    def cell(c: object) -> str:
        return f"{c:.4g}" if isinstance(c, float) else str(c)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def update_section(name: str, markdown: str) -> None:
    """Replace (or append) the section ``name`` of docs/benchmarks.md, stamped with today."""
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    body = f"{begin}\n_Measured {date.today().isoformat()} on {machine()}._\n\n{markdown}\n{end}"
    text = BENCHMARKS_MD.read_text() if BENCHMARKS_MD.exists() else "# Benchmarks\n"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: body, text) if pattern.search(text) else \
        text.rstrip() + "\n\n" + body + "\n"
    BENCHMARKS_MD.write_text(text)


def emit_json(data: dict) -> None:
    """Print ``data`` as JSON on stdout."""
    json.dump(data, sys.stdout, indent=2)
    sys.stdout.write("\n")
