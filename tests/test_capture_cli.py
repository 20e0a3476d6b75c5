"""``mpeg4fa capture compensate|to-fap`` and ``mpeg4fa inspect`` on C3D files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpeg4fa.capture.c3d_io import C3DData, read_c3d, write_c3d
from mpeg4fa.capture.rigid import rotation_angle
from mpeg4fa.capture.synthetic import generate
from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.keyframe_file import read_keyframes


@pytest.fixture(scope="module")
def synthetic_c3d(tmp_path_factory):
    sc = generate(3.0, 60.0, 0.05, seed=7, neutral_start=0.5)
    path = tmp_path_factory.mktemp("cap") / "synthetic.c3d"
    write_c3d(C3DData(sc.points, sc.labels, sc.rate, "mm"), path)
    return sc, path


def test_compensate_writes_c3d_report_and_plot(synthetic_c3d, tmp_path):
    sc, path = synthetic_c3d
    out, report, plot = tmp_path / "o.c3d", tmp_path / "o.json", tmp_path / "o.png"
    rc = main(["capture", "compensate", str(path), "--reference", "ref_1,ref_2,ref_3",
               "--method", "linear", "-o", str(out), "--report", str(report),
               "--plot", str(plot)])
    assert rc == 0 and plot.stat().st_size > 10000
    rep = json.loads(report.read_text())
    assert rep["method"] == "linear" and len(rep["pivot"]) == 3 and rep["iterations"] >= 2
    r = np.array([f["R"] for f in rep["frames"]])
    assert r.shape == (180, 3, 3)
    err = np.degrees(rotation_angle(np.einsum("nij,nkj->nik", r, sc.rotations)))
    assert err.mean() < 0.3 and err.max() < 1.0      # 0.05 mm noise, 3 markers
    comp = read_c3d(out)
    assert comp.labels == sc.labels and comp.n_frames == 180
    ref = [0, 1, 2]
    assert np.nanstd(comp.points[:, ref], axis=0).max() < 0.2
    assert rep["reference_spread_mm"]["compensated"] < rep["reference_spread_mm"]["raw"]


def test_to_fap_with_markers_and_labels(synthetic_c3d, tmp_path):
    _, path = synthetic_c3d
    labels = tmp_path / "labels.json"
    labels.write_text(json.dumps([{"start": 1.0, "end": 2.0, "viseme": "aa"}]))
    fap = tmp_path / "o.fap"
    rc = main(["capture", "to-fap", str(path), "--markers", "paper23", "-o", str(fap),
               "--fps", "25", "--smooth", "0.2", "--quasi-rigid", "--head-rotation",
               "--labels", str(labels)])
    assert rc == 0
    seq = read_fap(fap)
    assert len(seq) == 75 and seq.frame_rate == 25.0
    assert {3, 48, 49, 50, 53, 54} <= set(seq.faps_used())
    assert np.abs(seq.values[:, 2]).max() > 50          # the jaw opens on the default head
    keys = read_keyframes(tmp_path / "o.keys.json").keyframes
    assert keys[0].number == 10 and 25 <= keys[0].frame <= 50


def test_errors_exit_2(synthetic_c3d, tmp_path, capsys, shared_data):
    _, path = synthetic_c3d
    rc = main(["capture", "compensate", str(path), "--reference", "ref_1,nope,ref_3",
               "-o", str(tmp_path / "x.c3d"), "--report", str(tmp_path / "x.json")])
    assert rc == 2 and "nope" in capsys.readouterr().err
    # labels of no built-in set and no --reference: the message says what to give
    other = shared_data / "c3d" / "sample01_Eb015vr.c3d"
    rc = main(["capture", "compensate", str(other), "-o", str(tmp_path / "y.c3d")])
    err = capsys.readouterr().err
    assert rc == 2 and "--reference" in err and str(other) in err
    rc = main(["inspect", str(shared_data / "c3d" / "examples_simple.c3d")])
    assert rc == 2 and "processor type 0" in capsys.readouterr().err


def test_inspect_json(shared_data, capsys):
    assert main(["inspect", str(shared_data / "c3d" / "sample01_Eb015vr.c3d"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "c3d" and info["processor"] == "dec"
    assert info["storage"] == "float" and info["frames"] == 450 and info["markers"] == 26
    assert sum(info["gaps"].values()) == 450 * 26 - 11474
