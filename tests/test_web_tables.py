"""The browser player's own copies of the Python tables (issue #20): the codec ids of the
VRT stream info, the FAP codec of each FBA ``coding_type``, the start codes and signatures
it checks. Each constant is read out of the player's JavaScript module by Node itself (the
modules are plain ES modules, no build step) and compared with the table the Python side
writes with, so that a codec added or renumbered in Python fails here until the player
knows it."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

import mpeg4fa.web
from mpeg4fa.container.vrt.packets import (
    MAGIC,
    SPEECH_CODEC_NAMES,
    SYNC,
    VERSIONS,
    EndPacket,
    MediaPacket,
    StreamInfo,
)
from mpeg4fa.fap.codecs import fap_codecs
from mpeg4fa.fap.fba.syntax import END_CODES, OBJECT_START_CODES, PLANE_START_CODES
from mpeg4fa.speech.track import G723_SIZES

JS = Path(mpeg4fa.web.__file__).parent / "static" / "js"


def js_exports(module: str, names: list[str]) -> dict:
    """The exported constants ``names`` of ``static/js/<module>``, as JSON, from Node."""
    node = shutil.which("node")
    assert node is not None, "node (Debian nodejs) runs the player's modules in the tests"
    script = (f"import * as m from {json.dumps((JS / module).as_uri())};"
              f"console.log(JSON.stringify(Object.fromEntries({json.dumps(names)}"
              ".map((n) => [n, m[n]]))));")
    out = subprocess.run([node, "--input-type=module", "-e", script], capture_output=True,
                         text=True, timeout=60, check=True)
    return json.loads(out.stdout)


def keyed(table: dict) -> dict[int, str]:
    return {int(k): v for k, v in table.items()}


def test_vrt_codec_ids_are_the_python_tables():
    js = js_exports("vrt.js", ["FAP_CODECS", "SPEECH_CODECS"])
    assert keyed(js["FAP_CODECS"]) == {c.id: c.name for c in fap_codecs().values()}
    assert keyed(js["SPEECH_CODECS"]) == SPEECH_CODEC_NAMES


def test_fba_modes_are_the_codec_tables_coding_types():
    js = js_exports("fba.js", ["FBA_MODES", "FBA_OBJECT_START", "FBA_PLANE_START", "FBA_END"])
    assert keyed(js["FBA_MODES"]) == {c.coding_type: c.name for c in fap_codecs().values()
                                      if c.coding_type is not None}
    assert js["FBA_OBJECT_START"] == list(OBJECT_START_CODES)
    assert js["FBA_PLANE_START"] == list(PLANE_START_CODES)
    assert [js["FBA_END"]] == list(END_CODES)


@pytest.mark.parametrize("name, expected", [
    ("MAGIC", list(MAGIC)), ("VERSIONS", list(VERSIONS)), ("SYNC0", SYNC[0]), ("SYNC1", SYNC[1]),
    ("T_INFO", StreamInfo.TYPE), ("T_MEDIA", MediaPacket.TYPE), ("T_END", EndPacket.TYPE),
    ("G723_SIZES", list(G723_SIZES)),
])
def test_vrt_constants_are_the_python_ones(name, expected):
    # module-private constants: read from the source text, which Node parses as a literal
    source = (JS / "vrt.js").read_text(encoding="utf-8")
    line = next(x for x in source.splitlines() if x.startswith(f"const {name} = "))
    literal = line.split("=", 1)[1].split(";", 1)[0]
    node = shutil.which("node")
    assert node is not None
    out = subprocess.run([node, "-e", f"console.log(JSON.stringify({literal}))"],
                         capture_output=True, text=True, timeout=60, check=True)
    assert json.loads(out.stdout) == expected
