"""The exception hierarchy: one base class, one error type per format or subsystem.

Every error raised for bad input names where the problem is (file, line/column, byte or
bit offset, frame, FAP) so that the CLI can print it as one line and exit non-zero.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


class Mpeg4faError(Exception):
    """Base class of every error this package raises on purpose.

    ``about_input`` says whether the error is about the data being read or coded (then
    :func:`naming_file` names the user's file in it) or about the caller's options.
    """

    about_input = True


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
        self.path, self.line, self.column, self.offset = path, line, column, offset
        self.reason = message
        self._detail = message
        super().__init__(self._located())

    def _located(self) -> str:
        loc = self.path or "<input>"
        if self.line is not None:
            loc += f":{self.line}"
            if self.column is not None:
                loc += f":{self.column}"
        if self.offset is not None:
            loc += f" at byte {self.offset}"
        return f"{loc}: {self._detail}"

    @property
    def names_a_file(self) -> bool:
        """False while the error only knows a placeholder (``<input>``, ``<fba stream>``)."""
        return bool(self.path and not self.path.startswith("<"))

    def name_file(self, path: str) -> None:
        """Label the error with the user's file ``path`` if it has only a placeholder."""
        if not self.names_a_file:
            self.path = str(path)
            self.args = (self._located(),)


@contextmanager
def naming_file(path: str | Path | None) -> Iterator[None]:
    """Errors raised inside name the user's file ``path``: a :class:`FileFormatError` with a
    placeholder gets ``path`` as its file, any other :class:`Mpeg4faError` (e.g. a
    :class:`FapRangeError` of an encoder) whose message does not name it gets the prefix
    ``path: ``. For library code that parses bytes without knowing where they came from.
    ``None`` changes nothing."""
    if path is None:
        yield
        return
    try:
        yield
    except FileFormatError as exc:
        exc.name_file(str(path))
        raise
    except Mpeg4faError as exc:
        if exc.about_input and str(path) not in str(exc):
            exc.args = (f"{path}: {exc}",)
        raise


class FapFileError(FileFormatError):
    """Malformed ASCII ``.fap`` file."""


class EpfError(FileFormatError):
    """Malformed encoder parameter file (``.epf``)."""
