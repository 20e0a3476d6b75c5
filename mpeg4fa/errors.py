"""The exception hierarchy: one base class, one error type per format or subsystem.

Every error raised for bad input names where the problem is (file, line/column, byte or
bit offset, frame, FAP) so that the CLI can print it as one line and exit non-zero.
"""

from __future__ import annotations


class Mpeg4faError(Exception):
    """Base class of every error this package raises on purpose."""


class FapRangeError(Mpeg4faError, ValueError):
    """A FAP value lies outside its valid or codable range.

    ``frame`` is the 0-based frame index, ``fap`` the FAP number (1..68) and ``field`` the
    sub-field of FAP 1/2 (e.g. ``"viseme_blend"``) when relevant.
    """

    def __init__(self, message: str, *, frame: int | None = None, fap: int | None = None,
                 field: str | None = None, value: float | None = None) -> None:
        where = []
        if frame is not None:
            where.append(f"frame {frame}")
        if fap is not None:
            where.append(f"FAP {fap}")
        if field is not None:
            where.append(field)
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.frame, self.fap, self.field, self.value = frame, fap, field, value


class FileFormatError(Mpeg4faError, ValueError):
    """A text or binary file does not follow its format.

    ``path`` is the file (or ``"<stream>"``), ``line``/``column`` are 1-based for text
    formats, ``offset`` is a byte offset for binary formats.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 column: int | None = None, offset: int | None = None) -> None:
        loc = path or "<input>"
        if line is not None:
            loc += f":{line}"
            if column is not None:
                loc += f":{column}"
        if offset is not None:
            loc += f" at byte {offset}"
        super().__init__(f"{loc}: {message}")
        self.path, self.line, self.column, self.offset = path, line, column, offset
        self.reason = message


class FapFileError(FileFormatError):
    """Malformed ASCII ``.fap`` file."""


class EpfError(FileFormatError):
    """Malformed encoder parameter file (``.epf``)."""
