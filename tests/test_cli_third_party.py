"""Command-level conformance (issue #14, items 1 and 8): the ``mpeg4fa`` commands
themselves — ``decode``, ``encode --epf``, ``encode``, ``inspect --json``, ``render`` of one
frame — over every third-party ``.fap`` file and every reference stream of
``tests/data/third_party``, compared with the files that came with them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.tables import QP

THIRD_PARTY = Path(__file__).resolve().parent / "data" / "third_party"
REF = THIRD_PARTY / "fba" / "visage-ref"
ENTRIES = json.loads((REF / "manifest.json").read_text())["entries"]
FAP_FILES = sorted((THIRD_PARTY / "fap").glob("*/*.fap"))
SIZE = 32  # px: the render checks are about decoding, not pixels per se


def _ids(entries):
    return [e["fba"] for e in entries]


def _header(path: Path) -> tuple[float, int, list[int]]:
    """Frame rate, frame count and the FAPs masked anywhere, read from the ASCII file
    without the project's reader: first non-comment line = header, then mask/data pairs."""
    lines = [ln.split() for ln in path.read_text(encoding="latin-1").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    rate, count = float(lines[0][-2]), int(lines[0][-1])
    used = np.zeros(68, dtype=bool)
    for mask in lines[1::2]:
        used |= np.array([m == "1" for m in mask])
    return rate, count, [int(k) + 1 for k in np.flatnonzero(used)]


def _inspect(path: Path, capsys, *extra: str) -> dict:
    capsys.readouterr()
    assert main(["inspect", str(path), "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def _render_one(path: Path, out: Path) -> np.ndarray:
    assert main(["render", str(path), "-o", str(out), "--frames", "1", "--size", str(SIZE),
                 "-q"]) == 0
    pictures = sorted(out.glob("*.png"))
    assert len(pictures) == 1
    return np.asarray(Image.open(pictures[0]))


def _quant(entry: dict) -> int:
    return int(entry["options"]["fap_quant"])


# -- reference streams -------------------------------------------------------------------

def test_every_reference_stream_is_covered():
    assert len(ENTRIES) == 45 and len({e["fba"] for e in ENTRIES}) == 45


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids(ENTRIES))
def test_decode_command_gives_the_reference_decoders_output(entry, tmp_path, capsys):
    out = tmp_path / "x.fap"
    assert main(["decode", str(REF / entry["fba"]), "-o", str(out)]) == 0
    assert f"{entry['frames']} frames" in capsys.readouterr().out
    decoded, expected = read_fap(out), read_fap(REF / entry["decoded"])
    assert len(decoded) == len(expected) == entry["frames"]
    assert np.array_equal(decoded.mask, expected.mask)
    assert decoded.equals(expected, frame_numbers=False)


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids(ENTRIES))
def test_decoded_file_re_encodes_exactly_at_the_streams_quantiser(entry, tmp_path):
    """What ``decode`` writes reads back and re-encodes: reconstructions are multiples of
    the step, so our encoder at the stream's fap_quant codes them without loss (a blend or
    intensity of 64 included)."""
    fap, fba, again = tmp_path / "x.fap", tmp_path / "y.fba", tmp_path / "y.fap"
    assert main(["decode", str(REF / entry["fba"]), "-o", str(fap)]) == 0
    assert main(["encode", str(fap), "-o", str(fba), "--quant", str(_quant(entry))]) == 0
    assert main(["decode", str(fba), "-o", str(again)]) == 0
    assert read_fap(again).equals(read_fap(REF / entry["decoded"]), frame_numbers=False)


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids(ENTRIES))
def test_encode_epf_command_writes_the_reference_bytes(entry, tmp_path):
    out = tmp_path / "x.fba"
    assert main(["encode", str(THIRD_PARTY / entry["input"]), "--epf", str(REF / entry["epf"]),
                 "-o", str(out)]) == 0
    assert out.read_bytes() == (REF / entry["fba"]).read_bytes()


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids(ENTRIES))
def test_inspect_json_describes_the_reference_stream(entry, capsys):
    info = _inspect(REF / entry["fba"], capsys, "--show-frames")
    rate, count, used = _header(REF / entry["decoded"])
    assert info["format"] == "fba" and info["coding"] == "predictive"
    assert info["frame_count"] == count == entry["frames"]
    assert info["frame_rate"] == pytest.approx(rate)
    assert info["bytes"] == entry["bytes"]
    assert info["faps"] == used
    assert [f["index"] for f in info["frames"] if f["type"] == "I"] == entry["intra_frames"]
    assert {f["quant"] for f in info["frames"]} == {_quant(entry)}
    assert info["plane_start_codes"] == 0  # the reference encoder writes none


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids(ENTRIES))
def test_render_one_frame_of_the_stream_as_of_its_decoded_file(entry, tmp_path):
    stream = _render_one(REF / entry["fba"], tmp_path / "stream")
    reference = _render_one(REF / entry["decoded"], tmp_path / "reference")
    assert stream.shape == (SIZE, SIZE, 3)
    assert np.array_equal(stream, reference)


def test_blend_64_at_fap_quant_8_goes_through_every_command(tmp_path, capsys):
    """The stream that started the issue: frame 8 decodes to a viseme_blend of 64."""
    fba = REF / "synth_talk.q8.fba"
    out = tmp_path / "x.fap"
    assert main(["decode", str(fba), "-o", str(out)]) == 0
    seq = read_fap(out)
    assert seq.viseme[8, 2] == 64 and seq.mask[8, 0]
    assert re.search(r"^8 (\S+ ){2}64 ", out.read_text(), re.M)
    assert main(["render", str(fba), "-o", str(tmp_path / "r.mp4"), "--size", str(SIZE),
                 "-q"]) == 0
    assert (tmp_path / "r.mp4").stat().st_size > 0


# -- third-party .fap files --------------------------------------------------------------

def test_every_third_party_fap_file_is_covered():
    assert {p.parent.name for p in FAP_FILES} == {"crystal", "vreng", "xface"}
    assert len(FAP_FILES) == 16


@pytest.mark.parametrize("path", FAP_FILES, ids=[f"{p.parent.name}/{p.name}" for p in FAP_FILES])
def test_fap_file_through_decode_inspect_encode_render(path, tmp_path, capsys):
    original = read_fap(path)
    # decode of an ASCII file writes the same frames, values (decimals too) and numbers
    out = tmp_path / "x.fap"
    assert main(["decode", str(path), "-o", str(out)]) == 0
    assert read_fap(out).equals(original)
    # inspect reports what the file's own header and masks say
    info = _inspect(path, capsys)
    rate, count, used = _header(path)
    assert info["format"] == "fap"
    assert info["frame_count"] == count == len(original)
    assert info["frame_rate"] == pytest.approx(rate)
    assert info["faps_used"] == used
    # our encoder at fap_quant 1 keeps every value within half a step of the input
    fba, back = tmp_path / "x.fba", tmp_path / "back.fap"
    assert main(["encode", str(path), "-o", str(fba), "--quant", "1"]) == 0
    assert main(["decode", str(fba), "-o", str(back)]) == 0
    decoded = read_fap(back)
    assert np.array_equal(decoded.mask, original.mask)
    error = np.abs(decoded.masked_values() - np.rint(original.masked_values()))
    assert np.all(error <= QP // 2)
    # render: one frame
    picture = _render_one(path, tmp_path / "r")
    assert picture.shape == (SIZE, SIZE, 3)
