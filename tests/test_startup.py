"""An instant start (issue #15 item 3): the container readers, ``mpeg4fa inspect`` and the
parser behind ``mpeg4fa --help`` import no heavy library. Checked in a fresh interpreter
through ``sys.modules``; the times are measured by ``benchmarks/startup.py``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy.signal", "av", "numba", "pocketsphinx", "aiohttp", "matplotlib")


def _loaded(code: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport json, sys\n"
         f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"],
        capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("modules", ["mpeg4fa.container.vrt", "mpeg4fa.cli.inspect",
                                     "mpeg4fa.container.asf", "mpeg4fa.fap.codecs"])
def test_import_pulls_in_no_heavy_library(modules):
    assert _loaded(f"import {modules}") == []


def test_help_parser_pulls_in_no_heavy_library():
    """``mpeg4fa --help`` registers every sub-command."""
    assert _loaded("from mpeg4fa.cli import build_parser\nbuild_parser([])") == []


def test_the_check_sees_a_heavy_import():
    assert _loaded("import mpeg4fa.speech.codecs") == ["scipy.signal", "av"]
