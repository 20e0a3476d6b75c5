"""``mpeg4fa head``: build, export and describe heads from the command line."""

from __future__ import annotations

import json

import numpy as np

from mpeg4fa.animation.individualise import DEFAULT_POINTS, default_head
from mpeg4fa.cli import main
from mpeg4fa.fdp.head_model import DATA_DIR, load_head


def test_build_from_photo_and_points_equals_the_default_head(tmp_path, capsys):
    out = tmp_path / "me.glb"
    assert main(["head", "build", str(DATA_DIR / "grace_hopper.jpg"), str(DEFAULT_POINTS),
                 "-o", str(out)]) == 0
    head = load_head(out)
    np.testing.assert_array_equal(head.vertices, default_head().vertices)
    assert "wrote" in capsys.readouterr().out


def test_default_generic_and_show(tmp_path, capsys):
    assert main(["head", "default", "-o", str(tmp_path / "d.ply")]) == 0
    assert main(["head", "generic", "-o", str(tmp_path / "g.obj")]) == 0
    capsys.readouterr()
    assert main(["head", "show", str(tmp_path / "d.ply"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["triangles"] == len(default_head().triangles)
    assert info["texture"] == [512, 600]
    assert info["blob_bytes"] < 10_000
    assert 60 < info["fapu_mm"]["es0"] < 70
    assert main(["head", "show", str(tmp_path / "g.obj")]) == 0
    assert "feature_points" in capsys.readouterr().out


def test_errors_exit_2(tmp_path, capsys):
    assert main(["head", "default", "-o", str(tmp_path / "d.stl")]) == 2
    assert "ply" in capsys.readouterr().err
    bad = tmp_path / "p.json"
    bad.write_text("{}")
    assert main(["head", "build", str(DATA_DIR / "grace_hopper.jpg"), str(bad),
                 "-o", str(tmp_path / "x.ply")]) == 2
    assert "format" in capsys.readouterr().err
