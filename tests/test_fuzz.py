"""The fuzz harness's slice in the suite, and one regression test per class of escape it
found (each drives ``mpeg4fa.cli.main`` on a damaged file and wants one line, exit 2)."""

from __future__ import annotations

import ast
import functools
import importlib.util
import inspect
import json
import re
import sys
import zlib
from pathlib import Path

import pytest

import mpeg4fa
from mpeg4fa import errors
from mpeg4fa._bytes import ByteReader, leb128
from mpeg4fa.cli import main
from mpeg4fa.errors import FileFormatError, HeadModelError, Mpeg4faError

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("mpeg4fa_fuzz", ROOT / "benchmarks" / "fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = fuzz  # dataclasses look their module up there
_spec.loader.exec_module(fuzz)


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory):
    f = fuzz.Fuzzer(seed=20261219, quick=True, work=tmp_path_factory.mktemp("fuzz"))
    yield f
    f.close()


def test_a_5000_input_slice_has_no_escape_and_no_hang(fuzzer):
    summary = fuzz.run_range(fuzzer, 0, 5000)
    assert summary.inputs == 5000
    assert not summary.escapes, summary.escapes
    assert not summary.hangs, summary.hangs
    # every cheap (format, command) case ran, and most inputs were refused as bad input
    assert len(summary.per_case) == len({c.command + c.fmt.name for c in fuzzer.cases})
    assert summary.exit_codes["2"] > summary.inputs // 4
    assert summary.memory_ok


def test_inputs_are_reproducible_from_seed_and_index(fuzzer):
    other = fuzz.Fuzzer(seed=20261219, quick=True, work=fuzzer.work / "again")
    for i in (0, 17, 4999):
        assert other.input(i)[1:] == fuzzer.input(i)[1:]
    assert fuzz.Fuzzer.input(other, 5)[2] != fuzz.Fuzzer(seed=1, quick=True,
                                                          work=fuzzer.work / "s1").input(5)[2]


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err


def _one_line_error(code, err, command, *needles):
    assert code == 2
    lines = err.strip().splitlines()
    # "mpeg4fa capture compensate: error: ...": a sub-command's action may follow
    assert len(lines) == 1 and re.match(rf"mpeg4fa {command}( [a-z-]+)?: error: ", lines[0]), err
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])


# -- escape classes found by the fuzzer -------------------------------------------------


