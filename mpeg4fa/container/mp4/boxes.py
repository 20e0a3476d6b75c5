"""ISO base media file format boxes (ISO/IEC 14496-12, MP4: 14496-14): one class per box,
registered by its four-character type, symmetric ``parse_body``/``render_body``.

Every box is size (32 bits, big-endian, header included; 1 = a 64-bit size follows, 0 = up
to the end of the enclosing data) + type (4 bytes) + body. A box this module does not
interpret is kept as :class:`RawBox` and rendered back unchanged. Every read goes through
:class:`Reader`, which is bounded by the enclosing box, so a count or size can never make
the parser read or allocate beyond the bytes present.
"""

from __future__ import annotations

import builtins
import struct
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, TypeVar

from mpeg4fa._bytes import ByteReader
from mpeg4fa.errors import Mp4Error
from mpeg4fa.probe import signature

__all__ = ["BOXES", "HEADER_SIZE", "MAX_DEPTH", "TRACK_ENABLED", "UNITY_MATRIX",
           "AudioSampleEntry", "AvcEntry", "Box", "ChunkOffset", "ChunkOffset64",
           "CompactSampleSize", "CompositionOffset", "ContainerBox", "DataEntryUrl",
           "DataInformation", "DataReference", "EditList", "Edits", "ElementaryStreamDescriptor",
           "FileType", "FullBox", "Handler", "KnownBox", "Media", "MediaData", "MediaHeader",
           "MediaInformation", "Movie", "MovieHeader", "Mp4AudioEntry", "Mp4SystemsEntry",
           "Mp4VisualEntry", "NullMediaHeader", "ObjectDescriptorBox", "OpusEntry", "RawBox",
           "Reader", "SampleDescription", "SampleEntry", "SampleSize", "SampleTable",
           "SampleToChunk", "SoundMediaHeader", "SyncSample", "TimeToSample", "Track",
           "TrackHeader", "VideoMediaHeader", "VisualSampleEntry", "parse_box", "parse_boxes",
           "parse_file", "register", "render_boxes"]

HEADER_SIZE = 8
#: Our choice: boxes nest at most this deep (a damaged file cannot recurse without end).
MAX_DEPTH = 16


class Reader(ByteReader):
    """Bounds-checked big-endian reads from ``data[pos:end]``; errors name the file offset
    ``base + pos``. ``file_size`` is the whole file's (what any count of samples is bounded
    by); ``depth`` how deep in the box tree the reader is."""

    ORDER = ">"
    ERROR = Mp4Error

    def __init__(self, data: bytes, base: int = 0, path: str | None = None,
                 depth: int = 0, file_size: int | None = None) -> None:
        super().__init__(data, base, path)
        self.depth = depth
        self.file_size = len(data) if file_size is None else file_size

    def u8(self) -> int:
        return self.unpack("B")[0]

    def u16(self) -> int:
        return self.unpack("H")[0]

    def u32(self) -> int:
        return self.unpack("I")[0]

    def u64(self) -> int:
        return self.unpack("Q")[0]

    def count(self, entry_bytes: int) -> int:
        """A 32-bit entry count, checked against the bytes left (``entry_bytes`` each)."""
        n = self.u32()
        if n * entry_bytes > self.left:
            self.pos -= 4
            raise self.fail(f"{n} entries of {entry_bytes} bytes do not fit in the "
                            f"{self.left - 4} bytes left")
        return n

    def sub(self, n: int) -> Reader:
        """A reader over the next ``n`` bytes (consumed here), one level deeper."""
        start = self.pos
        data = self.take(n)
        if self.depth + 1 > MAX_DEPTH:
            self.pos = start
            raise self.fail(f"boxes nested deeper than {MAX_DEPTH}")
        return Reader(data, self.base + start, self.path, self.depth + 1, self.file_size)


BOXES: dict[bytes, type[KnownBox]] = {}
_K = TypeVar("_K", bound="KnownBox")


def register(cls: type[_K]) -> type[_K]:
    BOXES[cls.TYPE] = cls
    return cls


