"""Start-up wall time of the command line (issue #15 item 3): ``mpeg4fa --help`` and
``inspect``/``decode``/``encode`` of a small ``.fba`` and ``.fap``, each as a fresh process
(the console script), numba's cache warm (one untimed run of each first). Target: ≤ 0.3 s.

Inputs: the conformance suite's ``crystal_emotion.fba`` (a third-party sequence coded by us)
and the third-party ``crystal/basic_emotion.fap``. Reported: the median of ``--repeat`` runs,
wall and CPU (user + system) time, and the same for a bare ``python -c pass`` (the
interpreter's own floor on this machine at the time).

Run: ``.venv/bin/python benchmarks/startup.py [--repeat N] [--json]``.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.conformance import DEFAULT_DIR  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FBA = DEFAULT_DIR / "streams" / "crystal_emotion.fba"
FAP = ROOT / "tests" / "data" / "third_party" / "fap" / "crystal" / "basic_emotion.fap"
TARGET_S = 0.3


def _run(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of ``cmd``; CPU time says what the
    process itself costs when the machine is shared."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def commands(out: Path) -> dict[str, list[str]]:
    exe = shutil.which("mpeg4fa", path=str(Path(sys.executable).parent)) or "mpeg4fa"
    return {
        "python -c pass (floor)": [sys.executable, "-c", "pass"],
        "mpeg4fa --help": [exe, "--help"],
        "mpeg4fa inspect small.fba": [exe, "inspect", str(FBA)],
        "mpeg4fa inspect small.fap": [exe, "inspect", str(FAP)],
        "mpeg4fa decode small.fba -o x.fap": [exe, "decode", str(FBA), "-o", str(out / "x.fap")],
        "mpeg4fa encode small.fap -o x.fba": [exe, "encode", str(FAP), "-o", str(out / "x.fba")],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = parser.parse_args()
    rows, data = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, cmd in commands(Path(tmp)).items():
            _run(cmd)  # warm: numba's cache, the OS file cache
            runs = [_run(cmd) for _ in range(args.repeat)]
            wall = statistics.median(w for w, _ in runs)
            cpu = statistics.median(c for _, c in runs)
            floor = label.endswith("(floor)")
            verdict = "" if floor else ("meets" if wall <= TARGET_S else "misses")
            rows.append([label, round(wall, 3), round(min(w for w, _ in runs), 3),
                         round(cpu, 3), verdict])
            data[label] = {"median_wall_s": wall, "median_cpu_s": cpu}
    columns = ["command", "median wall s", "min wall s", "median CPU s",
               f"wall target ≤ {TARGET_S} s"]
    if args.json:
        _report.emit_json(data)
    else:
        _report.print_table("start-up wall time", columns, rows)
    _report.update_section("startup", "### Start-up (issue #15 item 3)\n\n"
                           f"Fresh processes, numba's cache warm, median of {args.repeat} "
                           f"runs; inputs `{FBA.name}` ({FBA.stat().st_size} B) and "
                           f"`{FAP.name}` ({FAP.stat().st_size} B).\n\n"
                           + _report.markdown_table(columns, rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
