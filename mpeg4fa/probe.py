"""Format detection and probing: what ``mpeg4fa inspect`` and ``mpeg4fa decode`` dispatch on.

Every format module that can be inspected defines a module-level ``PROBER``
(a :class:`Prober`) and is listed in :data:`PROBER_MODULES`. Detection looks at the first
bytes of the file (never at its name, except as a tie-breaker for text formats).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mpeg4fa.errors import FileFormatError

#: How many leading bytes ``detect`` functions see.
HEAD_BYTES = 4096

#: Modules defining a ``PROBER``; the first whose ``detect`` accepts the file wins.
PROBER_MODULES: list[str] = [
    "mpeg4fa.fap.fapfile",
    "mpeg4fa.fap.fba.decoder",
    "mpeg4fa.fap.raw",
    "mpeg4fa.container.vrt.probe",
    "mpeg4fa.container.asf.probe",
    "mpeg4fa.container.mp4.probe",
    "mpeg4fa.capture.c3d_io",
]


@dataclass(frozen=True)
class Prober:
    """How to recognise and describe one file format.

    ``detect(head, path)`` gets the first :data:`HEAD_BYTES` bytes; ``probe(path, show_frames)``
    returns an ffprobe-like dict with at least ``format``.
    """

    name: str
    detect: Callable[[bytes, str], bool]
    probe: Callable[[str, bool], dict]


def probers() -> list[Prober]:
    """Every registered prober, in registration order."""
    return [importlib.import_module(m).PROBER for m in PROBER_MODULES]


def detect(path: str | Path) -> Prober:
    """The prober of the file at ``path``; :class:`FileFormatError` if none recognises it."""
    path = str(path)
    with open(path, "rb") as fh:
        head = fh.read(HEAD_BYTES)
    for prober in probers():
        if prober.detect(head, path):
            return prober
    raise FileFormatError("unrecognised file format", path=path, offset=0)


def probe(path: str | Path, show_frames: bool = False) -> dict:
    """Describe the file at ``path`` (format detected from its bytes)."""
    return detect(path).probe(str(path), show_frames)
