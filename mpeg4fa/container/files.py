"""Reading a talk from a VRT or ASF file, whichever it is (by :func:`mpeg4fa.probe.sniff`)."""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.container.asf.demux import read_asf
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.reader import read_vrt
from mpeg4fa.errors import FileFormatError
from mpeg4fa.probe import HEAD_BYTES, describe, sniff

__all__ = ["read_talk"]


def read_talk(path: str | Path) -> Talk:
    """The talk in a VRT or ASF file (an MP4 talk: :mod:`mpeg4fa.container.mp4.talk`)."""
    with open(path, "rb") as fh:
        kind = sniff(fh.read(HEAD_BYTES), str(path))
    if kind == "vrt":
        return read_vrt(path).talk
    if kind == "asf":
        return read_asf(path).talk
    what = "" if kind is None else f"{describe(kind)}: "
    raise FileFormatError(f"{what}neither a VRT stream nor an ASF file", path=str(path),
                          offset=0)
