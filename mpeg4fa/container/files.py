"""Container files by their bytes: which container a file is, and reading either."""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.container.talk import Talk
from mpeg4fa.errors import FileFormatError
from mpeg4fa.probe import HEAD_BYTES, detect_bytes

__all__ = ["CONTAINERS", "container_kind", "read_talk"]

#: The formats (probe names) that carry a :class:`Talk`.
CONTAINERS = ("vrt", "asf")


def container_kind(head: bytes) -> str | None:
    """``"vrt"``, ``"asf"`` or None from a file's first bytes."""
    prober = detect_bytes(head)
    return prober.name if prober is not None and prober.name in CONTAINERS else None


def read_talk(path: str | Path) -> Talk:
    """The talk in a VRT or ASF file."""
    with open(path, "rb") as fh:
        prober = detect_bytes(fh.read(HEAD_BYTES), str(path))
    if prober is None or prober.name not in CONTAINERS:
        raise FileFormatError("neither a VRT stream nor an ASF file", path=str(path), offset=0)
    talk = prober.open(str(path))
    assert isinstance(talk, Talk)
    return talk
