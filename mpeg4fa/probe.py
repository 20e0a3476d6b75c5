"""Format detection and probing: what ``mpeg4fa inspect`` and ``mpeg4fa decode`` dispatch on.

Every format module that can be inspected defines a module-level ``PROBER``
(a :class:`Prober`) and is listed in :data:`PROBER_MODULES`. Detection looks at the first
bytes of the file (never at its name, except as a tie-breaker for text formats); it is the
one format detector: ``mpeg4fa inspect``, :func:`mpeg4fa.open`, the containers' reader
(:func:`mpeg4fa.container.files.read_talk`) and the renderer's input
(:func:`mpeg4fa.decoder.source.open_source`) all use :func:`detect_bytes`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mpeg4fa.errors import FileFormatError

__all__ = ["HEAD_BYTES", "PROBER_MODULES", "Prober", "detect", "detect_bytes", "open_file",
           "probe", "probers"]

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
    returns an ffprobe-like dict with at least ``format``; ``open(path)`` reads the file into
    its record (a ``Talk``, a ``FapSequence``, ``C3DData``).
    """

    name: str
    detect: Callable[[bytes, str], bool]
    probe: Callable[[str, bool], dict]
    open: Callable[[str], object]


def probers() -> list[Prober]:
    """Every registered prober, in registration order."""
    return [importlib.import_module(m).PROBER for m in PROBER_MODULES]


def detect_bytes(head: bytes, path: str = "") -> Prober | None:
    """The prober of a file whose first :data:`HEAD_BYTES` bytes are ``head`` (``path``
    only breaks ties between text formats); None if no format recognises it. The modules
    are imported in turn up to the one that recognises the file (a ``.fap`` or ``.fba``
    never imports the containers)."""
    probers = (importlib.import_module(m).PROBER for m in PROBER_MODULES)
    return next((p for p in probers if p.detect(head, path)), None)


def detect(path: str | Path) -> Prober:
    """The prober of the file at ``path``; :class:`FileFormatError` if none recognises it."""
    path = str(path)
    with open(path, "rb") as fh:
        head = fh.read(HEAD_BYTES)
    prober = detect_bytes(head, path)
    if prober is None:
        raise FileFormatError("unrecognised file format", path=path, offset=0)
    return prober


def probe(path: str | Path, show_frames: bool = False) -> dict:
    """Describe the file at ``path`` (format detected from its bytes)."""
    return detect(path).probe(str(path), show_frames)


def open_file(path: str | Path) -> object:
    """Read the file at ``path`` into its record, whatever its format (detected from its
    bytes): :func:`mpeg4fa.open`."""
    return detect(path).open(str(path))
