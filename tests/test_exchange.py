"""The loader table of the side files (issue #20): every kind loads a real file, the built-in
head comes without a name, and a bad file of every JSON kind is that kind's typed error
naming the file (with the line and column of bad JSON), through the library and the CLI."""

from __future__ import annotations

import json

import pytest

from mpeg4fa.animation.individualise import DEFAULT_POINTS
from mpeg4fa.capture.markerset import DEFAULTS, MarkerSet
from mpeg4fa.cli import main
from mpeg4fa.errors import (
    FileFormatError,
    HeadModelError,
    KeyFrameFileError,
    MarkerSetError,
    ParameterError,
    PhotoPointsError,
)
from mpeg4fa.exchange import LOADERS, load
from mpeg4fa.fap.keyframe_file import KeyFrame, KeyFrameFile, write_keyframes
from mpeg4fa.fdp.generic_head import GENERIC_PATH
from mpeg4fa.fdp.head_model import HeadModel

#: The typed error of each JSON kind (the head's label file is JSON too).
ERRORS = {"keyframes": KeyFrameFileError, "markerset": MarkerSetError,
          "photo-points": PhotoPointsError, "labels": MarkerSetError}


def test_the_table_holds_every_side_file():
    assert set(LOADERS) == {"head", "keyframes", "markerset", "photo-points", "labels"}
    with pytest.raises(ParameterError, match="no loader for 'epf'"):
        load("epf", "x.epf")
    with pytest.raises(ParameterError, match="a key-frame file: no file named and none"):
        load("keyframes")


def test_every_kind_loads_a_real_file(tmp_path):
    assert isinstance(load("head"), HeadModel)  # the built-in (default) head
    generic = load("head", GENERIC_PATH)
    assert isinstance(generic, HeadModel) and generic.texture is None
    keys = KeyFrameFile([KeyFrame("viseme", 1, "p", 0.0, 0.1, 3, {3: 120})], "capture.c3d")
    write_keyframes(keys, tmp_path / "k.json")
    assert load("keyframes", tmp_path / "k.json").keyframes[0].faps == {3: 120}
    builtin = load("markerset", DEFAULTS[0])
    assert isinstance(builtin, MarkerSet) and builtin.name == DEFAULTS[0]
    points = load("photo-points", DEFAULT_POINTS)
    assert set(points["feature_points"]) >= {"2.1", "3.5", "3.6"}
    (tmp_path / "labels.json").write_text(json.dumps([{"start": 0, "end": 1, "viseme": 1}]))
    assert load("labels", tmp_path / "labels.json") == [{"start": 0, "end": 1, "viseme": 1}]


@pytest.mark.parametrize("kind", sorted(ERRORS))
def test_bad_json_is_the_kinds_error_with_line_and_column(tmp_path, kind):
    bad = tmp_path / f"{kind}.json"
    bad.write_text('{"format":\n  oops}\n')
    with pytest.raises(ERRORS[kind]) as info:
        load(kind, bad)
    assert str(info.value).startswith(f"{bad}:2:3: invalid JSON")
    bad.write_bytes(b'{"name": "\xff"}')
    with pytest.raises(ERRORS[kind], match=r"not utf-8 text") as info:
        load(kind, bad)
    assert info.value.path == str(bad) and info.value.offset == 10


@pytest.mark.parametrize("kind", ["keyframes", "photo-points"])
def test_a_json_file_of_another_format_is_refused(tmp_path, kind):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "mpeg4fa-head", "version": 1}))
    with pytest.raises(ERRORS[kind]) as info:
        load(kind, other)
    assert info.value.path == str(other)


def test_a_head_with_damaged_labels_names_the_label_file(tmp_path):
    head = load("head", GENERIC_PATH)
    from mpeg4fa.fdp.head_model import save_head

    save_head(head, tmp_path / "h.ply")
    (tmp_path / "h.json").write_text("[1, 2")
    with pytest.raises(HeadModelError) as info:
        load("head", tmp_path / "h.ply")
    assert isinstance(info.value, FileFormatError)
    assert str(info.value).startswith(f"{tmp_path / 'h.json'}:1:6: invalid JSON")


def test_the_cli_reports_a_bad_side_file_in_one_line(tmp_path, capsys):
    bad = tmp_path / "keys.json"
    bad.write_text("{")
    assert main(["render", "--still", "viseme=1", "--keyframes", str(bad), "--size", "64",
                 "-o", str(tmp_path / "f.png")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == [
        f"mpeg4fa render: error: {bad}:1:2: invalid JSON: Expecting property name enclosed "
        "in double quotes"]
    missing = tmp_path / "none.ply"
    assert main(["head", "show", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
