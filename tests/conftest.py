"""Shared fixtures: where the third-party data lives, a scratch directory.

A clone of this project has no sibling ``shared/`` folder, so nothing may read one: an audit
hook makes every attempt to open a path there fail the test that made it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
THIRD_PARTY = ROOT / "tests" / "data" / "third_party"
#: the steering side's folder beside a checkout of ours (a user's clone has none)
SIBLING_NAME = "shared"
_SIBLING = str(ROOT.parent / SIBLING_NAME) + os.sep


class SiblingFolderRead(RuntimeError):
    """Raised when the project opens a file of the steering side's ``shared/`` folder."""


def _no_sibling_reads(event: str, args: tuple) -> None:
    if event == "open" and isinstance(args[0], str | bytes | os.PathLike):
        path = os.path.abspath(os.fsdecode(args[0]))
        if path.startswith(_SIBLING):
            raise SiblingFolderRead(f"the project must not read {path}")


sys.addaudithook(_no_sibling_reads)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Third-party test files copied into ``tests/data/third_party`` (each with SOURCE.md)."""
    assert THIRD_PARTY.is_dir(), f"third-party data missing: {THIRD_PARTY}"
    return THIRD_PARTY


@pytest.fixture(scope="session")
def project_root() -> Path:
    return ROOT
