"""The one format detector, the file signatures, and the ``inspect``/``open`` registry.

:func:`sniff` tells every file kind mpeg4fa reads from its first :data:`HEAD_BYTES` bytes
(never from its name, except as a tie-breaker for a damaged C3D file): the containers
(``"vrt"``, ``"asf"``, ``"mp4"``), the FAP streams (the codec names of
:mod:`mpeg4fa.fap.codecs`: ``"arith"``, ``"dct"``, ``"raw"``; and ``"fap"``, the ASCII
file), ``"c3d"`` captures, the audio files the speech input takes (``"wav"``, ``"flac"``,
``"ogg"``, ``"aiff"``, ``"mp3"``) and the head-model blob the containers carry
(``"head"``). ``mpeg4fa inspect``, :func:`mpeg4fa.open`, the containers' reader
(:func:`mpeg4fa.container.files.read_talk`), the renderer's input
(:func:`mpeg4fa.decoder.source.open_source`), the CLI and
:func:`mpeg4fa.fap.codecs.detect_fap_stream` all ask it; no other module compares a file's
leading bytes (``tests/test_probe.py`` checks).

The bytes that identify a binary format (:data:`SIGNATURES`) are written here once; the
formats' writers and readers take them from :func:`signature` and :func:`matches`. This
module sits below the formats it detects, so it reaches them by module name: each kind's
prober module defines a ``PROBER`` (:class:`Prober`), and the FBA modes are told apart by
the codec table's ``detect`` (the first intra frame's ``coding_type``).
"""

from __future__ import annotations

import importlib
import re
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mpeg4fa.errors import FileFormatError

__all__ = ["C3D_BLOCK", "C3D_KEY", "C3D_PROCESSORS", "FAP_TEXT", "FILE_KINDS", "HEAD_BYTES",
           "RAW", "SIGNATURES", "FileKind", "Prober", "describe", "detect", "detect_bytes",
           "matches", "open_file", "probe", "prober", "signature", "sniff"]

#: How many leading bytes the detector sees.
HEAD_BYTES = 4096

#: The raw FAP stream's kind, also its codec name (:mod:`mpeg4fa.fap.codecs`).
RAW = "raw"
#: ``kind`` → ``(offset, bytes)`` parts that all must match. The ASF Header Object GUID
#: (ASF 01.20.03 §10.1) is stored in Windows layout; ``ftyp`` must be the first MP4 box
#: (14496-12 §4.3); ``FAPR``, ``VRTS`` and ``M4HM`` are ours (docs/formats/).
SIGNATURES: dict[str, tuple[tuple[int, bytes], ...]] = {
    "vrt": ((0, b"VRTS"),),
    "asf": ((0, uuid.UUID("75B22630-668E-11CF-A6D9-00AA0062CE6C").bytes_le),),
    "mp4": ((4, b"ftyp"),),
    RAW: ((0, b"FAPR"),),
    "head": ((0, b"M4HM"),),
    "wav": ((0, b"RIFF"), (8, b"WAVE")),
    "flac": ((0, b"fLaC"),),
    "ogg": ((0, b"OggS"),),
    "aiff": ((0, b"FORM"), (8, b"AIFF")),
    # our choice: an MP3 is recognised by its ID3v2 tag only; a bare frame sync (11 set bits)
    # is too weak a signature to claim a file by
    "mp3": ((0, b"ID3"),),
}
#: The ASCII ``.fap`` file, the one FAP format that is not a codec.
FAP_TEXT = "fap"
#: C3D processor type (byte 4 of the parameter block) → byte order of the floats.
C3D_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
#: Byte 1 of every C3D file, and the size of its blocks (C3D.org user guide, header section).
C3D_KEY = 0x50
C3D_BLOCK = 512
#: The header line of an ASCII FAP file: a ``2.x`` version first (its first non-comment line).
_FAP_HEADER = re.compile(r"2\.[0-9]")
_CODECS = "mpeg4fa.fap.codecs"


@dataclass(frozen=True)
class FileKind:
    """A file kind that is not a FAP codec: what messages call it, and the module whose
    ``PROBER`` describes and opens it (None: not a file mpeg4fa reads on its own)."""

    description: str
    prober: str | None


#: The kinds :func:`sniff` returns besides the FAP codecs (whose entries,
#: :class:`mpeg4fa.fap.codecs.FapCodec`, hold their description and prober).
FILE_KINDS: dict[str, FileKind] = {
    "vrt": FileKind("a VRT stream", "mpeg4fa.container.vrt._probe"),
    "asf": FileKind("an ASF file", "mpeg4fa.container.asf._probe"),
    "mp4": FileKind("an MP4 file", "mpeg4fa.container.mp4._probe"),
    FAP_TEXT: FileKind("an ASCII .fap file", "mpeg4fa.fap.fapfile"),
    "c3d": FileKind("a C3D capture", "mpeg4fa.capture.c3d_io"),
    "head": FileKind("a head-model blob (a VRT/ASF header packet)", None),
    "wav": FileKind("a WAV audio file", "mpeg4fa.speech.audio"),
    "flac": FileKind("a FLAC audio file", "mpeg4fa.speech.audio"),
    "ogg": FileKind("an Ogg audio file", "mpeg4fa.speech.audio"),
    "aiff": FileKind("an AIFF audio file", "mpeg4fa.speech.audio"),
    "mp3": FileKind("an MP3 audio file", "mpeg4fa.speech.audio"),
}


