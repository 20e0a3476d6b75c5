"""ASF objects: one class per object, registered by GUID, symmetric ``parse``/``render``.

Every object is GUID (16 B) + size (QWORD, including these 24 bytes) + body, little-endian
(facts §1.0). ``parse`` receives the body and its file offset; every read is bounds-checked
and every count is checked against the bytes present before anything is built.
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from mpeg4fa._bytes import ByteReader
from mpeg4fa.container.asf import guids
from mpeg4fa.errors import AsfError

__all__ = ["AUDIO_SPREAD_SPAN1", "FILETIME_1970", "G723_WAVEFORMAT", "OBJECTS",
           "OBJECT_HEADER_SIZE", "AsfObject", "ContentDescription", "DataObjectHeader",
           "FileProperties", "HeaderExtension", "HeaderObject", "KnownObject", "Reader",
           "SimpleIndex", "StreamBitrateProperties", "StreamProperties", "TalkObject",
           "UnknownObject", "WaveFormat", "parse_objects", "read_object_header", "register"]

OBJECT_HEADER_SIZE = 24
#: FILETIME of 1970-01-01 (what FFmpeg writes without a creation time).
FILETIME_1970 = 116444736000000000


class Reader(ByteReader):
    """The shared bounds-checked reader, raising :class:`AsfError`; errors name
    ``base + pos``."""

    ERROR = AsfError

    def guid(self) -> bytes:
        return self.take(16)

    def sized(self, code: int) -> int:
        """A field whose size is given by a 2-bit length type (0 absent, 1 BYTE, 2 WORD,
        3 DWORD)."""
        if code == 0:
            return 0
        return self.unpack({1: "B", 2: "H", 3: "I"}[code])[0]


OBJECTS: dict[bytes, type[KnownObject]] = {}


def register(cls: type[KnownObject]) -> type[KnownObject]:
    OBJECTS[cls.GUID] = cls
    return cls


class AsfObject(ABC):
    """Base of all objects: each renders its body (the objects this reader interprets also
    parse it: :class:`KnownObject`)."""

    GUID: ClassVar[bytes]
    NAME: ClassVar[str]

    @abstractmethod
    def render_body(self) -> bytes:
        """The bytes after the 24-byte object header."""

    def render(self) -> bytes:
        body = self.render_body()
        return self.guid_bytes + struct.pack("<Q", OBJECT_HEADER_SIZE + len(body)) + body

    @property
    def guid_bytes(self) -> bytes:
        return self.GUID


class KnownObject(AsfObject):
    """An object this reader interprets (registered by ``GUID``): parsed from its body."""

    @classmethod
    @abstractmethod
    def parse_body(cls, r: Reader) -> AsfObject:
        """The object whose body ``r`` holds (positioned after the object header)."""



@dataclass
class UnknownObject(AsfObject):
    """An object this reader does not interpret; kept as bytes."""

    raw_guid: bytes
    body: bytes
    NAME: ClassVar[str] = "unknown"

    @property
    def guid_bytes(self) -> bytes:
        return self.raw_guid

    def render_body(self) -> bytes:
        return self.body


def read_object_header(r: Reader) -> tuple[bytes, int]:
    """GUID and total size of the object at the reader's position (size checked ≥ 24)."""
    raw = r.guid()
    (size,) = r.unpack("Q")
    if size < OBJECT_HEADER_SIZE:
        r.pos -= 8
        raise r.fail(f"object {guids.guid_text(raw)} has size {size} < 24")
    return raw, size


def parse_objects(r: Reader, count: int | None = None) -> list[AsfObject]:
    """Objects back to back until the reader is exhausted (or ``count`` objects)."""
    objects: list[AsfObject] = []
    while r.left and (count is None or len(objects) < count):
        start = r.pos
        raw, size = read_object_header(r)
        if size - OBJECT_HEADER_SIZE > r.left:
            r.pos = start + 16
            raise r.fail(f"object {guids.guid_text(raw)} of {size} bytes runs past its "
                         f"parent ({r.left + OBJECT_HEADER_SIZE} bytes left)")
        body_base = r.base + r.pos
        body = Reader(r.take(size - OBJECT_HEADER_SIZE), body_base, r.path)
        cls = OBJECTS.get(raw)
        if cls is None:
            objects.append(UnknownObject(raw, body.data))
            continue
        obj = cls.parse_body(body)
        objects.append(obj)
    if count is not None and len(objects) < count:
        raise r.fail(f"expected {count} objects, found {len(objects)}")
    return objects


def _utf16z(text: str) -> bytes:
    return (text + "\0").encode("utf-16-le") if text else b""


def _from_utf16z(raw: bytes, r: Reader) -> str:
    try:
        return raw.decode("utf-16-le").rstrip("\0")
    except UnicodeDecodeError:
        raise r.fail("string is not UTF-16LE") from None


