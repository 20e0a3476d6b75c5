"""A user's clone has no sibling ``shared/`` folder: nothing in the project may refer to one."""

from __future__ import annotations

import re
import subprocess

import pytest
from conftest import _SIBLING, SiblingFolderRead

# built from pieces so that this file does not match itself
_PATTERN = re.compile(r"\.\./" + "shared" + r"\b|" + r"[\"']" + "shared" + r"[\"']\s*/")


def test_no_tracked_file_points_at_the_sibling_folder(project_root):
    files = subprocess.run(["git", "ls-files"], cwd=project_root, capture_output=True,
                           text=True, check=True).stdout.split()
    offenders = []
    for name in files:
        if name.endswith(".md") or name.startswith("tests/data/"):
            continue  # prose may name the origin of a copy; data is data
        path = project_root / name
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        offenders += [f"{name}:{i}" for i, line in enumerate(text.splitlines(), 1)
                      if _PATTERN.search(line)]
    assert offenders == []


def test_opening_a_file_there_fails():
    with pytest.raises(SiblingFolderRead), open(_SIBLING + "data/README.md", "rb"):
        pass
