"""The DCT golden streams of the conformance suite: every entry re-encodes to the stored bytes and
decodes to the stored values; the damaged one fails strictly and resynchronises."""

from __future__ import annotations

import json

import pytest

from mpeg4fa._tools import dct_golden
from mpeg4fa.conformance import DEFAULT_DIR, run_conformance
from mpeg4fa.conformance import dct as dct_conformance


def _entries(project_root) -> list[dict]:
    manifest = json.loads((DEFAULT_DIR / "manifest.json").read_text())
    return [e for e in manifest["entries"]
            if e.get("kind") in (dct_conformance.KIND, dct_conformance.RESYNC_KIND)]


def test_manifest_lists_every_dct_case(project_root):
    names = {e["name"] for e in _entries(project_root)}
    assert {c.name for c in dct_golden.CASES} <= names
    assert "dct_talk_q4_damaged" in names
    for entry in _entries(project_root):
        assert entry["checker_module"] == dct_conformance.CHECKER_MODULE
        assert (DEFAULT_DIR / entry["stream"]).exists()


@pytest.mark.parametrize("case", [c.name for c in dct_golden.CASES] +
                         ["dct_talk_q4_damaged"])
def test_golden_entry_passes(project_root, case):
    root = DEFAULT_DIR
    entry = next(e for e in _entries(project_root) if e["name"] == case)
    checker = (dct_conformance._check_dct_golden if entry["kind"] == dct_conformance.KIND
               else dct_conformance.check_fba_resync)
    checks = checker(entry, root)
    assert checks and all(c.passed for c in checks), [(c.label, c.detail) for c in checks]


def test_runner_reports_a_broken_dct_entry(tmp_path, project_root):
    entry = dict(_entries(project_root)[0])
    src = DEFAULT_DIR
    for key in ("source", "stream", "expected"):
        target = tmp_path / entry[key]
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes((src / entry[key]).read_bytes())
    entry["options"] = {**entry["options"], "quant": entry["options"]["quant"] + 1}
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": [entry]}))
    [result] = run_conformance(tmp_path)
    assert not result.passed
    assert [c.label for c in result.checks if c.passed is False] == ["encode"]
