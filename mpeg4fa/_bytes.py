"""The one bounds-checked reader of binary input, and the one LEB128 (VRT, ASF, head blobs).

Every read checks what is left before slicing, so a damaged size or count is an error of the
caller's format (``error``, a :class:`FileFormatError` subclass) naming the file and the
offset where the read started — ``base + pos``, ``base`` being where ``data`` sits in the
file — never an ``IndexError``, a ``struct.error`` or an allocation the data cannot fill.
Text input (JSON side files, manifests, point files) goes through :func:`read_text` and
:func:`read_json`, which turn undecodable bytes and bad JSON into the same kind of error.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from mpeg4fa.errors import FileFormatError, ParameterError

#: Longest LEB128 number, bytes: 5 × 7 bits hold any 32-bit value (docs/formats/vrt.md,
#: docs/formats/head-model.md §1.3).
LEB128_MAX_BYTES = 5


def leb128(value: int) -> bytes:
    """Unsigned LEB128: 7 bits per byte, least significant first, high bit = more."""
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def leb128_array(values: np.ndarray) -> bytes:
    """:func:`leb128` of every (non-negative) value, concatenated."""
    return b"".join(leb128(v) for v in np.asarray(values).tolist())


class ByteReader:
    """Reads from ``data`` (``struct`` formats without a byte-order prefix use ``order``:
    little-endian unless a subclass sets ``ORDER``, e.g. MP4's ``">"``); ``error`` is the
    format's error class (default: the subclass's ``ERROR``), ``where`` a label added to
    messages when ``data`` is not the file itself (an inflated payload, whose offsets then
    count from its start)."""

    ORDER: ClassVar[str] = "<"
    ERROR: ClassVar[type[FileFormatError]] = FileFormatError

    def __init__(self, data: bytes, base: int = 0, path: str | None = None,
                 error: type[FileFormatError] | None = None, where: str = "") -> None:
        self.data, self.pos, self.base, self.path = data, 0, base, path
        self.error, self.where = error or self.ERROR, where

    def fail(self, message: str, at: int | None = None) -> FileFormatError:
        """An error at ``at`` (default: the current position) of ``data``."""
        if self.where:
            message = f"{message} ({self.where})"
        return self.error(message, path=self.path,
                          offset=self.base + (self.pos if at is None else at))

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
        if fmt[:1] not in "<>!=@":
            fmt = self.ORDER + fmt
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))

    def peek_byte(self) -> int:
        if not self.left:
            raise self.fail("data ends here: needs 1 byte")
        return self.data[self.pos]

    def leb128(self) -> int:
        """One unsigned LEB128 number (at most :data:`LEB128_MAX_BYTES` bytes)."""
        start, value = self.pos, 0
        for k in range(LEB128_MAX_BYTES):
            if self.pos >= len(self.data):
                raise self.fail("data ends inside a LEB128 number", at=start)
            byte = self.data[self.pos]
            self.pos += 1
            value |= (byte & 0x7F) << (7 * k)
            if byte < 0x80:
                return value
        raise self.fail(f"LEB128 number longer than {LEB128_MAX_BYTES} bytes", at=start)

    def leb128_array(self, count: int) -> np.ndarray:
        """``count`` LEB128 numbers as int64; ``count`` is checked against the bytes left
        (each number takes at least one) before anything is allocated."""
        if count < 0 or count > self.left:
            raise self.fail(f"{count} LEB128 numbers cannot fit in {self.left} bytes")
        out = np.empty(count, dtype=np.int64)
        for i in range(count):
            out[i] = self.leb128()
        return out


def read_text(path: str | Path, error: type[FileFormatError] = FileFormatError,
              encoding: str = "utf-8") -> str:
    """The text of ``path``; undecodable bytes are ``error`` at their byte offset."""
    data = Path(path).read_bytes()
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(f"not {encoding} text: {exc.reason}", path=str(path),
                    offset=exc.start) from None


def read_json(path: str | Path, error: type[FileFormatError] = FileFormatError) -> Any:
    """The JSON document in ``path``; bad bytes or bad JSON are ``error`` with the line and
    column. Numbers beyond float range (``1e999``) are refused rather than made infinite."""
    text = read_text(path, error)
    try:
        return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except json.JSONDecodeError as exc:
        raise error(f"invalid JSON: {exc.msg}", path=str(path), line=exc.lineno,
                    column=exc.colno) from None
    except (ValueError, RecursionError) as exc:
        raise error(f"invalid JSON: {exc}", path=str(path)) from None


def _no_constant(name: str) -> float:
    raise ParameterError(f"{name} is not a JSON number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not np.isfinite(value):
        raise ParameterError(f"number {text} is out of range")
    return value
