"""Golden frames: every golden FAP stream of conformance/ renders to the committed hashes."""

from __future__ import annotations

import json
import shutil

import pytest

from mpeg4fa.conformance import DEFAULT_DIR, load_manifest, run_entry
from mpeg4fa.conformance.render import FRAMES_FILE, golden_streams, load_frames, selected_frames

ENTRY = {"kind": "render-golden", "name": "golden frames", "frames": FRAMES_FILE,
         "checker_module": "mpeg4fa.conformance.render"}


def test_selected_frames():
    assert selected_frames(0) == []
    assert selected_frames(1) == [0]
    assert selected_frames(5) == [0, 1, 2, 3, 4]
    assert selected_frames(120) == [0, 30, 60, 90, 119]


def test_golden_file_covers_every_stream_of_the_manifest():
    golden = load_frames(DEFAULT_DIR / FRAMES_FILE)
    named = {rel for _, rel, _ in golden_streams(DEFAULT_DIR)}
    assert named == {s["stream"] for s in golden["streams"]}
    assert len(named) >= 20
    assert len(load_manifest(DEFAULT_DIR)["entries"]) >= len(named)
    for s in golden["streams"]:
        assert list(s["selected"]) == [str(i) for i in selected_frames(s["frames"])]


def test_every_golden_frame_is_reproduced():
    result = run_entry(ENTRY, DEFAULT_DIR)
    failed = [f"{c.label}: {c.detail}" for c in result.checks if c.passed is not True]
    # A deliberate change of the head, the animation or the rasteriser changes the pictures:
    # regenerate with `python -m mpeg4fa.conformance.render --write` and say why in the commit.
    assert not failed, failed
    assert result.passed and len(result.checks) == len(golden_streams(DEFAULT_DIR))


def test_a_changed_frame_or_stream_fails(tmp_path):
    golden = load_frames(DEFAULT_DIR / FRAMES_FILE)
    first, second = golden["streams"][:2]
    for item in (first, second):
        (tmp_path / item["stream"]).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(DEFAULT_DIR / item["stream"], tmp_path / item["stream"])
    key = list(first["selected"])[-1]
    first["selected"][key] = "0" * 64
    second["stream_sha256"] = "f" * 64
    golden["streams"] = [first, second]
    (tmp_path / FRAMES_FILE).write_text(json.dumps(golden))
    result = run_entry(ENTRY, tmp_path)
    assert not result.passed
    assert [c.passed for c in result.checks] == [False, False]
    assert key in result.checks[0].detail
    assert "changed" in result.checks[1].detail


def test_a_malformed_golden_file_is_reported(tmp_path):
    (tmp_path / FRAMES_FILE).write_text("{not json")
    result = run_entry(ENTRY, tmp_path)
    assert not result.passed
    assert "invalid JSON" in result.checks[0].detail
    with pytest.raises(Exception, match="golden-frame"):
        (tmp_path / FRAMES_FILE).write_text(json.dumps({"size": 512, "streams": []}))
        load_frames(tmp_path / FRAMES_FILE)