class Box(ABC):
    """Base of all boxes: ``TYPE`` is the four-character code; each box renders its body
    (the types this reader interprets also parse it: :class:`KnownBox`)."""

    TYPE: ClassVar[bytes]

    @property
    def type(self) -> bytes:
        return self.TYPE

    @abstractmethod
    def render_body(self) -> bytes:
        """The bytes after the box header."""

    def render(self) -> bytes:
        body = self.render_body()
        size = HEADER_SIZE + len(body)
        if size > 0xFFFFFFFF:
            return struct.pack(">I4sQ", 1, self.type, size + 8) + body
        return struct.pack(">I4s", size, self.type) + body

    def children_of(self, kind: builtins.type[_K]) -> list[_K]:
        return [b for b in getattr(self, "children", ()) if isinstance(b, kind)]

    def child(self, kind: builtins.type[_K]) -> _K | None:
        found = self.children_of(kind)
        return found[0] if found else None


class KnownBox(Box):
    """A box of a type this reader interprets (registered by ``TYPE``): parsed from its body."""

    @classmethod
    @abstractmethod
    def parse_body(cls, r: Reader) -> Box:
        """The box whose body ``r`` holds."""



@dataclass
class RawBox(Box):
    """A box kept as bytes (not interpreted here)."""

    raw_type: bytes
    body: bytes = b""

    @property
    def type(self) -> bytes:
        return self.raw_type

    def render_body(self) -> bytes:
        return self.body


def parse_box(r: Reader, parent: bytes = b"") -> Box:
    """The box at the reader's position (its header checked against the bytes left)."""
    start = r.pos
    if r.left < HEADER_SIZE:
        raise r.fail(f"box header needs 8 bytes, only {r.left} left")
    size, kind = r.unpack("I4s")
    header = HEADER_SIZE
    if size == 1:
        size, header = r.u64(), 16
    elif size == 0:
        size = r.left + HEADER_SIZE
    if size < header or size - header > r.left:
        r.pos = start
        raise r.fail(f"box {kind!r} has size {size}, {r.left} bytes are left")
    body = r.sub(size - header)
    cls = BOXES.get(kind)
    if cls is None:
        return RawBox(kind, body.data)
    box = cls.parse_body(body)
    if body.left:
        raise body.fail(f"{body.left} bytes left over at the end of box {kind!r}")
    return box


def parse_boxes(r: Reader) -> list[Box]:
    """Boxes back to back until the reader is exhausted."""
    out = []
    while r.left:
        out.append(parse_box(r))
    return out


def render_boxes(boxes: list[Box]) -> bytes:
    return b"".join(b.render() for b in boxes)


# -- containers --------------------------------------------------------------------------

@dataclass
class ContainerBox(KnownBox):
    """A box that holds only boxes."""

    children: list[Box] = field(default_factory=list)

    def render_body(self) -> bytes:
        return render_boxes(self.children)

    @classmethod
    def parse_body(cls, r: Reader) -> ContainerBox:
        return cls(parse_boxes(r))


@register
@dataclass
class Movie(ContainerBox):
    """``moov``: the movie's metadata (14496-12 §8.2.1)."""

    TYPE: ClassVar[bytes] = b"moov"


@register
@dataclass
class Track(ContainerBox):
    """``trak``: one track (§8.3.1)."""

    TYPE: ClassVar[bytes] = b"trak"


@register
@dataclass
class Edits(ContainerBox):
    """``edts``: the edit list's container (§8.6.5)."""

    TYPE: ClassVar[bytes] = b"edts"


@register
@dataclass
class Media(ContainerBox):
    """``mdia``: the track's media (§8.4.1)."""

    TYPE: ClassVar[bytes] = b"mdia"


@register
@dataclass
class MediaInformation(ContainerBox):
    """``minf`` (§8.4.4)."""

    TYPE: ClassVar[bytes] = b"minf"


@register
@dataclass
class DataInformation(ContainerBox):
    """``dinf`` (§8.7.1)."""

    TYPE: ClassVar[bytes] = b"dinf"


@register
@dataclass
class SampleTable(ContainerBox):
    """``stbl``: the sample tables (§8.5.1)."""

    TYPE: ClassVar[bytes] = b"stbl"


@dataclass
class FullBox(KnownBox):
    """A box with a version (8 bits) and flags (24 bits) before its fields."""

    version: int = 0
    flags: int = 0

    def full_header(self) -> bytes:
        return struct.pack(">I", (self.version << 24) | self.flags)

    @staticmethod
    def read_full(r: Reader) -> tuple[int, int]:
        v = r.u32()
        return v >> 24, v & 0xFFFFFF


