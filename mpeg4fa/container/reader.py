"""The bounds-checked byte reader the binary containers share (ASF little-endian, MP4
big-endian): every read is checked against the bytes present, and errors name the file and
the byte offset ``base + pos``."""

from __future__ import annotations

import struct
from typing import ClassVar

from mpeg4fa.errors import FileFormatError


class ByteReader:
    """Reads from ``data`` at ``pos``; subclasses set ``ORDER`` (struct byte order) and
    ``ERROR`` (their format's error type)."""

    ORDER: ClassVar[str]
    ERROR: ClassVar[type[FileFormatError]]

    def __init__(self, data: bytes, base: int = 0, path: str | None = None) -> None:
        self.data, self.pos, self.base, self.path = data, 0, base, path

    def fail(self, message: str) -> FileFormatError:
        return self.ERROR(message, path=self.path, offset=self.base + self.pos)

    @property
    def left(self) -> int:
        return len(self.data) - self.pos

    def take(self, n: int) -> bytes:
        if n < 0 or n > self.left:
            raise self.fail(f"needs {n} bytes, only {self.left} left")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt: str) -> tuple:
        return struct.unpack(self.ORDER + fmt, self.take(struct.calcsize(self.ORDER + fmt)))
