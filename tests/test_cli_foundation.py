"""The command line: info tables, inspect of .fap files, errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

from mpeg4fa.cli import main


def test_info_faps_json(capsys):
    assert main(["info", "faps", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 68
    jaw = rows[2]
    assert {k: jaw[k] for k in ("number", "name", "unit", "bidirectional", "group",
                                "quant_step", "i_max", "p_min")} == {
        "number": 3, "name": "open_jaw", "unit": "MNS", "bidirectional": False, "group": 2,
        "quant_step": 4, "i_max": 1080, "p_min": -360}


def test_info_other_tables(capsys):
    for table, count in (("visemes", 15), ("expressions", 7), ("fdps", 84), ("fapus", 6)):
        assert main(["info", table, "--json"]) == 0
        assert len(json.loads(capsys.readouterr().out)) == count
    assert main(["info", "visemes"]) == 0
    assert "aa" in capsys.readouterr().out


def test_inspect_fap_json(shared_data, capsys):
    assert main(["inspect", str(shared_data / "fap/vreng/eyes.fap"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "fap" and info["version"] == "2.0"
    assert (info["frame_rate"], info["frame_count"]) == (2.0, 52)
    assert info["faps_used"] == list(range(19, 27))
    assert info["min"]["19"] == -500 and info["max"]["19"] == 1080


def test_inspect_show_frames(shared_data, capsys):
    path = shared_data / "fba/visage-ref/inputs/synth_talk.fap"
    assert main(["inspect", str(path), "--json", "--show-frames"]) == 0
    info = json.loads(capsys.readouterr().out)
    frames = info["frames"]
    assert len(frames) == info["frame_count"] == 150
    first = frames[0]
    assert first["index"] == 0 and first["frame_number"] == 0
    assert set(first["values"]["1"]) == {"viseme_select1", "viseme_select2", "viseme_blend",
                                         "viseme_def"}
    assert "init_face" in first["values"]["2"]


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.fap"
    bad.write_text("2.1 x 25 1\n" + "0 " * 67 + "\n0\n")
    proc = subprocess.run([sys.executable, "-m", "mpeg4fa", "inspect", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert f"{bad}:2" in proc.stderr and "mask line has 67 entries" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "mpeg4fa", "inspect", str(tmp_path / "no")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "No such file" in proc.stderr
