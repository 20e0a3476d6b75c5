"""The exception hierarchy: one base class, one error type per format or subsystem.

Every error raised for bad input names where the problem is (file, line/column, byte or
bit offset, frame, FAP) so that the CLI can print it as one line and exit non-zero. Every
error class of the package is defined here (the modules that raise them import them), so
this file is the whole list::

    Mpeg4faError
    ├── ParameterError (ValueError)       an argument outside what a function accepts
    ├── UnknownNameError (KeyError)       a FAP, viseme, FAPU, feature point, marker... name
    │   └── FapCodecError                 an unknown FAP codec name or container codec id
    ├── FapRangeError (ValueError)        a FAP value outside its range
    │   └── RawFapsError                  a FAP the raw stream cannot carry
    ├── FileFormatError (ValueError)      a file or stream that breaks its format
    │   ├── FapFileError, KeyFrameFileError, EpfError, RawFapError, HeadModelError,
    │   │   PhotoPointsError, MarkerSetError, C3DError, AudioError, VrtError, AsfError, Mp4Error
    │   ├── BitReadError                  a read past the end of a bit stream
    │   └── FbaStreamError → FbaTruncatedError, DctStreamError → DctTruncatedError
    ├── SpeechCodecError, VisemeMapError, PhoneRecognitionError, CaptureError,
    │   AnimationError, RenderError, PayloadError, TalkError, MuxError, ServeError,
    │   BrowserError, LipsyncError, LanguageError, EmotionError, UsageError
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["AnimationError", "AsfError", "AudioError", "BitReadError", "BrowserError", "C3DError",
           "CaptureError", "DctStreamError", "DctTruncatedError", "EmotionError", "EpfError",
           "FapCodecError", "FapFileError", "FapRangeError", "FbaStreamError", "FbaTruncatedError",
           "FileFormatError", "HeadModelError", "KeyFrameFileError", "LanguageError",
           "LipsyncError", "MarkerSetError", "Mp4Error", "Mpeg4faError", "MuxError",
           "ParameterError", "PayloadError", "PhoneRecognitionError", "PhotoPointsError",
           "RawFapError", "RawFapsError", "RenderError", "ServeError", "SpeechCodecError",
           "TalkError", "UnknownNameError", "UsageError", "VisemeMapError", "VrtError",
           "naming_file"]


class Mpeg4faError(Exception):
    """Base class of every error this package raises on purpose.

    ``about_input`` says whether the error is about the data being read or coded (then
    :func:`naming_file` names the user's file in it) or about the caller's options.
    """

    about_input = True


class ParameterError(Mpeg4faError, ValueError):
    """A function or option was given a value it does not accept (not a file's fault)."""

    about_input = False


class UnknownNameError(Mpeg4faError, KeyError):
    """A name or number that no table holds (FAP, group, viseme, expression, FAPU, feature
    point, marker, marker set, lip-sync table)."""

    def __str__(self) -> str:  # KeyError would print the message's repr()
        return str(self.args[0]) if self.args else ""


class FapCodecError(UnknownNameError):
    """An unknown FAP codec name or container codec id (``mpeg4fa.fap.codecs``)."""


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


class RawFapsError(FapRangeError):
    """A sequence to encode as a raw stream animates a FAP the raw stream cannot carry;
    ``remedy`` says how to drop them (the command line names its own option)."""

    def __init__(self, frame: int, fap: int,
                 remedy: str = "drop_other=True drops the others") -> None:
        super().__init__(f"the raw stream carries only FAPs 1, 2, 19-22 and 48-50; {remedy}",
                         frame=frame, fap=fap)


class FileFormatError(Mpeg4faError, ValueError):
    """A text or binary file does not follow its format.

    ``path`` is the file (or a placeholder such as ``"<input>"``), ``line``/``column`` are
    1-based for text formats, ``offset`` is a byte offset for binary formats; ``reason`` is
    the message without the location. The message is built from these fields, so
    :meth:`located` and :meth:`name_file` can add what a caller knows (the file name, a
    frame) without knowing the subclass.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 column: int | None = None, offset: int | None = None) -> None:
        super().__init__(message)
        self.path, self.line, self.column, self.offset = path, line, column, offset
        self.reason = message

    def location(self) -> str:
        """``path[:line[:column]][ at byte N]``."""
        loc = self.path or "<input>"
        if self.line is not None:
            loc += f":{self.line}"
            if self.column is not None:
                loc += f":{self.column}"
        if self.offset is not None:
            loc += f" at byte {self.offset}"
        return loc

    def detail(self) -> str:
        """The message after the location (subclasses add frame or bit positions)."""
        return self.reason

    def __str__(self) -> str:
        return f"{self.location()}: {self.detail()}"

    def located(self, **fields: Any) -> FileFormatError:
        """A copy of this error (same class) with ``fields`` (``path``, ``offset``, ``frame``,
        ...) set; the message follows."""
        new = type(self).__new__(type(self), *self.args)
        new.__dict__.update(self.__dict__)
        new.__dict__.update(fields)
        return new

    @property
    def names_a_file(self) -> bool:
        """False while the error only knows a placeholder (``<input>``, ``<fba stream>``)."""
        return bool(self.path and not self.path.startswith("<"))

    def name_file(self, path: str) -> None:
        """Label the error with the user's file ``path`` if it has only a placeholder."""
        if not self.names_a_file:
            self.path = str(path)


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


class KeyFrameFileError(FileFormatError):
    """Malformed key-frame JSON."""


class EpfError(FileFormatError):
    """Malformed encoder parameter file (``.epf``)."""


class RawFapError(FileFormatError):
    """Malformed raw FAP stream."""


class HeadModelError(FileFormatError):
    """A head-model blob or file set that does not follow docs/formats/head-model.md, or a
    head whose arrays do not fit together."""


class PhotoPointsError(FileFormatError):
    """A photo point file that is missing fields or holds unusable points."""


class MarkerSetError(FileFormatError):
    """Malformed marker-set JSON."""


class C3DError(FileFormatError):
    """Malformed or unsupported C3D file."""


class AudioError(FileFormatError):
    """An audio file could not be opened or holds no audio stream."""


class VrtError(FileFormatError):
    """A VRT stream does not follow docs/formats/vrt.md (names the stream and byte offset)."""


class Mp4Error(FileFormatError):
    """An MP4 file does not follow ISO/IEC 14496-12/-14 (names the file and byte offset)."""


class AsfError(FileFormatError):
    """An ASF file does not follow the ASF specification (names the file and byte offset)."""


class BitReadError(FileFormatError):
    """A read past the end of the data or a violated stuffing rule, at ``bit_offset``."""

    def __init__(self, message: str, *, bit_offset: int, path: str | None = None) -> None:
        super().__init__(message, path=path, offset=bit_offset // 8)
        self.bit_offset = bit_offset

    def __str__(self) -> str:
        text = f"bit {self.bit_offset}: {self.reason}"
        return f"{self.path}: {text}" if self.path else text


class FbaStreamError(FileFormatError):
    """Malformed or unsupported FBA face bitstream.

    ``bit_offset`` is the bit position in the stream (stream start = 0) and ``frame`` the
    0-based index of the frame being decoded, when known.
    """

    def __init__(self, message: str, *, bit_offset: int | None = None,
                 frame: int | None = None, path: str | None = None) -> None:
        super().__init__(message, path=path or "<fba stream>",
                         offset=None if bit_offset is None else bit_offset // 8)
        self.bit_offset, self.frame = bit_offset, frame

    def detail(self) -> str:
        where = []
        if self.frame is not None:
            where.append(f"frame {self.frame}")
        if self.bit_offset is not None:
            where.append(f"bit {self.bit_offset}")
        return f"{', '.join(where)}: {self.reason}" if where else self.reason

    def located(self, **fields: Any) -> FileFormatError:
        if fields.get("bit_offset") is not None:
            fields.setdefault("offset", fields["bit_offset"] // 8)
        return super().located(**fields)


class FbaTruncatedError(FbaStreamError):
    """The data ends inside a frame (more bytes may complete it)."""


class DctStreamError(FbaStreamError):
    """A DCT segment that breaks the syntax, at ``bit_offset`` in the stream (an
    :class:`FbaStreamError`, so the FBA decoder's strict and resync modes handle it)."""

    def __init__(self, message: str, *, bit_offset: int | None = None,
                 frame: int | None = None, path: str | None = None) -> None:
        if not message.startswith("DCT segment: "):
            message = f"DCT segment: {message}"
        super().__init__(message, bit_offset=bit_offset, frame=frame, path=path)


class DctTruncatedError(DctStreamError, FbaTruncatedError):
    """The data ends inside a DCT segment (a streaming decoder waits for more bytes)."""


class SpeechCodecError(Mpeg4faError, ValueError):
    """Speech could not be encoded or decoded (unknown codec, bad frame, bad parameters)."""


class VisemeMapError(Mpeg4faError, KeyError):
    """A phoneme or language without a viseme mapping."""

    def __str__(self) -> str:  # the message, not KeyError's quoted repr of it
        return str(self.args[0]) if self.args else ""


class PhoneRecognitionError(Mpeg4faError):
    """pocketsphinx could not be set up or gave no result."""


class CaptureError(Mpeg4faError, ValueError):
    """Capture data that cannot be processed (missing reference markers, bad options)."""


class AnimationError(Mpeg4faError, ValueError):
    """A head that cannot be animated, or FAP values of the wrong shape."""


class RenderError(Mpeg4faError, ValueError):
    """Bad input to the renderer: malformed mesh, camera, size or background."""


class PayloadError(Mpeg4faError, ValueError):
    """A FAP track or head asset cannot be built or rebuilt."""


class TalkError(Mpeg4faError, ValueError):
    """The talk pipeline was asked for something it cannot do."""


class MuxError(Mpeg4faError, ValueError):
    """The mux command line asks for something impossible."""


class LipsyncError(Mpeg4faError, ValueError):
    """Lip sync was asked for something it cannot do (a bad frame rate, stereo samples)."""


class LanguageError(Mpeg4faError, ValueError):
    """A transcript language we have no phonemiser for, or espeak-ng missing or failing."""


class EmotionError(Mpeg4faError, ValueError):
    """An emotion specification (``joy:30@1-2``) that cannot be parsed."""


class UsageError(Mpeg4faError, ValueError):
    """Command-line arguments that cannot work together or name something that is not
    there."""

    about_input = False


class ServeError(Mpeg4faError):
    """The served path is unusable (missing, not a directory or .vrt file), or the server
    cannot listen where it was asked to."""


class BrowserError(Mpeg4faError):
    """Chromium or its driver is missing or failed to start."""