@dataclass(frozen=True)
class Prober:
    """How to describe and read one file format (its kind comes from :func:`sniff`).

    ``probe(path, show_frames)`` returns an ffprobe-like dict with at least ``format``;
    ``open(path)`` reads the file into its record (a ``Talk``, a ``FapSequence``,
    ``C3DData``, audio samples).
    """

    name: str
    probe: Callable[[str, bool], dict]
    open: Callable[[str], object]


def signature(kind: str) -> bytes:
    """The bytes a file of ``kind`` starts with (what its writer writes)."""
    return SIGNATURES[kind][0][1]


def matches(data: bytes, kind: str) -> bool:
    """Whether ``data`` carries the signature of ``kind`` (:data:`SIGNATURES`)."""
    return all(data[off:off + len(magic)] == magic for off, magic in SIGNATURES[kind])


def _fap_codecs() -> dict[str, Any]:
    return importlib.import_module(_CODECS).fap_codecs()


def _is_fap_text(head: bytes) -> bool:
    if b"\x00" in head:
        return False
    for line in head.decode("latin-1").splitlines():  # latin-1: comments may hold any byte
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            return _FAP_HEADER.match(stripped) is not None
    return False


def _is_c3d(head: bytes, path: str) -> bool:
    """The C3D key (byte 1 = 0x50, parameter block ≥ 2) and a valid processor byte in the
    parameter block; a file with the key but no valid processor byte in the first
    :data:`HEAD_BYTES` is still a C3D file when named ``.c3d``, so that it gets a C3D error
    rather than "unrecognised format". Our choice: the processor byte must be seen, else
    every file whose second byte is ``P`` (a PNG: ``\\x89PNG``) would be claimed."""
    if len(head) < 2 or head[1] != C3D_KEY or head[0] < 2:
        return False
    start = (head[0] - 1) * C3D_BLOCK
    return (start + 4 <= len(head) and head[start + 3] in C3D_PROCESSORS
            or path.lower().endswith(".c3d"))


def sniff(head: bytes, path: str = "") -> str | None:
    """The kind of a file whose first bytes are ``head`` (see the module docstring), None
    if mpeg4fa knows no such file; ``path`` only breaks a tie for damaged C3D files."""
    head = head[:HEAD_BYTES]
    for kind in SIGNATURES:
        if matches(head, kind):
            return kind
    if _is_fap_text(head):  # before the FBA modes: an FBA stream starts with zero bytes,
        return FAP_TEXT     # and a .fap file need not load the codecs
    for codec in _fap_codecs().values():  # the FBA modes, by their first intra frame
        if codec.detect(head):
            return str(codec.name)
    if _is_c3d(head, path):
        return "c3d"
    return None


def describe(kind: str) -> str:
    """What messages call a file of ``kind`` ("a VRT stream", "an FBA stream (DCT)")."""
    if kind in FILE_KINDS:
        return FILE_KINDS[kind].description
    return str(_fap_codecs()[kind].description)


def prober(kind: str) -> Prober | None:
    """The prober of ``kind``; None for a kind mpeg4fa does not read as a file."""
    module = FILE_KINDS[kind].prober if kind in FILE_KINDS else _fap_codecs()[kind].prober
    return None if module is None else importlib.import_module(module).PROBER


def detect_bytes(head: bytes, path: str = "") -> Prober | None:
    """The prober of a file whose first :data:`HEAD_BYTES` bytes are ``head``; None if no
    format mpeg4fa reads recognises it."""
    kind = sniff(head, path)
    return None if kind is None else prober(kind)


def detect(path: str | Path) -> Prober:
    """The prober of the file at ``path``; :class:`FileFormatError` if there is none."""
    path = str(path)
    with open(path, "rb") as fh:
        head = fh.read(HEAD_BYTES)
    kind = sniff(head, path)
    if kind is None:
        raise FileFormatError("unrecognised file format", path=path, offset=0)
    found = prober(kind)
    if found is None:
        raise FileFormatError(f"{describe(kind)}, not a file mpeg4fa reads on its own",
                              path=path, offset=0)
    return found


def probe(path: str | Path, show_frames: bool = False) -> dict:
    """Describe the file at ``path`` (format detected from its bytes)."""
    return detect(path).probe(str(path), show_frames)


def open_file(path: str | Path) -> object:
    """Read the file at ``path`` into its record, whatever its format (detected from its
    bytes): :func:`mpeg4fa.open`."""
    return detect(path).open(str(path))
