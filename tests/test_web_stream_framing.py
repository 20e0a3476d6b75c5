"""The browser player plays a FAP track carried as it was given (stream framing,
docs/formats/vrt.md): a reference stream without plane start codes and one of ours with
start codes before intra frames only, muxed by ``mpeg4fa mux``, decode in the page to the
Python decoder's frames."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mpeg4fa.cli import main
from mpeg4fa.container.vrt import read_vrt
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.web.browser import Browser
from mpeg4fa.web.server import ServerThread

REF = Path(__file__).resolve().parent / "data" / "third_party" / "fba" / "visage-ref"


@pytest.fixture(scope="module")
def talks(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("stream-talks")
    streams = {"visage": root / "visage.fba", "ours": root / "ours.fba"}
    shutil.copy(REF / "synth_talk.q8.fba", streams["visage"])
    assert main(["encode", str(REF / "inputs" / "synth_talk.fap"), "-o", str(streams["ours"]),
                 "--quant", "1", "--intra", "40"]) == 0
    for name, path in streams.items():
        assert main(["mux", "--faps", str(path), "-o", str(root / f"{name}.vrt")]) == 0
        assert read_vrt(root / f"{name}.vrt").talk.faps.framing == "stream"
    return streams


@pytest.fixture(scope="module")
def page(talks):
    with ServerThread(next(iter(talks.values())).parent) as server, \
            Browser(400, 400) as browser:
        browser.driver.get(server.url + "/")
        browser.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                          "return true;")
        yield browser


@pytest.mark.parametrize("name", ["visage", "ours"])
def test_player_decodes_a_stream_framed_track(page, talks, name):
    want = decode_fba(talks[name].read_bytes()).sequence
    got = page.run_async("""
      const p = window.mpeg4fa.player;
      const stats = await p.load(`/talks/${arguments[0]}.vrt`, { autoplay: false });
      return { errors: stats.errors, count: p.frames.length,
               holes: p.frames.filter((f) => !f).length,
               values: p.frames.map((f) => Array.from(f.values)),
               mask: p.frames.map((f) => Array.from(f.mask)),
               viseme: p.frames.map((f) => f.viseme || [0, 0, 0, 0]),
               expression: p.frames.map((f) => f.expression || [0, 0, 0, 0, 0, 0]) };""",
                         name)
    assert got["errors"] == [] and got["holes"] == 0
    assert got["count"] == len(want) == 150
    assert got["mask"] == want.mask.astype(int).tolist()
    assert got["values"] == want.masked_values().tolist()
    vis, exp = want.mask[:, 0], want.mask[:, 1]
    assert [v for v, m in zip(got["viseme"], vis, strict=True) if m] == \
        want.viseme[vis].tolist()
    assert [e for e, m in zip(got["expression"], exp, strict=True) if m] == \
        want.expression[exp].tolist()
