"""Marker-set JSON: the shipped defaults and validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpeg4fa.capture.c3d_io import read_c3d
from mpeg4fa.capture.markerset import (
    DEFAULTS,
    default_markerset,
    load_markerset,
    parse_markerset,
    save_markerset,
)
from mpeg4fa.capture.synthetic import NEUTRAL
from mpeg4fa.errors import MarkerSetError
from mpeg4fa.fdp.points import point_index


@pytest.mark.parametrize("name", DEFAULTS)
def test_defaults_are_consistent(name):
    ms = default_markerset(name)
    assert len(ms.reference) >= 3
    for fp in ms.feature_points.values():
        point_index(fp)                         # a real FDP feature point
    placed = set(ms.feature_points) | {m for ls in ms.regions.values() for m in ls}
    assert set(ms.reference).isdisjoint(placed)
    for labels in ms.landmarks.values():
        assert set(labels) <= placed


def test_paper23_matches_synthetic_layout():
    ms = default_markerset("paper23")
    labels = set(NEUTRAL)
    assert len(labels) == 23
    assert set(ms.reference) | set(ms.feature_points) | {
        m for ls in ms.regions.values() for m in ls} == labels


def test_facial_sing_labels_exist(shared_data):
    data = read_c3d(shared_data / "c3d" / "Facial-Sing.c3d")
    ms = default_markerset("facial-sing")
    names = set(ms.reference) | set(ms.feature_points) | {
        m for ls in ms.regions.values() for m in ls}
    assert names <= set(data.labels)
    assert np.allclose(ms.axes, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])


def test_round_trip(tmp_path):
    ms = default_markerset("facial-sing")
    save_markerset(ms, tmp_path / "m.json")
    back = load_markerset(tmp_path / "m.json")
    assert back.to_json() == ms.to_json()


@pytest.mark.parametrize("obj, msg", [
    ([], "object"),
    ({"reference": ["a", "b"]}, "at least three"),
    ({"reference": ["a", "a", "b"]}, "twice"),
    ({"reference": ["a", "b", "c"], "feature_points": {"m": "4"}}, "group.index"),
    ({"reference": ["a", "b", "c"], "regions": {"nose": []}}, "regions"),
    ({"reference": ["a", "b", "c"], "pivot_guess": [1, 2]}, "pivot_guess"),
    ({"reference": ["a", "b", "c"], "axes": {"x": [1, 0, 0], "y": [1, 0, 0],
                                              "z": [0, 0, 1]}}, "orthonormal"),
])
def test_validation(obj, msg):
    with pytest.raises(MarkerSetError, match=msg):
        parse_markerset(obj, "m.json")


def test_json_syntax_error_has_line(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"reference": [\n  "a",,\n]}')
    with pytest.raises(MarkerSetError) as info:
        load_markerset(p)
    assert info.value.line == 2 and "bad.json:2" in str(info.value)
    assert json.loads(json.dumps(default_markerset("paper23").to_json()))