def test_inspect_of_a_dct_fba_cut_in_half(tmp_path, capsys):
    data = (ROOT / "mpeg4fa" / "conformance" / "suite" / "dct" / "dct_extremes.fba").read_bytes()
    cut = tmp_path / "half.fba"
    cut.write_bytes(data[:len(data) // 2])
    code, err = _run(["inspect", cut], capsys)
    _one_line_error(code, err, "inspect", cut, "DCT segment", "bit ")


def _vrt_with_head(tmp_path, capsys, **assets) -> Path:
    import dataclasses

    from mpeg4fa.container.files import read_talk
    from mpeg4fa.container.vrt import write_vrt

    src = ROOT / "tests" / "data" / "third_party" / "fba" / "visage-ref" / "vreng_anger.q8.fba"
    seed = tmp_path / "seed.vrt"
    assert main(["mux", "--faps", str(src), "-o", str(seed)]) == 0
    capsys.readouterr()
    talk = read_talk(seed)
    talk = dataclasses.replace(talk, head=dataclasses.replace(talk.head, **assets))
    out = tmp_path / "damaged.vrt"
    write_vrt(talk, out)
    return out


def test_demux_of_a_container_whose_alpha_does_not_fit_the_texture(tmp_path, capsys):
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.new("L", (3, 5)).save(buf, format="PNG")
    vrt = _vrt_with_head(tmp_path, capsys, alpha=buf.getvalue())
    code, err = _run(["demux", vrt, "-o", tmp_path / "out"], capsys)
    _one_line_error(code, err, "demux", vrt, "head assets", "alpha must have the texture")


def test_a_texture_declaring_a_huge_size_is_refused_before_decoding(tmp_path, capsys):
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (8, 8)).save(buf, format="JPEG")
    jpeg = bytearray(buf.getvalue())
    sof = jpeg.index(b"\xff\xc0")  # SOF0: length, precision, height, width
    jpeg[sof + 5:sof + 9] = (5000).to_bytes(2, "big") * 2
    vrt = _vrt_with_head(tmp_path, capsys, texture=bytes(jpeg))
    code, err = _run(["demux", vrt, "-o", tmp_path / "out"], capsys)
    _one_line_error(code, err, "demux", vrt, "5000×5000")


def test_a_head_blob_payload_with_a_six_byte_varint(tmp_path, capsys):
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.fdp.head_model import HeadModel

    blob = default_head().to_bytes()
    payload = bytearray(zlib.decompress(blob[10:]))
    start = 8 + 12 + 20 + 1 + payload[8 + 12 + 20]  # counts, neck, plane, name: first varint
    payload[start:start + 1] = b"\x81\x80\x80\x80\x80\x00"
    bad = blob[:6] + len(payload).to_bytes(4, "little") + zlib.compress(bytes(payload))
    with pytest.raises(HeadModelError, match="LEB128 number longer than 5 bytes"):
        HeadModel.from_bytes(bad, path="x.bin")


def test_decode_of_a_fap_file_with_a_non_ascii_byte_after_4_kib(tmp_path, capsys):
    text = (ROOT / "tests" / "data" / "third_party" / "fap" / "vreng" / "eyes.fap").read_bytes()
    assert len(text) > 4096
    at = text.index(b"\n", 4096) + 1  # the start of a line past the detector's 4 KiB
    lines_before = text[:at].count(b"\n")
    bad = tmp_path / "bad.fap"
    bad.write_bytes(text[:at] + b"\xe9" + text[at:])
    code, err = _run(["decode", bad, "-o", tmp_path / "o.fap"], capsys)
    _one_line_error(code, err, "decode", f"{bad}:{lines_before + 1}")
    # in a comment the byte is harmless, as when the file is read by path
    ok = tmp_path / "ok.fap"
    ok.write_bytes(text[:at] + b"# caf\xe9\n" + text[at:])
    assert main(["decode", str(ok), "-o", str(tmp_path / "o.fap")]) == 0


@pytest.mark.parametrize("what", ["epf", "markers", "manifest", "head labels", "points"])
def test_side_files_that_are_not_utf8_or_not_json(tmp_path, capsys, what):
    third = ROOT / "tests" / "data" / "third_party"
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"name": "caf\xe9"}')
    if what == "epf":
        bad = tmp_path / "bad.epf"
        bad.write_bytes(b"FFR 0 1\nFIX \xff\xfe 3\n")
        argv = ["encode", third / "fap" / "vreng" / "anger.fap", "--epf", bad,
                "-o", tmp_path / "o.fba"]
        command = "encode"
    elif what == "markers":
        c3d = third / "c3d" / "sample16_basketball.c3d"
        argv = ["capture", "compensate", c3d, "--markers", bad, "-o", tmp_path / "o.c3d",
                "--report", tmp_path / "r.json"]
        command = "capture"
    elif what == "manifest":
        conf = tmp_path / "conf"
        conf.mkdir()
        (conf / "manifest.json").write_bytes(b'{"entries": [1e999]}')
        argv, command, bad = ["conformance", conf], "conformance", conf / "manifest.json"
    elif what == "head labels":
        assert main(["head", "generic", "-o", str(tmp_path / "h.ply")]) == 0
        capsys.readouterr()
        (tmp_path / "h.json").write_bytes(b"\xff" + (tmp_path / "h.json").read_bytes())
        argv, command, bad = ["head", "show", tmp_path / "h.ply"], "head", tmp_path / "h.json"
    else:
        photo = ROOT / "mpeg4fa" / "data" / "head" / "grace_hopper.jpg"
        argv, command = ["head", "build", photo, bad, "-o", tmp_path / "b.ply"], "head"
    code, err = _run(argv, capsys)
    _one_line_error(code, err, command, bad)


def test_head_labels_with_region_numbers_beyond_a_byte(tmp_path, capsys):
    assert main(["head", "generic", "-o", str(tmp_path / "h.ply")]) == 0
    capsys.readouterr()
    meta = json.loads((tmp_path / "h.json").read_text())
    meta["regions"][0] = 300
    (tmp_path / "h.json").write_text(json.dumps(meta))
    code, err = _run(["head", "show", tmp_path / "h.ply"], capsys)
    _one_line_error(code, err, "head", tmp_path / "h.json")


def test_a_head_whose_neutral_distances_collapse(tmp_path, capsys):
    import numpy as np
    import trimesh

    assert main(["head", "generic", "-o", str(tmp_path / "h.ply")]) == 0
    capsys.readouterr()
    mesh = trimesh.load(tmp_path / "h.ply", force="mesh", process=False, maintain_order=True)
    flat = trimesh.Trimesh(np.zeros_like(mesh.vertices), mesh.faces, process=False)
    flat.export(tmp_path / "h.ply")
    code, err = _run(["head", "show", tmp_path / "h.ply"], capsys)
    _one_line_error(code, err, "head", "neutral-face distance")


# -- one byte reader, typed errors ---------------------------------------------------------


def test_byte_reader_reports_offsets_in_the_file_and_bounds_counts():
    r = ByteReader(b"\x01\x02\x03", base=100, path="f.bin", error=HeadModelError)
    assert r.unpack("H") == (0x0201,)
    with pytest.raises(HeadModelError, match=r"f\.bin at byte 102: needs 4 bytes, only 1 left"):
        r.take(4)
    with pytest.raises(HeadModelError, match="cannot fit"):
        r.leb128_array(10**9)  # refused before allocating
    values = [0, 1, 127, 128, 300, 2**32 - 1]
    assert ByteReader(b"".join(leb128(v) for v in values)).leb128_array(6).tolist() == values
    with pytest.raises(FileFormatError, match="at byte 7: data ends inside a LEB128"):
        ByteReader(b"\x80\x80", base=7).leb128()