# -- file level --------------------------------------------------------------------------

@register
@dataclass
class FileType(KnownBox):
    """``ftyp`` (§4.3): major brand, minor version, compatible brands."""

    major: bytes = b"isom"
    minor: int = 0
    compatible: list[bytes] = field(default_factory=list)
    TYPE: ClassVar[bytes] = signature("mp4")  # the box every MP4 file starts with

    def render_body(self) -> bytes:
        return self.major + struct.pack(">I", self.minor) + b"".join(self.compatible)

    @classmethod
    def parse_body(cls, r: Reader) -> FileType:
        major, minor = r.take(4), r.u32()
        if r.left % 4:
            raise r.fail("compatible brands are not whole four-character codes")
        return cls(major, minor, [r.take(4) for _ in range(r.left // 4)])


@register
@dataclass
class MediaData(KnownBox):
    """``mdat`` (§8.1.1): the samples; ``offset`` is where the payload starts in the file
    when parsed."""

    data: bytes = b""
    offset: int = 0
    TYPE: ClassVar[bytes] = b"mdat"

    def render_body(self) -> bytes:
        return self.data

    @classmethod
    def parse_body(cls, r: Reader) -> MediaData:
        start = r.base + r.pos
        return cls(r.take(r.left), start)


@register
@dataclass
class ObjectDescriptorBox(FullBox):
    """``iods`` (14496-14 §6.2): the initial object descriptor, as descriptor bytes
    (:mod:`mpeg4fa.container.mp4.descriptors`)."""

    descriptor: bytes = b""
    TYPE: ClassVar[bytes] = b"iods"

    def render_body(self) -> bytes:
        return self.full_header() + self.descriptor

    @classmethod
    def parse_body(cls, r: Reader) -> ObjectDescriptorBox:
        v, f = cls.read_full(r)
        return cls(v, f, r.take(r.left))


# -- headers -----------------------------------------------------------------------------

#: The unity matrix of mvhd/tkhd (16.16, 16.16, 2.30 fixed point).
UNITY_MATRIX = struct.pack(">9i", 0x10000, 0, 0, 0, 0x10000, 0, 0, 0, 0x40000000)


def _times(r: Reader, version: int) -> tuple[int, int]:
    return r.unpack("QQ") if version == 1 else r.unpack("II")


def _pack_times(version: int, *values: int) -> bytes:
    return struct.pack(">" + ("Q" if version == 1 else "I") * len(values), *values)


@register
@dataclass
class MovieHeader(FullBox):
    """``mvhd`` (§8.2.2): timescale (units per second), duration (in them), next track ID.
    Rate, volume, matrix and the pre-defined words are kept as ``middle`` (76 bytes)."""

    creation: int = 0
    modification: int = 0
    timescale: int = 1000
    duration: int = 0
    middle: bytes = struct.pack(">IH10x", 0x10000, 0x100) + UNITY_MATRIX + bytes(24)
    next_track_id: int = 1
    TYPE: ClassVar[bytes] = b"mvhd"

    def render_body(self) -> bytes:
        return (self.full_header() + _pack_times(self.version, self.creation,
                                                 self.modification)
                + struct.pack(">I", self.timescale) + _pack_times(self.version, self.duration)
                + self.middle + struct.pack(">I", self.next_track_id))

    @classmethod
    def parse_body(cls, r: Reader) -> MovieHeader:
        v, f = cls.read_full(r)
        creation, modification = _times(r, v)
        timescale = r.u32()
        duration = r.u64() if v == 1 else r.u32()
        return cls(v, f, creation, modification, timescale, duration, r.take(76), r.u32())


#: tkhd flags: track enabled, in movie, in preview.
TRACK_ENABLED = 0x7


@register
@dataclass
class TrackHeader(FullBox):
    """``tkhd`` (§8.3.2): track ID, duration in the movie timescale, width/height (16.16).
    Layer, alternate group, volume and matrix are kept as ``middle`` (52 bytes)."""

    creation: int = 0
    modification: int = 0
    track_id: int = 1
    duration: int = 0
    middle: bytes = bytes(16) + UNITY_MATRIX
    width: int = 0
    height: int = 0
    TYPE: ClassVar[bytes] = b"tkhd"

    def render_body(self) -> bytes:
        return (self.full_header() + _pack_times(self.version, self.creation,
                                                 self.modification)
                + struct.pack(">II", self.track_id, 0) + _pack_times(self.version, self.duration)
                + self.middle + struct.pack(">II", self.width, self.height))

    @classmethod
    def parse_body(cls, r: Reader) -> TrackHeader:
        v, f = cls.read_full(r)
        creation, modification = _times(r, v)
        track_id, _ = r.unpack("II")
        duration = r.u64() if v == 1 else r.u32()
        middle = r.take(52)
        width, height = r.unpack("II")
        return cls(v, f, creation, modification, track_id, duration, middle, width, height)


@register
@dataclass
class MediaHeader(FullBox):
    """``mdhd`` (§8.4.2): the media's timescale and duration, ISO 639-2 language."""

    creation: int = 0
    modification: int = 0
    timescale: int = 1000
    duration: int = 0
    language: int = 0x55C4  # "und"
    TYPE: ClassVar[bytes] = b"mdhd"

    def render_body(self) -> bytes:
        return (self.full_header() + _pack_times(self.version, self.creation,
                                                 self.modification)
                + struct.pack(">I", self.timescale) + _pack_times(self.version, self.duration)
                + struct.pack(">HH", self.language, 0))

    @classmethod
    def parse_body(cls, r: Reader) -> MediaHeader:
        v, f = cls.read_full(r)
        creation, modification = _times(r, v)
        timescale = r.u32()
        duration = r.u64() if v == 1 else r.u32()
        language, _ = r.unpack("HH")
        return cls(v, f, creation, modification, timescale, duration, language)


@register
@dataclass
class Handler(FullBox):
    """``hdlr`` (§8.4.3): the handler type (``vide``, ``soun``, ...) and a name;
    ``pre_defined`` and ``reserved`` are 0 in MP4 (QuickTime writes its component type,
    manufacturer and flags there)."""

    handler: bytes = b"vide"
    name: bytes = b"\0"
    pre_defined: int = 0
    reserved: bytes = bytes(12)
    TYPE: ClassVar[bytes] = b"hdlr"

    def render_body(self) -> bytes:
        return (self.full_header() + struct.pack(">I4s", self.pre_defined, self.handler)
                + self.reserved + self.name)

    @classmethod
    def parse_body(cls, r: Reader) -> Handler:
        v, f = cls.read_full(r)
        pre_defined, handler = r.unpack("I4s")
        reserved = r.take(12)
        return cls(v, f, handler, r.take(r.left), pre_defined, reserved)


@register
@dataclass
class VideoMediaHeader(FullBox):
    """``vmhd`` (§12.1.2): graphics mode and colour (flags = 1 by the standard)."""

    flags: int = 1
    rest: bytes = bytes(8)
    TYPE: ClassVar[bytes] = b"vmhd"

    def render_body(self) -> bytes:
        return self.full_header() + self.rest

    @classmethod
    def parse_body(cls, r: Reader) -> VideoMediaHeader:
        v, f = cls.read_full(r)
        return cls(v, f, r.take(8))


@register
@dataclass
class SoundMediaHeader(FullBox):
    """``smhd`` (§12.2.2): balance (8.8 fixed point)."""

    balance: int = 0
    TYPE: ClassVar[bytes] = b"smhd"

    def render_body(self) -> bytes:
        return self.full_header() + struct.pack(">hH", self.balance, 0)

    @classmethod
    def parse_body(cls, r: Reader) -> SoundMediaHeader:
        v, f = cls.read_full(r)
        balance, _ = r.unpack("hH")
        return cls(v, f, balance)


@register
@dataclass
class NullMediaHeader(FullBox):
    """``nmhd`` (§8.4.5.2): the media header of streams that are neither audio nor video."""

    TYPE: ClassVar[bytes] = b"nmhd"

    def render_body(self) -> bytes:
        return self.full_header()

    @classmethod
    def parse_body(cls, r: Reader) -> NullMediaHeader:
        return cls(*cls.read_full(r))


@register
@dataclass
class DataReference(FullBox):
    """``dref`` (§8.7.2): data entries (``url `` boxes)."""

    children: list[Box] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"dref"

    def render_body(self) -> bytes:
        return self.full_header() + struct.pack(">I", len(self.children)) + render_boxes(
            self.children)

    @classmethod
    def parse_body(cls, r: Reader) -> DataReference:
        v, f = cls.read_full(r)
        n = r.count(HEADER_SIZE)
        return cls(v, f, [parse_box(r) for _ in range(n)])


@register
@dataclass
class DataEntryUrl(FullBox):
    """``url `` (§8.7.2): flags = 1 means the media data is in this file."""

    flags: int = 1
    location: bytes = b""
    TYPE: ClassVar[bytes] = b"url "

    def render_body(self) -> bytes:
        return self.full_header() + self.location

    @classmethod
    def parse_body(cls, r: Reader) -> DataEntryUrl:
        v, f = cls.read_full(r)
        return cls(v, f, r.take(r.left))


@register
@dataclass
class EditList(FullBox):
    """``elst`` (§8.6.6): (segment duration in the movie timescale, media time, rate)."""

    entries: list[tuple[int, int, int]] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"elst"

    def render_body(self) -> bytes:
        fmt = ">Qqi" if self.version == 1 else ">Iii"
        return (self.full_header() + struct.pack(">I", len(self.entries))
                + b"".join(struct.pack(fmt, *e) for e in self.entries))

    @classmethod
    def parse_body(cls, r: Reader) -> EditList:
        v, f = cls.read_full(r)
        fmt = "Qqi" if v == 1 else "Iii"
        n = r.count(struct.calcsize(">" + fmt))
        return cls(v, f, [r.unpack(fmt) for _ in range(n)])


# -- sample tables -----------------------------------------------------------------------

@register
@dataclass
class SampleDescription(FullBox):
    """``stsd`` (§8.5.2): the sample entries."""

    children: list[Box] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stsd"

    def render_body(self) -> bytes:
        return self.full_header() + struct.pack(">I", len(self.children)) + render_boxes(
            self.children)

    @classmethod
    def parse_body(cls, r: Reader) -> SampleDescription:
        v, f = cls.read_full(r)
        n = r.count(HEADER_SIZE)
        return cls(v, f, [parse_box(r) for _ in range(n)])


@dataclass
class _PairTable(FullBox):
    """A full box holding ``entry_count`` pairs of 32-bit numbers."""

    entries: list[tuple[int, int]] = field(default_factory=list)
    SIGNED: ClassVar[bool] = False

    def _fmt(self) -> str:
        return ">Ii" if self.SIGNED and self.version == 1 else ">II"

    def render_body(self) -> bytes:
        fmt = self._fmt()
        return (self.full_header() + struct.pack(">I", len(self.entries))
                + b"".join(struct.pack(fmt, *e) for e in self.entries))

    @classmethod
    def parse_body(cls, r: Reader) -> _PairTable:
        v, f = cls.read_full(r)
        n = r.count(8)
        box = cls(v, f)
        fmt = box._fmt()
        data = r.take(8 * n)
        box.entries = list(struct.iter_unpack(fmt, data))
        return box


@register
@dataclass
class TimeToSample(_PairTable):
    """``stts`` (§8.6.1.2): runs of (sample count, sample duration in the media timescale)."""

    TYPE: ClassVar[bytes] = b"stts"


@register
@dataclass
class CompositionOffset(_PairTable):
    """``ctts`` (§8.6.1.3): runs of (sample count, composition offset); signed in version 1."""

    SIGNED: ClassVar[bool] = True
    TYPE: ClassVar[bytes] = b"ctts"


@register
@dataclass
class SyncSample(FullBox):
    """``stss`` (§8.6.2): the 1-based numbers of the sync (random access) samples."""

    numbers: list[int] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stss"

    def render_body(self) -> bytes:
        return (self.full_header() + struct.pack(f">I{len(self.numbers)}I", len(self.numbers),
                                                 *self.numbers))

    @classmethod
    def parse_body(cls, r: Reader) -> SyncSample:
        v, f = cls.read_full(r)
        n = r.count(4)
        return cls(v, f, list(struct.unpack(f">{n}I", r.take(4 * n))))


@register
@dataclass
class SampleToChunk(FullBox):
    """``stsc`` (§8.7.4): runs of (first chunk, samples per chunk, sample description)."""

    entries: list[tuple[int, int, int]] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stsc"

    def render_body(self) -> bytes:
        return (self.full_header() + struct.pack(">I", len(self.entries))
                + b"".join(struct.pack(">III", *e) for e in self.entries))

    @classmethod
    def parse_body(cls, r: Reader) -> SampleToChunk:
        v, f = cls.read_full(r)
        n = r.count(12)
        return cls(v, f, list(struct.iter_unpack(">III", r.take(12 * n))))


@register
@dataclass
class SampleSize(FullBox):
    """``stsz`` (§8.7.3.2): one size for all samples, or one 32-bit size per sample."""

    sizes: list[int] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stsz"

    def render_body(self) -> bytes:
        n = len(self.sizes)
        if n and all(s == self.sizes[0] for s in self.sizes):
            return self.full_header() + struct.pack(">II", self.sizes[0], n)
        return self.full_header() + struct.pack(f">II{n}I", 0, n, *self.sizes)

    @classmethod
    def parse_body(cls, r: Reader) -> SampleSize:
        v, f = cls.read_full(r)
        size = r.u32()
        if size:
            n = r.u32()
            # A constant size costs no table: the samples must fit in the file.
            if n * size > r.file_size:
                r.pos -= 4
                raise r.fail(f"{n} samples of {size} bytes do not fit in a file of "
                             f"{r.file_size} bytes")
            return cls(v, f, [size] * n)
        n = r.count(4)
        return cls(v, f, list(struct.unpack(f">{n}I", r.take(4 * n))))


@register
@dataclass
class CompactSampleSize(FullBox):
    """``stz2`` (§8.7.3.3): per-sample sizes in 4-, 8- or 16-bit fields."""

    field_size: int = 8
    sizes: list[int] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stz2"

    def render_body(self) -> bytes:
        n = len(self.sizes)
        head = self.full_header() + struct.pack(">3xBI", self.field_size, n)
        if self.field_size == 16:
            return head + struct.pack(f">{n}H", *self.sizes)
        if self.field_size == 8:
            return head + bytes(self.sizes)
        padded = list(self.sizes) + [0] * (n % 2)
        return head + bytes((a << 4) | b for a, b in zip(padded[::2], padded[1::2],
                                                         strict=True))

    @classmethod
    def parse_body(cls, r: Reader) -> CompactSampleSize:
        v, f = cls.read_full(r)
        r.take(3)
        field_size = r.u8()
        if field_size not in (4, 8, 16):
            r.pos -= 1
            raise r.fail(f"stz2 field size {field_size} is not 4, 8 or 16")
        n = r.u32()
        nbytes = (n * field_size + 7) // 8
        data = r.take(nbytes)
        if field_size == 16:
            sizes = list(struct.unpack(f">{n}H", data))
        elif field_size == 8:
            sizes = list(data)
        else:
            sizes = [x for b in data for x in (b >> 4, b & 15)][:n]
        return cls(v, f, field_size, sizes)


@register
@dataclass
class ChunkOffset(FullBox):
    """``stco`` (§8.7.5): the file offset of each chunk (32 bits)."""

    offsets: list[int] = field(default_factory=list)
    TYPE: ClassVar[bytes] = b"stco"
    FMT: ClassVar[str] = "I"

    def render_body(self) -> bytes:
        n = len(self.offsets)
        return self.full_header() + struct.pack(f">I{n}{self.FMT}", n, *self.offsets)

    @classmethod
    def parse_body(cls, r: Reader) -> ChunkOffset:
        v, f = cls.read_full(r)
        width = struct.calcsize(">" + cls.FMT)
        n = r.count(width)
        return cls(v, f, list(struct.unpack(f">{n}{cls.FMT}", r.take(width * n))))


@register
@dataclass
class ChunkOffset64(ChunkOffset):
    """``co64`` (§8.7.5): chunk offsets in 64 bits."""

    TYPE: ClassVar[bytes] = b"co64"
    FMT: ClassVar[str] = "Q"


# -- sample entries ----------------------------------------------------------------------

@dataclass
class SampleEntry(KnownBox):
    """Base of the sample entries (§8.5.2.2): 6 reserved bytes, data reference index, then
    the entry's fields and child boxes."""

    data_reference_index: int = 1
    children: list[Box] = field(default_factory=list)
    #: Bytes of the entry's own fields (after the data reference index) before its boxes.
    FIELDS: ClassVar[int] = 0

    def fields(self) -> bytes:
        return b""

    def render_body(self) -> bytes:
        return (bytes(6) + struct.pack(">H", self.data_reference_index) + self.fields()
                + render_boxes(self.children))

    @classmethod
    def parse_body(cls, r: Reader) -> SampleEntry | RawBox:
        r.take(6)
        dri = r.u16()
        entry = cls(dri)
        entry.read_fields(r)
        entry.children = parse_boxes(r)
        return entry

    def read_fields(self, r: Reader) -> None:
        return None


@dataclass
class VisualSampleEntry(SampleEntry):
    """Visual sample entry (§12.1.3): width and height in pixels, compressor name."""

    width: int = 0
    height: int = 0
    compressor: bytes = b""
    depth: int = 0x18

    def fields(self) -> bytes:
        name = self.compressor[:31]
        return (struct.pack(">16xHHIIIH", self.width, self.height, 0x00480000, 0x00480000, 0, 1)
                + bytes([len(name)]) + name.ljust(31, b"\0") + struct.pack(">Hh", self.depth, -1))

    def read_fields(self, r: Reader) -> None:
        r.take(16)
        self.width, self.height = r.unpack("HH")
        r.take(14)
        n = r.u8()
        name = r.take(31)
        self.compressor = name[:min(n, 31)]
        self.depth, _ = r.unpack("Hh")


@dataclass
class AudioSampleEntry(SampleEntry):
    """Audio sample entry (§12.2.3): channel count, sample size, sample rate (Hz; 16.16 in
    the file)."""

    channels: int = 1
    sample_size: int = 16
    sample_rate: int = 48000

    def fields(self) -> bytes:
        return struct.pack(">8xHHHHI", self.channels, self.sample_size, 0, 0,
                           (self.sample_rate & 0xFFFF) << 16)

    @classmethod
    def parse_body(cls, r: Reader) -> SampleEntry | RawBox:
        if r.data[8:10] not in (b"", b"\0\0"):
            # A QuickTime sound description (version 1/2, more fields): not MP4 (14496-14
            # §6.7); kept as bytes, so that the file still reads.
            return RawBox(cls.TYPE, r.take(r.left))
        return super().parse_body(r)

    def read_fields(self, r: Reader) -> None:
        r.take(8)
        self.channels, self.sample_size, _, _, rate = r.unpack("HHHHI")
        self.sample_rate = rate >> 16


@register
@dataclass
class Mp4VisualEntry(VisualSampleEntry):
    """``mp4v`` (14496-14 §6.7.2): an MPEG-4 visual stream, with ``esds``."""

    TYPE: ClassVar[bytes] = b"mp4v"


@register
@dataclass
class Mp4SystemsEntry(SampleEntry):
    """``mp4s`` (14496-14 §6.7.2): other MPEG-4 streams, with ``esds``."""

    TYPE: ClassVar[bytes] = b"mp4s"


@register
@dataclass
class Mp4AudioEntry(AudioSampleEntry):
    """``mp4a`` (14496-14 §6.7.2): MPEG-4 audio (AAC), with ``esds``."""

    TYPE: ClassVar[bytes] = b"mp4a"


@register
@dataclass
class AvcEntry(VisualSampleEntry):
    """``avc1`` (14496-15): H.264, with ``avcC``."""

    TYPE: ClassVar[bytes] = b"avc1"


@register
@dataclass
class OpusEntry(AudioSampleEntry):
    """``Opus`` (Opus in ISOBMFF, §4.3): with ``dOps``."""

    TYPE: ClassVar[bytes] = b"Opus"


@register
@dataclass
class ElementaryStreamDescriptor(FullBox):
    """``esds`` (14496-14 §5.6): an ES_Descriptor, as descriptor bytes
    (:mod:`mpeg4fa.container.mp4.descriptors`)."""

    descriptor: bytes = b""
    TYPE: ClassVar[bytes] = b"esds"

    def render_body(self) -> bytes:
        return self.full_header() + self.descriptor

    @classmethod
    def parse_body(cls, r: Reader) -> ElementaryStreamDescriptor:
        v, f = cls.read_full(r)
        return cls(v, f, r.take(r.left))


def parse_file(data: bytes, path: str | None = None) -> list[Box]:
    """The top-level boxes of an MP4 file's bytes."""
    return parse_boxes(Reader(data, 0, path))
