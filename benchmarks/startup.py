"""Start-up wall time of the command line (issue #15 item 3): ``mpeg4fa --help`` and
``inspect``/``decode``/``encode`` of a small ``.fba`` and ``.fap``, each as a fresh process
(the console script), numba's cache and the bytecode cache warm (one untimed run of each
first). Target: ≤ 0.3 s.

Inputs: the conformance suite's ``crystal_emotion.fba`` (a third-party sequence coded by us)
and the third-party ``crystal/basic_emotion.fap``. Reported: the median of ``--repeat`` runs,
wall and CPU (user + system) time, and the same for a bare ``python -c pass`` (the
interpreter's own floor on this machine at the time).

``--kernels`` measures what the arithmetic coder's switch (``mpeg4fa._kernels``,
``arithmetic.SWITCH``) is set by: the CPU cost of one coded symbol in plain Python and in
numba (warm), and numba's fixed cost in a fresh process (import + cached kernels loaded),
fitted on synthetic talks (``fap.synthetic.talking_head``); the break-even symbol count is
the threshold. It is then checked on data it was not fitted on: the 45 VisageSDK streams
(decode), their 15 input ``.fap`` files (encode) and the suite's two longest streams
(decode and encode): which mode the threshold picks, and what that costs against the
faster one.

Run: ``.venv/bin/python benchmarks/startup.py [--repeat N] [--json] [--kernels]``.
"""

from __future__ import annotations

import argparse
import json
import os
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

from mpeg4fa import _kernels  # noqa: E402
from mpeg4fa.conformance import DEFAULT_DIR  # noqa: E402
from mpeg4fa.fap import synthetic  # noqa: E402
from mpeg4fa.fap.fapfile import read_fap  # noqa: E402
from mpeg4fa.fap.fba import arithmetic  # noqa: E402
from mpeg4fa.fap.fba.decoder import decode_fba  # noqa: E402
from mpeg4fa.fap.fba.encoder import encode_fba  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FBA = DEFAULT_DIR / "streams" / "crystal_emotion.fba"
#: Frames of the synthetic talk past the switch's threshold (14 symbols a frame).
LONG_TALK_FRAMES = 12_000
VISAGE = ROOT / "tests" / "data" / "third_party" / "fba" / "visage-ref"
FAP = ROOT / "tests" / "data" / "third_party" / "fap" / "crystal" / "basic_emotion.fap"
TARGET_S = 0.3


#: The children run as an installed package does: with its bytecode cached. ``pip install``
#: compiles ``.pyc`` files at install time and an editable checkout writes them on first
#: import, unless ``PYTHONDONTWRITEBYTECODE`` is set (as it is in some CI and sandbox
#: shells: then every run recompiles our modules, about 0.07 s). The cache goes to a
#: temporary ``PYTHONPYCACHEPREFIX`` so the checkout is not touched.
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _run(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of ``cmd``; CPU time says what the
    process itself costs when the machine is shared."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=CHILD_ENV)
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
        f"mpeg4fa decode talk.fba -o x.fap ({LONG_TALK_FRAMES} frames: numba)":
            [exe, "decode", str(out / "talk.fba"), "-o", str(out / "y.fap")],
    }


def _symbols(fn) -> int:
    """Arithmetic-coded symbols ``fn`` codes (counted by the switch in plain Python)."""
    with _kernels.forced("python"):
        before = arithmetic.SWITCH.spent
        fn()
        return arithmetic.SWITCH.spent - before


def _costs(fn) -> tuple[int, float, float]:
    """(symbols, plain-Python CPU s, numba CPU s warm) of ``fn``."""
    n = _symbols(fn)
    with _kernels.forced("python"):
        py = _report.best_cpu(fn)
    with _kernels.forced("numba"):
        fn()  # compile or load the kernels
        nb = _report.best_cpu(fn)
    return n, py, nb


NUMBA_LOAD = """
import resource, sys
from mpeg4fa import _kernels
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import encode_fba
from mpeg4fa.fap.synthetic import talking_head
seq = talking_head(2)
with _kernels.forced(sys.argv[1]):
    decode_fba(encode_fba(seq))
"""