@register
@dataclass
class FileProperties(KnownObject):
    """File Properties Object (104 bytes; facts §1.4). Times in 100 ns except ``preroll``
    (ms)."""

    GUID: ClassVar[bytes] = guids.FILE_PROPERTIES
    NAME: ClassVar[str] = "File Properties"
    file_id: bytes = bytes(16)
    file_size: int = 0
    creation_date: int = FILETIME_1970
    packet_count: int = 0
    play_duration: int = 0
    send_duration: int = 0
    preroll: int = 0
    flags: int = 2
    min_packet_size: int = 0
    max_packet_size: int = 0
    max_bitrate: int = 0

    def render_body(self) -> bytes:
        return self.file_id + struct.pack(
            "<QQQQQQIIII", self.file_size, self.creation_date, self.packet_count,
            self.play_duration, self.send_duration, self.preroll, self.flags,
            self.min_packet_size, self.max_packet_size, self.max_bitrate)

    @classmethod
    def parse_body(cls, r: Reader) -> FileProperties:
        file_id = r.guid()
        values = r.unpack("QQQQQQIIII")
        return cls(file_id, *values)

    @property
    def broadcast(self) -> bool:
        return bool(self.flags & 1)


@register
@dataclass
class StreamProperties(KnownObject):
    """Stream Properties Object (78 bytes + type-specific + error-correction data; §1.5)."""

    GUID: ClassVar[bytes] = guids.STREAM_PROPERTIES
    NAME: ClassVar[str] = "Stream Properties"
    stream_type: bytes = guids.COMMAND_MEDIA
    error_correction: bytes = guids.NO_ERROR_CORRECTION
    stream_number: int = 1
    type_specific: bytes = b""
    error_correction_data: bytes = b""
    time_offset: int = 0
    encrypted: bool = False

    def render_body(self) -> bytes:
        flags = (self.stream_number & 0x7F) | (0x8000 if self.encrypted else 0)
        return self.stream_type + self.error_correction + struct.pack(
            "<QIIHI", self.time_offset, len(self.type_specific),
            len(self.error_correction_data), flags, 0) + self.type_specific + \
            self.error_correction_data

    @classmethod
    def parse_body(cls, r: Reader) -> StreamProperties:
        stream_type, ec = r.guid(), r.guid()
        offset, ts_len, ec_len, flags, _ = r.unpack("QIIHI")
        number = flags & 0x7F
        if number == 0:
            raise r.fail("stream number 0 (must be 1..127)")
        return cls(stream_type, ec, number, r.take(ts_len), r.take(ec_len), offset,
                   bool(flags & 0x8000))

    @property
    def type_name(self) -> str:
        return guids.STREAM_TYPE_NAMES.get(self.stream_type, "other")


@dataclass(frozen=True)
class WaveFormat:
    """WAVEFORMATEX (18 bytes + ``extra``), the type-specific data of an audio stream."""

    format_tag: int
    channels: int
    sample_rate: int
    avg_bytes_per_sec: int
    block_align: int
    bits_per_sample: int
    extra: bytes = b""

    def render(self) -> bytes:
        return struct.pack("<HHIIHHH", self.format_tag, self.channels, self.sample_rate,
                           self.avg_bytes_per_sec, self.block_align, self.bits_per_sample,
                           len(self.extra)) + self.extra

    @classmethod
    def parse(cls, data: bytes, base: int = 0, path: str | None = None) -> WaveFormat:
        r = Reader(data, base, path)
        tag, channels, rate, per_second, align, bits, extra = r.unpack("HHIIHHH")
        return cls(tag, channels, rate, per_second, align, bits, r.take(min(extra, r.left)))


#: G.723.1 as FFmpeg's RIFF writer describes it (facts §1.5, §2.7): tag 0x0042, 8 kHz mono,
#: 800 bytes/s, 24-byte blocks, and the 10-byte MS-ACM extra blob.
G723_WAVEFORMAT = WaveFormat(0x0042, 1, 8000, 800, 24, 0,
                             bytes.fromhex("0200ce9a32f7a2aedeac"))
#: The Audio Spread error-correction data FFmpeg writes (span 1: no scrambling; §1.5).
AUDIO_SPREAD_SPAN1 = bytes.fromhex("0190019001010000")


@register
@dataclass
class HeaderExtension(KnownObject):
    """Header Extension Object (46 bytes + embedded objects; §1.6). Embedded objects are
    kept as bytes."""

    GUID: ClassVar[bytes] = guids.HEADER_EXTENSION
    NAME: ClassVar[str] = "Header Extension"
    data: bytes = b""

    def render_body(self) -> bytes:
        return guids.RESERVED_1 + struct.pack("<HI", 6, len(self.data)) + self.data

    @classmethod
    def parse_body(cls, r: Reader) -> HeaderExtension:
        r.guid()
        _, size = r.unpack("HI")
        return cls(r.take(size))


