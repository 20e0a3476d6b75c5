"""ASF demuxer: reads our ASF files and ASF files other writers made (FFmpeg's G.723.1
output included), incrementally, packet by packet.

:func:`iter_asf` yields the Header Object, then every data packet with its offset, then the
index objects; a file cut short raises :class:`AsfError` after every complete packet
before the cut has been yielded. Sizes and counts are checked against the bytes the file
can still hold before anything is read into memory.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mpeg4fa.container.asf import guids
from mpeg4fa.container.asf.objects import (
    OBJECT_HEADER_SIZE,
    AsfObject,
    ContentDescription,
    DataObjectHeader,
    FileProperties,
    HeaderObject,
    Reader,
    SimpleIndex,
    StreamProperties,
    TalkObject,
    WaveFormat,
    parse_objects,
    read_object_header,
)
from mpeg4fa.container.asf.packets import DataPacket
from mpeg4fa.container.talk import FapTrack, Talk
from mpeg4fa.container.vrt.packets import (
    FAP_FLAG_NO_START_CODE,
    FBA_PLANE_START_CODE,
    fap_framing,
)
from mpeg4fa.container.vrt.reader import parse_header_packets
from mpeg4fa.errors import AsfError, SpeechCodecError
from mpeg4fa.fap.codecs import RAW
from mpeg4fa.packet import Packet
from mpeg4fa.probe import matches
from mpeg4fa.speech.track import (
    G723_FRAME,
    G723_UNTRANSMITTED,
    SpeechTrack,
    split_g723,
)

__all__ = ["G723_TAG", "MAX_HEADER_SIZE", "MAX_OBJECT_SIZE", "AsfFile", "MediaObject",
           "PacketRecord", "iter_asf", "read_asf"]

#: Largest Header Object we read (our own headers hold the head model: tens of KB).
MAX_HEADER_SIZE = 64 << 20
#: FFmpeg rejects media objects of 16 MiB or more; so do we.
MAX_OBJECT_SIZE = 16 << 20
G723_TAG = 0x0042


@dataclass(frozen=True)
class PacketRecord:
    """A data packet read: file offset, parsed packet."""

    offset: int
    packet: DataPacket


@dataclass(frozen=True)
class MediaObject:
    """A reassembled media object: stream number, presentation time (ms, preroll removed),
    bytes, and the file offset of the packet where it started."""

    stream: int
    pts_ms: int
    data: bytes
    offset: int


class _Source:
    """Exact reads from a binary file with offsets for errors."""

    def __init__(self, fh: BinaryIO, path: str) -> None:
        self.fh, self.path, self.pos = fh, path, 0
        self.size: int | None
        try:
            self.size = os.fstat(fh.fileno()).st_size
        except (AttributeError, OSError, ValueError):
            self.size = None

    def read(self, n: int, what: str) -> bytes:
        if self.size is not None and self.pos + n > self.size:
            raise AsfError(f"file cut: {what} needs {n} bytes, {self.size - self.pos} left",
                           path=self.path, offset=self.pos)
        data = self.fh.read(n)
        if len(data) < n:
            raise AsfError(f"file cut: {what} needs {n} bytes, {len(data)} left",
                           path=self.path, offset=self.pos)
        self.pos += n
        return data


def iter_asf(source: str | Path | BinaryIO | bytes) -> Iterator[HeaderObject | PacketRecord
                                                                | AsfObject]:
    """Header Object, then each data packet, then the top-level objects after the Data
    Object. Raises :class:`AsfError` where the file breaks."""
    if isinstance(source, bytes | bytearray):
        yield from _iter(_Source(io.BytesIO(bytes(source)), "<bytes>"))
        return
    if isinstance(source, str | Path):
        with open(source, "rb") as fh:
            yield from _iter(_Source(fh, str(source)))
        return
    yield from _iter(_Source(source, str(getattr(source, "name", "<stream>"))))


def _iter(src: _Source) -> Iterator[HeaderObject | PacketRecord | AsfObject]:
    start = src.read(30, "the Header Object")
    if not matches(start, "asf"):
        raise AsfError("not an ASF file: no Header Object GUID", path=src.path, offset=0)
    _, size = read_object_header(Reader(start, 0, src.path))
    limit = MAX_HEADER_SIZE if src.size is None else min(MAX_HEADER_SIZE, src.size)
    if size > limit:
        raise AsfError(f"Header Object size {size} exceeds the {limit} bytes available",
                       path=src.path, offset=16)
    body = start[OBJECT_HEADER_SIZE:] + src.read(size - 30, "the Header Object")
    header = HeaderObject.parse_body(Reader(body, OBJECT_HEADER_SIZE, src.path))
    props = header.find(FileProperties)
    if len(props) != 1:
        raise AsfError(f"{len(props)} File Properties Objects (must be exactly one)",
                       path=src.path, offset=30)
    fp = props[0]
    if not header.find(StreamProperties):
        raise AsfError("no Stream Properties Object", path=src.path, offset=30)
    if fp.min_packet_size != fp.max_packet_size or fp.min_packet_size < 20:
        raise AsfError(f"packet sizes {fp.min_packet_size}/{fp.max_packet_size} (must be "
                       "equal and at least 20)", path=src.path, offset=30)
    yield header
    offset = src.pos
    data = DataObjectHeader.parse(Reader(src.read(DataObjectHeader.SIZE, "the Data Object"),
                                         offset, src.path))
    size = fp.min_packet_size
    count = data.packet_count
    if data.size >= DataObjectHeader.SIZE and not fp.broadcast:
        if (data.size - DataObjectHeader.SIZE) % size:
            raise AsfError(f"Data Object size {data.size} is not 50 + n × {size}",
                           path=src.path, offset=offset + 16)
        count = (data.size - DataObjectHeader.SIZE) // size
    if src.size is not None and count * size > src.size - src.pos:
        raise AsfError(f"{count} packets of {size} bytes need {count * size} bytes, the "
                       f"file has {src.size - src.pos} left", path=src.path, offset=src.pos)
    for _ in range(count):
        at = src.pos
        yield PacketRecord(at, DataPacket.parse(src.read(size, "a data packet"), at, src.path))
    while True:
        head = src.fh.read(OBJECT_HEADER_SIZE)
        if len(head) < OBJECT_HEADER_SIZE:
            return
        at = src.pos
        src.pos += OBJECT_HEADER_SIZE
        r = Reader(head, at, src.path)
        raw, size = read_object_header(r)
        if src.size is not None and size - OBJECT_HEADER_SIZE > src.size - src.pos:
            raise AsfError(f"object {guids.guid_text(raw)} of {size} bytes runs past the "
                           "end of the file", path=src.path, offset=at)
        if raw != guids.SIMPLE_INDEX:
            src.fh.seek(size - OBJECT_HEADER_SIZE, 1)
            src.pos += size - OBJECT_HEADER_SIZE
            continue
        if size > MAX_HEADER_SIZE:
            raise AsfError(f"Simple Index of {size} bytes is implausibly large",
                           path=src.path, offset=at)
        blob = head + src.read(size - OBJECT_HEADER_SIZE, "the Simple Index")
        yield parse_objects(Reader(blob, at, src.path), 1)[0]


@dataclass
class AsfFile:
    """Everything read from an ASF file."""

    header: HeaderObject
    packets: list[PacketRecord] = field(default_factory=list)
    objects: list[MediaObject] = field(default_factory=list)
    index: SimpleIndex | None = None
    talk: Talk = field(default_factory=Talk)
    size: int = 0
    path: str = "<bytes>"

    @property
    def file_properties(self) -> FileProperties:
        return self.header.find(FileProperties)[0]

    @property
    def streams(self) -> dict[int, StreamProperties]:
        return {s.stream_number: s for s in self.header.find(StreamProperties)}

    @property
    def header_bytes(self) -> int:
        return len(self.header.render())


class _Assembler:
    """Media objects from payloads: compressed payloads expanded, fragments joined."""

    def __init__(self, preroll: int, path: str) -> None:
        self.preroll, self.path = preroll, path
        self.partial: dict[int, tuple[int, int, int, bytearray, int]] = {}
        self.objects: list[MediaObject] = []

    def add(self, record: PacketRecord) -> None:
        for payload in record.packet.payloads:
            if payload.compressed:
                for time, data in payload.sub_payloads(record.offset, self.path):
                    self.objects.append(MediaObject(payload.stream, time - self.preroll,
                                                    data, record.offset))
                continue
            size = payload.object_size
            if size > MAX_OBJECT_SIZE:
                raise AsfError(f"media object of {size} bytes (limit {MAX_OBJECT_SIZE})",
                               path=self.path, offset=record.offset)
            key = payload.stream
            current = self.partial.get(key)
            if payload.offset == 0:
                current = (payload.object_number, size, payload.presentation_time,
                           bytearray(), record.offset)
            elif current is None or current[0] != payload.object_number or \
                    len(current[3]) != payload.offset:
                raise AsfError(f"stream {key}: fragment at offset {payload.offset} of media "
                               f"object {payload.object_number} does not continue it",
                               path=self.path, offset=record.offset)
            number, size, time, buf, at = current
            if len(buf) + len(payload.data) > size:
                raise AsfError(f"stream {key}: media object {number} longer than its size "
                               f"{size}", path=self.path, offset=record.offset)
            buf += payload.data
            if len(buf) == size:
                self.objects.append(MediaObject(key, time - self.preroll, bytes(buf), at))
                self.partial.pop(key, None)
            else:
                self.partial[key] = (number, size, time, buf, at)


def read_asf(source: str | Path | BinaryIO | bytes) -> AsfFile:
    """Read a whole ASF file and rebuild its :class:`Talk`."""
    path = str(source) if isinstance(source, str | Path) else "<bytes>"
    events = iter_asf(source)
    header = next(events)
    if not isinstance(header, HeaderObject):  # iter_asf yields the Header Object first
        raise AsfError("no Header Object first", path=path, offset=0)
    result = AsfFile(header, path=path)
    asm = _Assembler(result.file_properties.preroll, path)
    for event in events:
        if isinstance(event, PacketRecord):
            result.packets.append(event)
            asm.add(event)
        elif isinstance(event, SimpleIndex):
            result.index = event
    result.objects = asm.objects
    result.size = result.file_properties.file_size
    result.talk = _talk(result, path)
    return result


def _talk(asf: AsfFile, path: str) -> Talk:
    """The talk: stream info and head from our Talk object if present, speech from the
    G.723.1 audio stream, FAPs from the Command Media stream."""
    info = head = None
    talk_objects = asf.header.find(TalkObject)
    if talk_objects:
        header = parse_header_packets(talk_objects[0].packets, path)
        info, head = header.info, header.head
    titles = asf.header.find(ContentDescription)
    talk = Talk(head=head, title=info.title if info else (titles[0].title if titles else ""))
    for number, stream in sorted(asf.streams.items()):
        objects = [o for o in asf.objects if o.stream == number]
        if stream.stream_type == guids.AUDIO_MEDIA and talk.speech is None:
            fmt = WaveFormat.parse(stream.type_specific, path=path)
            if fmt.format_tag == G723_TAG:
                talk.speech = _speech(objects, info, fmt, path)
        elif stream.stream_type == guids.COMMAND_MEDIA and talk.faps is None:
            codec = info.fap_codec if info and info.fap_codec else RAW
            rate = info.fap_rate_num / info.fap_rate_den if info and info.fap_codec else 25.0
            # Stream info FAP flags bit 0: the objects leave out the FBA plane start code.
            start = FBA_PLANE_START_CODE if info and info.fap_flags & FAP_FLAG_NO_START_CODE \
                else b""
            units = [Packet(round(o.pts_ms * rate / 1000), start + o.data) for o in objects]
            talk.faps = FapTrack(codec, rate, units, info.fap_config if info else b"",
                                 fap_framing(info.fap_flags if info else 0))
    return talk


def _speech(objects: list[MediaObject], info, fmt: WaveFormat, path: str) -> SpeechTrack:
    frames: list[Packet] = []
    slots = 0
    for obj in objects:
        try:
            parts = split_g723(obj.data)
        except SpeechCodecError as exc:
            raise AsfError(f"G.723.1 object at {obj.pts_ms} ms: {exc}", path=path,
                           offset=obj.offset) from None
        # An object may hold several frames on consecutive slots (ours hold 8).
        first = round(obj.pts_ms / 30)
        frames += [Packet(first + k, f) for k, f in enumerate(parts)
                   if f != G723_UNTRANSMITTED]
        slots = max(slots, first + len(parts))
    if info is not None and info.speech_codec == "g723_1":
        return SpeechTrack("g723_1", 8000, 30, info.speech_samples, info.speech_bitrate,
                           frames, info.speech_config)
    # 800 bytes/s (24 bytes per 30 ms) is how writers declare the 6.3 kbit/s mode.
    bitrate = 6300 if fmt.avg_bytes_per_sec == 800 else fmt.avg_bytes_per_sec * 8
    return SpeechTrack("g723_1", fmt.sample_rate or 8000, 30, slots * G723_FRAME, bitrate,
                       frames)