def numba_fixed_cost(repeat: int) -> float:
    """CPU s a fresh process spends on numba (import, kernels loaded from the cache): the
    same tiny encode + decode with numba minus with plain Python, medians."""
    def child(mode: str) -> float:
        return statistics.median(_run([sys.executable, "-c", NUMBA_LOAD, mode])[1]
                                 for _ in range(repeat))

    child("numba")  # the cache is warm from here on
    return child("numba") - child("python")


def kernels_section(repeat: int) -> tuple[str, dict]:
    """Fit the threshold on synthetic talks, check it on the VisageSDK files."""
    fixed = numba_fixed_cost(repeat)
    fit_rows, rates = [], {"decode": [], "encode": []}
    for n_frames in (100, 400, 1600):
        seq = synthetic.talking_head(n_frames, seed=n_frames)
        data = encode_fba(seq)
        for what, fn in (("decode", lambda d=data: decode_fba(d)),
                         ("encode", lambda s=seq: encode_fba(s))):
            n, py, nb = _costs(fn)
            rates[what].append(((py - nb) / n, py / n, nb / n))
            fit_rows.append([f"talking_head({n_frames}) {what}", n, round(py * 1e3, 1),
                             round(nb * 1e3, 1), round(1e6 * py / n, 2), round(1e6 * nb / n, 3)])
    saving = {w: statistics.median(r[0] for r in v) for w, v in rates.items()}
    breakeven = {w: fixed / saving[w] for w in saving}
    threshold = arithmetic.SWITCH.threshold
    check_rows, right, worst = [], 0, 0.0
    cases = [(e["fba"], "decode", lambda p=VISAGE / e["fba"]: decode_fba(p.read_bytes()))
             for e in _entries()]
    third_party = ROOT / "tests" / "data" / "third_party"
    inputs = {i: read_fap(third_party / i) for i in sorted({e["input"] for e in _entries()})}
    cases += [(Path(i).name, "encode", lambda s=seq: encode_fba(s)) for i, seq in inputs.items()]
    # longer streams of the conformance suite (3000 frames of 3 FAPs, 300 of 68), and a
    # synthetic talk past the threshold (another seed and length than the fit's)
    for name in ("long.fba", "all68_q1.fba"):
        data = (DEFAULT_DIR / "streams" / name).read_bytes()
        seq = decode_fba(data).sequence
        cases += [(name, "decode", lambda d=data: decode_fba(d)),
                  (name, "encode", lambda s=seq: encode_fba(s))]
    long_talk = encode_fba(synthetic.talking_head(LONG_TALK_FRAMES, seed=7))
    cases.append((f"talking_head({LONG_TALK_FRAMES}, seed 7)", "decode",
                  lambda: decode_fba(long_talk)))
    for name, what, fn in cases:
        n, py, nb = _costs(fn)
        numba_total = nb + fixed
        picked = "python" if n <= threshold else "numba"
        best = "python" if py <= numba_total else "numba"
        loss = (py if picked == "python" else numba_total) - min(py, numba_total)
        right += picked == best
        worst = max(worst, loss)
        check_rows.append([f"{name} {what}", n, round(py * 1e3, 1), round(numba_total * 1e3, 1),
                           picked, round(loss * 1e3, 1)])
    columns_fit = ["fit: input", "symbols", "Python CPU ms", "numba CPU ms (warm)",
                   "Python µs/symbol", "numba µs/symbol"]
    columns_check = ["held out: file", "symbols", "Python CPU ms", "numba CPU ms + fixed",
                     f"picked (threshold {threshold})", "loss vs faster, ms"]
    text = ("### The arithmetic coder's switch: plain Python or numba\n\n"
            f"numba's fixed cost in a fresh process (import + cached kernels): "
            f"**{fixed * 1e3:.0f} ms CPU** (median of {repeat}). Saving of numba per "
            f"symbol (median of the fit rows): decode {saving['decode'] * 1e6:.2f} µs, "
            f"encode {saving['encode'] * 1e6:.2f} µs → break-even at "
            f"{breakeven['decode']:.0f} (decode) and {breakeven['encode']:.0f} (encode) "
            f"symbols; the switch's threshold is {threshold} symbols.\n\n"
            + _report.markdown_table(columns_fit, fit_rows)
            + f"\n\nHeld out (not used for the fit): the threshold picks the faster mode for "
            f"**{right} of {len(cases)}** files; the worst loss against the faster mode is "
            f"{worst * 1e3:.1f} ms CPU.\n\n"
            + _report.markdown_table(columns_check, check_rows) + "\n")
    _report.print_table("kernel switch: fit", columns_fit, fit_rows)
    _report.print_table("kernel switch: held out", columns_check, check_rows)
    return text, {"fixed_s": fixed, "saving_s_per_symbol": saving, "breakeven": breakeven,
                  "threshold": threshold, "picked_faster": right, "cases": len(cases),
                  "worst_loss_s": worst}


