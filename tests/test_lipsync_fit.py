"""Fitting the lip sync's timing corrections (benchmarks/lipsync.py --fit) on a labelled set
in the test-set layout: a tiny set of four test utterances, written to a temporary folder."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from mpeg4fa.speech.boundary_model import FEATURE_SETS, BoundaryModel, feature_count
from mpeg4fa.speech.frame_classifier import N_FEATURES as FRAME_FEATURES
from mpeg4fa.speech.frame_classifier import FrameClassifier

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import lipsync as bench  # noqa: E402


def test_fit_on_a_labelled_set_writes_loadable_tables_and_models(tmp_path):
    data = ROOT / "tests" / "data" / "lipsync"
    truth = json.loads((data / "truth.json").read_text())
    train = tmp_path / "train"
    train.mkdir()
    utts = truth["utterances"][::20]
    for u in utts:
        shutil.copy(data / u["file"], train / u["file"])
    (train / "truth.json").write_text(json.dumps({**truth, "utterances": utts}))
    out = tmp_path / "out"
    out.mkdir()
    enabled = {"recognised": ["shift", "classifier"], "aligned": ["shift", "network"]}
    assert bench.fit(out, train, enabled, hidden=16, members=2) == 0  # small networks: quick
    timing = json.loads((out / "timing.json").read_text())
    assert timing["training_set"]["utterances"] == 4
    assert timing["training_set"]["source"] == str(train)
    for kind in ("recognised", "aligned"):
        table = np.array(timing["shift_ms"][kind])
        assert table.shape == (15, 15) and np.all(np.abs(table) < 60)
        model = BoundaryModel.from_bytes((out / f"boundary-{kind}.npz").read_bytes())
        assert model.w1.shape == (2, feature_count(FEATURE_SETS[kind]), 16)
        report = timing["boundary_models"][kind]
        assert report["boundaries"] > 20
        assert report["mean_abs_after_ms"] < report["mean_abs_before_ms"]
    assert timing["enabled"] == enabled
    # the other languages' aligned network: the same kind on their feature set
    local = BoundaryModel.from_bytes((out / "boundary-aligned-local.npz").read_bytes())
    assert local.features == "local" != FEATURE_SETS["aligned"]
    assert local.w1.shape == (2, feature_count("local"), 16)
    assert timing["boundary_models"]["aligned-local"]["boundaries"] > 20
    # the frame classifier (on for recognised here) and the stream's initial cepstral mean
    clf = FrameClassifier.from_bytes((out / "frames-recognised.npz").read_bytes())
    assert clf.weights.shape == (FRAME_FEATURES, 15) and np.any(clf.weights != 0)
    stream = json.loads((out / "streaming.json").read_text())
    assert len(stream["initial_cmn"]) == 13 and stream["training_set"]["utterances"] == 4


def test_the_voices_run_ships_the_best_held_out_configuration():
    """``choose_steps`` keeps, per kind, the configuration with the best mean accuracy over
    the held-out voices (not the best single voice); a fold missing a row is redone."""
    def fold(**acc: float) -> dict:
        rows = {f"plain {k}": {"accuracy": 0.5} for k in ("recognised", "aligned")}
        for kind in ("recognised", "aligned"):
            rows |= {f"{kind} {c}": {"accuracy": 0.6} for c in bench.kind_configs(kind)}
        rows |= {k.replace("_", " ", 1): {"accuracy": v} for k, v in acc.items()}
        return {"rows": rows}
    folds = {"a": fold(aligned_network=0.9, aligned_none=0.99,
                       **{"recognised_shift+classifier gated 0.5": 0.7}),
             "b": fold(aligned_network=0.9, aligned_none=0.5,
                       **{"recognised_shift+classifier gated 0.5": 0.7})}
    assert bench.best_configs(folds) == {"recognised": "shift+classifier gated 0.5",
                                         "aligned": "network"}
    assert bench.choose_steps(folds) == {"recognised": ["shift", "classifier"],
                                         "aligned": ["network"]}
    assert bench.fold_done(folds["a"])
    del folds["a"]["rows"]["aligned shift"]
    assert not bench.fold_done(folds["a"])
    assert "aligned shift+network" not in fold()["rows"]  # dropped from the run
