"""Container files by their bytes: which container a file is, and reading either."""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.container.asf import guids
from mpeg4fa.container.asf.demux import read_asf
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.packets import MAGIC
from mpeg4fa.container.vrt.reader import read_vrt
from mpeg4fa.errors import FileFormatError


def container_kind(head: bytes) -> str | None:
    """``"vrt"``, ``"asf"``, ``"mp4"`` or None from a file's first bytes."""
    if head[:4] == MAGIC:
        return "vrt"
    if head[:16] == guids.HEADER:
        return "asf"
    if head[4:8] == b"ftyp":
        return "mp4"
    return None


def read_talk(path: str | Path) -> Talk:
    """The talk in a VRT or ASF file (an MP4 talk: :mod:`mpeg4fa.container.mp4.talk`)."""
    with open(path, "rb") as fh:
        kind = container_kind(fh.read(16))
    if kind == "vrt":
        return read_vrt(path).talk
    if kind == "asf":
        return read_asf(path).talk
    raise FileFormatError("neither a VRT stream nor an ASF file", path=str(path), offset=0)
