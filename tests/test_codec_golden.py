"""The golden conformance suite in ``conformance/``: every source re-encodes to the golden
bytes, every golden stream decodes to exactly the expected values; the runner and the CLI."""

from __future__ import annotations

import json

import pytest

from mpeg4fa.cli import main
from mpeg4fa.conformance import (
    DEFAULT_DIR,
    Check,
    load_manifest,
    register_checker,
    run_conformance,
    run_entry,
)

MANIFEST = load_manifest(DEFAULT_DIR)
OURS = [e for e in MANIFEST["entries"] if e["kind"] in ("fba-golden", "raw-golden",
                                                          "fba-resync")]


def test_suite_covers_what_the_issue_asks():
    golden = [e for e in OURS if e["kind"] == "fba-golden"]
    assert len(golden) >= 12
    assert {e["options"]["quant"] for e in golden} >= {0, 1, 16, 31}
    assert {e["options"]["explicit_mask_type"] for e in golden} == {1, 2}
    assert {e["options"]["minmax"] for e in golden} == {"always", "auto"}
    assert any(e["options"]["time_codes"] for e in golden)
    assert any(not e["options"]["start_codes"] for e in golden)
    assert any(len(e["intra_frames"]) > 1 and e["options"]["intra_period"] == 0
               for e in golden)  # a mask change forcing intra frames
    assert any(e["frames"] >= 3000 for e in golden)
    assert any(e["source"].startswith("sources/third_party/") for e in golden)
    assert any(e["kind"] == "raw-golden" for e in OURS)
    assert any(e["kind"] == "fba-resync" for e in OURS)


@pytest.mark.parametrize("entry", OURS, ids=[e["name"] for e in OURS])
def test_golden_entry(entry):
    result = run_entry(entry, DEFAULT_DIR)
    assert result.checks and all(c.passed for c in result.checks), result.checks


def test_runner_dispatches_on_kind_and_reports_failures(tmp_path):
    calls = []

    def checker(entry, root):
        calls.append(entry["value"])
        return [Check("value", entry["value"] == 1, "must be 1")]

    register_checker("test-kind", checker)
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": [
        {"kind": "test-kind", "name": "good", "value": 1},
        {"kind": "test-kind", "name": "bad", "value": 2},
        {"kind": "nobody-knows", "name": "orphan"}]}))
    results = run_conformance(tmp_path)
    assert calls == [1, 2]
    assert [r.passed for r in results] == [True, False, False]
    assert main(["conformance", str(tmp_path)]) == 1


def test_cli_conformance_default_directory(tmp_path, monkeypatch, capsys):
    import mpeg4fa.conformance as conformance

    small = [e for e in OURS if e["name"] in ("open_jaw_only", "raw_gaps")]
    entries = [{**e, **{k: str(DEFAULT_DIR / e[k]) for k in ("source", "stream", "expected")}}
               for e in small]
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": entries}))
    monkeypatch.setattr(conformance, "DEFAULT_DIR", tmp_path)
    assert main(["conformance", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["failed"] == 0 and report["passed"] == 2
    assert report["directory"] == str(tmp_path)


def test_cli_conformance_on_visage_layout(shared_data, tmp_path, capsys):
    """Entries without ``kind`` but with ``epf`` are reference-codec entries; paths may be
    relative to the suite or to the data root two levels up."""
    ref = shared_data / "fba" / "visage-ref"
    entries = json.loads((ref / "manifest.json").read_text())["entries"][:3]
    for e in entries:
        for key in ("fba", "epf", "decoded"):
            e[key] = str(ref / e[key])
        e["input"] = str(shared_data / e["input"])
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": entries}))
    assert main(["conformance", str(tmp_path)]) == 0
    assert "3/3 entries passed" in capsys.readouterr().out


def test_missing_manifest_is_a_clean_error(tmp_path, capsys):
    assert main(["conformance", str(tmp_path)]) == 2
    assert "manifest.json" in capsys.readouterr().err