@functools.cache
def _package_modules() -> tuple:
    """(dotted name, path, syntax tree) of every module of the package, not imported."""
    pkg = Path(mpeg4fa.__file__).parent
    return tuple((".".join(("mpeg4fa", *path.relative_to(pkg).with_suffix("").parts)), path,
                  ast.parse(path.read_text())) for path in sorted(pkg.rglob("*.py")))


def test_every_error_class_is_in_errors_py_and_subclasses_mpeg4fa_error():
    listed = {n for n, c in vars(errors).items() if isinstance(c, type)
              and issubclass(c, Exception) and c.__module__ == "mpeg4fa.errors"}
    assert all(issubclass(getattr(errors, n), Mpeg4faError) for n in listed)
    assert all(n in errors.__doc__ for n in listed)  # the tree in the docstring is complete
    assert issubclass(errors.BitReadError, FileFormatError)
    for name, path, tree in _package_modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and name != "mpeg4fa.errors":
                bases = {ast.unparse(b) for b in node.bases}
                assert not any(b.endswith(("Error", "Exception")) for b in bases), \
                    f"{path}: class {node.name} belongs in errors.py"


def test_no_bare_value_or_key_errors_are_raised():
    bare = []
    for _, path, tree in _package_modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) \
                    and ast.unparse(node.exc.func) in ("ValueError", "KeyError", "TypeError"):
                bare.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bare


def test_located_keeps_the_subclass_and_its_fields():
    from mpeg4fa.errors import DctStreamError

    e = DctStreamError("bad run", bit_offset=80).located(path="a.fba", frame=3)
    assert type(e) is DctStreamError and e.frame == 3 and e.offset == 10
    assert str(e) == "a.fba at byte 10: frame 3, bit 80: DCT segment: bad run"
    assert inspect.signature(type(e)).parameters["bit_offset"].default is None


@pytest.mark.parametrize("entries, needle", [
    ([1], "entry 0: not an object"),
    ([{"kind": "fba-golden", "stream": 7}], "'stream' must be a string"),
    ([{"kind": "x", "checker_module": "antigravity"}], "not a module of mpeg4fa"),
])
def test_conformance_manifest_entries_of_the_wrong_shape(tmp_path, capsys, entries, needle):
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": entries}))
    code, err = _run(["conformance", tmp_path], capsys)
    _one_line_error(code, err, "conformance", tmp_path / "manifest.json", needle)


def test_a_checker_module_that_does_not_exist_fails_its_entry(tmp_path, capsys):
    entry = {"kind": "x", "name": "e", "checker_module": "mpeg4fa.nosuch"}
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": [entry]}))
    assert main(["conformance", "--json", str(tmp_path)]) == 1
    assert "no checker module 'mpeg4fa.nosuch'" in capsys.readouterr().out


def test_demux_of_an_mp4_whose_speech_samples_do_not_decode(tmp_path):
    # input 62530 of the 100,000-input run: FFmpeg skips every damaged speech sample, which
    # used to reach the WAV writer as an empty frame (av.ArgumentError out of main())
    full = fuzz.Fuzzer(seed=20261219, quick=False, work=tmp_path)
    try:
        case, _, data = full.input(62530)
        assert case.fmt.name == "mp4" and case.command.startswith("demux")
        code, err = full._call(case, data)
    finally:
        full.close()
    _one_line_error(code, err, "demux", "speech track 1: none of its", "samples decodes")


# inputs of the 100,000-input run (seed 20261219) that hung or raised SystemError in
# `capture compensate` (the CPU limit firing inside the eq. 4 kernel): coordinates near
# float32's maximum (459, 6817) and garbage that made the descent run to its 5000-step cap
# in every round of the alternation (87990)
@pytest.mark.parametrize(("index", "code", "needle"),
                         [(459, 2, "frame 10, marker cheek_r"), (6817, 2, "frame 25, marker ref_1"),
                          (87990, 0, None)])
def test_damaged_c3d_fuzz_inputs_compensate_in_bounded_work(tmp_path, capsys, index, code,
                                                            needle):
    from mpeg4fa.capture.compensate import CompensationOptions

    full = fuzz.Fuzzer(seed=20261219, work=tmp_path / "fuzz")
    try:
        case, _, data = full.input(index)
        assert case.fmt.name == "c3d (compensate)"
        path = tmp_path / "damaged.c3d"
        path.write_bytes(data)
        report = tmp_path / "r.json"
        got, err = _run(["capture", "compensate", path, "--markers", "paper23", "-q",
                         "-o", tmp_path / "o.c3d", "--report", report], capsys)
    finally:
        full.close()
    if needle:
        _one_line_error(got, err, "capture compensate", path, needle, "damaged")
        return
    assert got == code, err
    history = json.loads(report.read_text())["history"]
    assert sum(h["pivot_evaluations"] for h in history) <= CompensationOptions().max_evals
    assert max(h["descent_iterations"] for h in history) < 500
