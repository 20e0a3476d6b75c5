"""An instant start (issue #15 item 3): the container readers, ``mpeg4fa inspect`` and the
parser behind ``mpeg4fa --help`` import no heavy library, and neither do ``inspect``,
``decode`` and ``encode`` of short ``.fba``/``.fap`` files (the arithmetic coder runs as
plain Python below its threshold, ``mpeg4fa._kernels``). Checked in a fresh interpreter
through ``sys.modules``; the times are measured by ``benchmarks/startup.py``."""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import mpeg4fa.cli
from mpeg4fa.cli import COMMANDS
from mpeg4fa.conformance import DEFAULT_DIR

HEAVY = ("scipy.signal", "av", "numba", "pocketsphinx", "aiohttp", "matplotlib")
DATA = Path(__file__).resolve().parent / "data" / "third_party"
#: Short files the project did not write (VisageSDK's largest stream, 6.3 kB; the crystal
#: and Xface .fap files), and the suite's DCT stream.
FBA = DATA / "fba" / "visage-ref" / "xface_hate.q8.fba"
FAP = DATA / "fap" / "crystal" / "basic_emotion.fap"
FAP_XFACE = DATA / "fap" / "xface" / "anger.fap"
DCT = DEFAULT_DIR / "dct" / "dct_talk_q4.fba"


def _loaded(code: str, modules: tuple[str, ...] = HEAVY) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport json, sys\n"
         f"print(json.dumps([m for m in {modules!r} if m in sys.modules]))"],
        capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _command(argv: list[str]) -> str:
    """Code that runs ``mpeg4fa ARGV`` in-process and fails unless it succeeds."""
    return (f"from mpeg4fa.cli import main\ntry:\n    code = main({argv!r})\n"
            "except SystemExit as exc:\n    code = exc.code\nassert code == 0, code")


@pytest.mark.parametrize("modules", ["mpeg4fa.container.vrt", "mpeg4fa.cli.inspect",
                                     "mpeg4fa.container.asf", "mpeg4fa.fap.codecs",
                                     "mpeg4fa.fap.fba.decoder", "mpeg4fa.fap.fba.encoder"])
def test_import_pulls_in_no_heavy_library(modules):
    assert _loaded(f"import {modules}") == []


def test_help_pulls_in_no_heavy_library_nor_numpy():
    """``mpeg4fa --help`` lists the commands from ``COMMANDS``: no command module, no numpy."""
    code = (_command(["--help"])
            + "\nassert not [m for m in sys.modules if m.startswith('mpeg4fa.cli.')]")
    assert _loaded("import sys\n" + code, HEAVY + ("numpy",)) == []


@pytest.mark.parametrize("argv", [
    ["inspect", str(FBA)], ["inspect", str(FAP)], ["inspect", str(DCT)],
    ["inspect", "--show-frames", str(FBA)], ["decode", str(FBA), "-o", "{out}/x.fap"],
    ["decode", str(DCT), "-o", "{out}/x.fap"], ["encode", str(FAP), "-o", "{out}/x.fba"],
    ["encode", str(FAP_XFACE), "-o", "{out}/x.fba"],
    ["encode", str(FAP), "--mode", "dct", "-o", "{out}/x.fba"],
], ids=lambda a: " ".join(Path(x).name for x in a))
def test_short_file_commands_pull_in_no_heavy_library(argv, tmp_path):
    argv = [a.format(out=tmp_path) for a in argv]
    assert _loaded(_command(argv)) == []
    if "-o" in argv:
        assert Path(argv[-1]).stat().st_size > 0


def test_commands_table_lists_every_command_module():
    modules = {m.name for m in pkgutil.iter_modules(mpeg4fa.cli.__path__)
               if not m.name.startswith("_")}
    assert set(COMMANDS) == modules


def test_help_lists_every_command_with_its_summary(capsys):
    with pytest.raises(SystemExit) as exit_:
        mpeg4fa.cli.main(["--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for name, summary in COMMANDS.items():
        assert f"{name} {summary}" in text


def test_help_after_an_option_still_lists_every_command(capsys):
    with pytest.raises(SystemExit):
        mpeg4fa.cli.main(["-h", "encode"])
    text = capsys.readouterr().out
    assert all(name in text for name in COMMANDS)


def test_the_check_sees_a_heavy_import():
    assert _loaded("import mpeg4fa.speech.codecs") == ["scipy.signal", "av"]


def _threads_after(argv: list[str], env: dict[str, str]) -> int:
    """Threads of a fresh process after ``mpeg4fa ARGV`` ran in it (numpy imported)."""
    code = _command(argv) + "\nimport os\nprint(len(os.listdir('/proc/self/task')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env)
    return int(out.stdout.strip().splitlines()[-1])


def test_command_line_runs_openblas_on_one_thread_unless_told():
    """numpy's OpenBLAS would start a thread per core at import; the command line starts
    none, and a user's own ``OPENBLAS_NUM_THREADS`` still wins."""
    import os
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    assert _threads_after(["inspect", str(FBA)], env) == 1
    if (os.cpu_count() or 1) > 1:
        assert _threads_after(["inspect", str(FBA)],
                              env | {"OPENBLAS_NUM_THREADS": "2"}) == 2