def _entries() -> list[dict]:
    return json.loads((VISAGE / "manifest.json").read_text())["entries"]


def verdict_line(rows: list[list]) -> str:
    """The verdict line: the targeted commands by median wall time, and by least CPU time
    (what a command costs when it has a core to itself)."""
    targeted = [r for r in rows if r[-1]]
    wall = sum(r[-1] == "meets" for r in targeted)
    cpu = sum(r[4] <= TARGET_S for r in targeted)
    return (f"Verdict: {wall} of {len(targeted)} targeted commands meet ≤ {TARGET_S} s by "
            f"median wall time on this run; {cpu} of {len(targeted)} need ≤ {TARGET_S} s of "
            f"CPU (least of the runs). None of them imports numba, scipy.signal or PyAV "
            f"(tests/test_startup.py); `mpeg4fa --help` imports no numpy either. What the "
            f"CPU time of the file commands goes to (cProfile, `python -X importtime`): "
            f"about half is numpy's import (the FAP records are numpy arrays), then rich "
            f"(`inspect`'s output), the modules' dataclasses and the interpreter itself; "
            f"coding a short stream in plain Python is a few tens of ms (the kernel-switch "
            f"section). The long stream is past the switch's threshold, so it pays for "
            f"numba's import and decodes the rest compiled.")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--kernels", action="store_true",
                        help="also measure the arithmetic coder's plain-Python/numba switch")
    args = parser.parse_args()
    rows, data = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        CHILD_ENV["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        (Path(tmp) / "talk.fba").write_bytes(
            encode_fba(synthetic.talking_head(LONG_TALK_FRAMES, seed=7)))
        for label, cmd in commands(Path(tmp)).items():
            _run(cmd)  # warm: numba's cache, the OS file cache
            runs = [_run(cmd) for _ in range(args.repeat)]
            walls, cpus = [w for w, _ in runs], [c for _, c in runs]
            # no target for the interpreter's floor and the long stream (labels with "(")
            verdict = "" if "(" in label else (
                "meets" if statistics.median(walls) <= TARGET_S else "misses")
            rows.append([label, round(statistics.median(walls), 3), round(min(walls), 3),
                         round(statistics.median(cpus), 3), round(min(cpus), 3), verdict])
            data[label] = {"median_wall_s": statistics.median(walls), "min_wall_s": min(walls),
                           "median_cpu_s": statistics.median(cpus), "min_cpu_s": min(cpus)}
    columns = ["command", "median wall s", "min wall s", "median CPU s", "min CPU s",
               f"median wall ≤ {TARGET_S} s"]
    if args.kernels:
        text, data["kernels"] = kernels_section(args.repeat)
        _report.update_section("startup-kernels", text)
    if args.json:
        _report.emit_json(data)
    else:
        _report.print_table("start-up wall time", columns, rows)
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    _report.update_section("startup", "### Start-up (issue #15 item 3)\n\n"
                           f"Fresh processes, numba's cache warm, {args.repeat} runs each; "
                           "bytecode cached as after `pip install` (the children run without "
                           "`PYTHONDONTWRITEBYTECODE`); "
                           f"inputs `{FBA.name}` ({FBA.stat().st_size} B) and "
                           f"`{FAP.name}` ({FAP.stat().st_size} B). Load average when "
                           f"run: {load} (1, 5, 15 min) on {os.cpu_count()} cores: on a "
                           "shared machine wall time is mostly waiting for a core, CPU time "
                           "is what the command itself costs.\n\n"
                           + _report.markdown_table(columns, rows) + "\n\n" + verdict_line(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