@register
@dataclass
class ContentDescription(KnownObject):
    """Content Description Object (§1.8): five UTF-16LE strings with byte lengths."""

    GUID: ClassVar[bytes] = guids.CONTENT_DESCRIPTION
    NAME: ClassVar[str] = "Content Description"
    title: str = ""
    author: str = ""
    copyright: str = ""
    description: str = ""
    rating: str = ""

    def render_body(self) -> bytes:
        parts = [_utf16z(s) for s in (self.title, self.author, self.copyright,
                                       self.description, self.rating)]
        return struct.pack("<HHHHH", *map(len, parts)) + b"".join(parts)

    @classmethod
    def parse_body(cls, r: Reader) -> ContentDescription:
        lengths = r.unpack("HHHHH")
        return cls(*(_from_utf16z(r.take(n), r) for n in lengths))


@register
@dataclass
class StreamBitrateProperties(KnownObject):
    """Stream Bitrate Properties Object (§1.8): average bit rate per stream number."""

    GUID: ClassVar[bytes] = guids.STREAM_BITRATE_PROPERTIES
    NAME: ClassVar[str] = "Stream Bitrate Properties"
    bitrates: dict[int, int] = field(default_factory=dict)

    def render_body(self) -> bytes:
        return struct.pack("<H", len(self.bitrates)) + b"".join(
            struct.pack("<HI", n & 0x7F, rate) for n, rate in sorted(self.bitrates.items()))

    @classmethod
    def parse_body(cls, r: Reader) -> StreamBitrateProperties:
        (count,) = r.unpack("H")
        if count * 6 > r.left:
            raise r.fail(f"{count} bitrate records need {count * 6} bytes, {r.left} left")
        records = [r.unpack("HI") for _ in range(count)]
        return cls({flags & 0x7F: rate for flags, rate in records})


@register
@dataclass
class TalkObject(KnownObject):
    """Our header object (docs/formats/asf.md): the talk's VRT header packets (stream info,
    head model, texture, background, alpha table) back to back, each with its CRC."""

    GUID: ClassVar[bytes] = guids.MPEG4FA_TALK
    NAME: ClassVar[str] = "mpeg4fa Talk"
    packets: bytes = b""

    def render_body(self) -> bytes:
        return self.packets

    @classmethod
    def parse_body(cls, r: Reader) -> TalkObject:
        return cls(r.take(r.left))


@register
@dataclass
class HeaderObject(KnownObject):
    """Header Object (§1.3): child count, reserved bytes 1 and 2, children."""

    GUID: ClassVar[bytes] = guids.HEADER
    NAME: ClassVar[str] = "Header"
    children: list[AsfObject] = field(default_factory=list)

    def render_body(self) -> bytes:
        return struct.pack("<IBB", len(self.children), 1, 2) + \
            b"".join(c.render() for c in self.children)

    @classmethod
    def parse_body(cls, r: Reader) -> HeaderObject:
        count, _, reserved2 = r.unpack("IBB")
        if reserved2 != 2:
            r.pos -= 1
            raise r.fail(f"Header Object reserved byte 2 is {reserved2}, must be 2")
        if count * OBJECT_HEADER_SIZE > r.left:
            raise r.fail(f"{count} header objects cannot fit in {r.left} bytes")
        return cls(parse_objects(r, count))

    def find(self, cls: type) -> list:
        return [c for c in self.children if isinstance(c, cls)]


@dataclass
class DataObjectHeader:
    """The 50-byte start of the Data Object (§1.9); the packets follow it."""

    size: int
    file_id: bytes = bytes(16)
    packet_count: int = 0
    SIZE: ClassVar[int] = 50

    def render(self) -> bytes:
        return guids.DATA + struct.pack("<Q", self.size) + self.file_id + \
            struct.pack("<QH", self.packet_count, 0x0101)

    @classmethod
    def parse(cls, r: Reader) -> DataObjectHeader:
        raw, size = read_object_header(r)
        if raw != guids.DATA:
            r.pos -= 24
            raise r.fail(f"expected the Data Object, found {guids.guid_text(raw)}")
        file_id = r.guid()
        count, _ = r.unpack("QH")
        return cls(size, file_id, count)


@register
@dataclass
class SimpleIndex(KnownObject):
    """Simple Index Object (§1.11): one (packet number, packet count) entry per interval."""

    GUID: ClassVar[bytes] = guids.SIMPLE_INDEX
    NAME: ClassVar[str] = "Simple Index"
    interval: int = 10_000_000
    entries: list[tuple[int, int]] = field(default_factory=list)
    file_id: bytes = bytes(16)

    def render_body(self) -> bytes:
        most = max((c for _, c in self.entries), default=0)
        return self.file_id + struct.pack("<QII", self.interval, most, len(self.entries)) + \
            b"".join(struct.pack("<IH", p, c) for p, c in self.entries)

    @classmethod
    def parse_body(cls, r: Reader) -> SimpleIndex:
        file_id = r.guid()
        interval, _, count = r.unpack("QII")
        if count * 6 > r.left:
            raise r.fail(f"{count} index entries need {count * 6} bytes, {r.left} left")
        return cls(interval, [r.unpack("IH") for _ in range(count)], file_id)
