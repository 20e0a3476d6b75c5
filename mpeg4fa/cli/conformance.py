"""``mpeg4fa conformance [DIR] [--json]``: run a conformance manifest against the
installed library; prints a pass/fail table and how many checks ran, exits 1 if any entry
fails (a check that could not run, e.g. for a missing source file, fails its entry).

DIR defaults to the repository's ``conformance/`` suite; ``shared/data/fba/visage-ref``
(the reference-codec streams) is another valid DIR.
"""

from __future__ import annotations

import argparse
import json

from rich.console import Console
from rich.table import Table

from mpeg4fa.cli._common import progress_updates

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("conformance")
    p.add_argument("directory", nargs="?", default=None,
                   help="directory with manifest.json (default: the bundled suite)")
    p.add_argument("--json", action="store_true", help="print results as JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _mark(passed: bool | None) -> str:
    return "pass" if passed else "NOT RUN" if passed is None else "FAIL"


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.conformance import DEFAULT_DIR, Summary, run_conformance

    directory = args.directory or DEFAULT_DIR
    with progress_updates(args.quiet, "conformance") as progress:
        results = run_conformance(directory, progress)
    failed = [r for r in results if not r.passed]
    summary = Summary.of(results)
    if args.json:
        print(json.dumps({
            "directory": str(directory), "entries": len(results),
            "passed": len(results) - len(failed), "failed": len(failed),
            "checks": summary.checks, "checks_run": summary.checks_run,
            "checks_passed": summary.checks_passed, "checks_failed": summary.checks_failed,
            "checks_not_run": summary.checks_not_run,
            "results": [{"name": r.name, "kind": r.kind, "passed": r.passed,
                         "checks": [vars(c) for c in r.checks]} for r in results]}, indent=2))
    else:
        table = Table(title=f"conformance: {directory}")
        for col in ("entry", "kind", "result", "checks"):
            table.add_column(col)
        for r in results:
            detail = ", ".join(f"{c.label} {_mark(c.passed)}" for c in r.checks)
            table.add_row(r.name, r.kind, "pass" if r.passed else "[red]FAIL[/red]", detail)
        console = Console()
        console.print(table)
        console.print(summary.line())
        for r in failed:
            for c in r.checks:
                if c.passed is not True:
                    console.print(f"[red]{r.name}[/red] {c.label} {_mark(c.passed)}: "
                                  f"{c.detail}")
            if not r.checks:
                console.print(f"[red]{r.name}[/red]: no check ran")
    return 1 if failed else 0
