"""VRT demuxer: a streaming reader over a bounded ring buffer, and whole-file reading.

:class:`VrtStreamReader` takes bytes as they arrive (``feed``) and returns events: each good
packet, the moment the stream header is complete (a player can build the head then), and
every damaged stretch it skipped. A packet with a bad CRC (or a bad sync or an impossible
length) is skipped by searching for the next sync that starts a packet with a good CRC.
Packet lengths are checked against the buffer capacity before waiting for the bytes, so a
damaged length never makes the reader allocate or wait for more than its capacity.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mpeg4fa.container.ring import RingBuffer
from mpeg4fa.container.talk import FapTrack, HeadAssets, Talk
from mpeg4fa.container.vrt.packets import (
    ASSET_NAMES,
    FILE_HEADER_SIZE,
    PACKET_HEADER_SIZE,
    SYNC,
    AlphaPacket,
    AssetPartPacket,
    BackgroundPacket,
    EndPacket,
    FileHeader,
    HeadModelPacket,
    MediaPacket,
    PacketHeader,
    StreamInfo,
    TexturePacket,
    UnknownPacket,
    VrtPacket,
    check_crc,
    fap_framing,
    parse_packet,
)
from mpeg4fa.errors import ParameterError, VrtError
from mpeg4fa.speech.track import SpeechTrack

__all__ = ["DEFAULT_CAPACITY", "FIRST_TIMED_TYPE", "AssetEvent", "DropEvent", "Event",
           "HeaderEvent",
           "PacketEvent", "VrtFile", "VrtStreamReader", "assemble", "iter_vrt",
           "parse_header_packets", "read_vrt"]

#: Default ring-buffer capacity: room for a large head model packet.
DEFAULT_CAPACITY = 1 << 20
#: Packet types below this value belong to the stream header.
FIRST_TIMED_TYPE = 0x10


@dataclass(frozen=True)
class PacketEvent:
    """A good packet: its stream offset, framed size and typed content."""

    offset: int
    size: int
    packet: VrtPacket


@dataclass(frozen=True)
class HeaderEvent:
    """The stream header is complete: stream info and head assets (None if dropped).

    ``header_bytes`` counts the file header and all header packets; ``missing`` names the
    header packets lost to damage.
    """

    info: StreamInfo | None
    head: HeadAssets | None
    header_bytes: int
    missing: tuple[str, ...] = ()


@dataclass(frozen=True)
class AssetEvent:
    """The last AssetPart of a header image is in: ``data`` (the whole image) replaces the
    header's preview of ``name`` ("texture", "background" or "alpha")."""

    name: str
    data: bytes


@dataclass(frozen=True)
class DropEvent:
    """``size`` damaged bytes from stream ``offset`` were skipped; ``reason`` says why."""

    offset: int
    size: int
    reason: str


Event = PacketEvent | HeaderEvent | AssetEvent | DropEvent


class VrtStreamReader:
    """Incremental VRT reader; ``feed`` bytes, then ``close``.

    ``close`` returns the last events; afterwards ``error`` holds a :class:`VrtError` if the
    stream was cut short (no End packet) — every complete packet before the cut has been
    returned by then.
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY, path: str | None = None) -> None:
        if capacity < FILE_HEADER_SIZE + 64:
            raise ParameterError("ring buffer capacity too small")
        self.ring = RingBuffer(capacity)
        self.path = path or "<stream>"
        self.file_header: FileHeader | None = None
        self.info: StreamInfo | None = None
        self.header_done = False
        self.ended = False
        self.error: VrtError | None = None
        self.drops: list[DropEvent] = []
        self.packets = 0
        self._header_count: int | None = None
        self._header_seen = 0
        self._header_bytes = FILE_HEADER_SIZE
        self._assets: dict[int, bytes] = {}
        #: header image type → (total bytes, bytes so far) of its AssetParts; None once a
        #: part was lost (the image cannot complete, the preview stays)
        self._parts: dict[int, tuple[int, bytearray] | None] = {}
        self._drop: tuple[int, str] | None = None
        self._fed = 0

    # -- input --------------------------------------------------------------------------
    def feed(self, data: bytes) -> list[Event]:
        """Take ``data`` (any length) through the ring buffer; return the events it made."""
        events: list[Event] = []
        view = memoryview(data)
        pos = 0
        while pos < len(view):
            n = self.ring.write(view[pos:])
            pos += n
            self._fed += n
            events += self._parse(final=False)
        return events

    def close(self) -> list[Event]:
        """No more bytes: recover what the tail holds, set ``error`` if the stream is cut."""
        events = self._parse(final=True)
        if self._drop is not None and len(self.ring) == 0 and self.ended:
            events += self._end_drop(self._fed)
        if not self.ended and self.error is None:
            where = f"{self.packets} packets read"
            if len(self.ring) or self._drop is not None:
                start = self._drop[0] if self._drop is not None else self.ring.offset
                message = (f"stream cut at byte {self._fed} inside a packet starting at byte "
                           f"{start} ({where})")
                self.error = VrtError(message, path=self.path, offset=start)
            else:
                self.error = VrtError(f"stream ends at byte {self._fed} without the End "
                                      f"packet ({where})", path=self.path, offset=self._fed)
        if not self.header_done and self.file_header is not None:
            events.append(self._header_event())
        return events

    # -- parsing ------------------------------------------------------------------------
    def _parse(self, final: bool) -> list[Event]:
        events: list[Event] = []
        ring = self.ring
        if self.file_header is None:
            if len(ring) < FILE_HEADER_SIZE:
                if final:
                    raise VrtError(f"stream of {len(ring)} bytes is shorter than the VRT "
                                   "file header", path=self.path, offset=0)
                return events
            self.file_header = FileHeader.parse(ring.peek(FILE_HEADER_SIZE), self.path)
            self._header_count = self.file_header.header_packets
            ring.consume(FILE_HEADER_SIZE)
        while len(ring):
            if self.ended:
                self._start_drop(ring.offset, "bytes after the End packet")
                ring.consume(len(ring))
                break
            if len(ring) < PACKET_HEADER_SIZE and not final:
                break
            header = PacketHeader.parse(ring.peek(PACKET_HEADER_SIZE)) \
                if len(ring) >= PACKET_HEADER_SIZE else None
            if header is None or header.total > ring.capacity:
                reason = "bad sync" if header is None else \
                    f"packet length {header.length} exceeds the reader capacity"
                if not self._resync(reason, final):
                    break
                continue
            if len(ring) < header.total:
                if not final:
                    break
                # Cut inside this packet: a damaged length may hide good packets behind it.
                self._start_drop(ring.offset, "incomplete packet")
                ring.consume(1)
                self._skip_to_sync()
                continue
            raw = ring.peek(header.total)
            if not check_crc(raw):
                self._resync("CRC mismatch", final)
                continue
            offset = ring.offset
            try:
                packet = parse_packet(raw, offset, self.path, self.info)
            except VrtError as exc:
                self._start_drop(offset, f"bad packet content: {exc.reason}")
                ring.consume(header.total)
                continue
            events += self._end_drop(offset)
            ring.consume(header.total)
            events += self._accept(PacketEvent(offset, header.total, packet))
        return events

    def _resync(self, reason: str, final: bool) -> bool:
        """Skip the byte at the head and everything up to the next sync candidate."""
        self._start_drop(self.ring.offset, reason)
        self.ring.consume(1)
        return self._skip_to_sync() or final

    def _skip_to_sync(self) -> bool:
        index = self.ring.find(SYNC)
        if index < 0:
            # Keep a last byte that may be the first half of a sync.
            keep = 1 if len(self.ring) and \
                self.ring.peek(1, len(self.ring) - 1) == SYNC[:1] else 0
            self.ring.consume(len(self.ring) - keep)
            return False
        self.ring.consume(index)
        return True

    def _start_drop(self, offset: int, reason: str) -> None:
        if self._drop is None:
            self._drop = (offset, reason)

    def _end_drop(self, offset: int) -> list[Event]:
        if self._drop is None:
            return []
        start, reason = self._drop
        self._drop = None
        drop = DropEvent(start, offset - start, reason)
        self.drops.append(drop)
        return [drop]

    def _accept(self, event: PacketEvent) -> list[Event]:
        events: list[Event] = []
        packet = event.packet
        is_header = packet.TYPE < FIRST_TIMED_TYPE if not isinstance(packet, UnknownPacket) \
            else packet.ptype < FIRST_TIMED_TYPE
        if not is_header and not self.header_done:
            events.append(self._header_event())
        self.packets += 1
        events.append(event)
        if is_header and not self.header_done:
            self._header_seen += 1
            self._header_bytes = event.offset + event.size
            if isinstance(packet, StreamInfo):
                self.info = packet
            elif isinstance(packet, HeadModelPacket | TexturePacket | BackgroundPacket
                            | AlphaPacket):
                self._assets[packet.TYPE] = packet.data
            if self._header_seen == self._header_count:
                events.append(self._header_event())
        if isinstance(packet, AssetPartPacket):
            events += self._asset_part(packet)
        if isinstance(packet, EndPacket):
            self.ended = True
        return events

    def _asset_part(self, part: AssetPartPacket) -> list[Event]:
        """Gather the parts of a header image; a gap (a part lost to damage) or a part that
        disagrees on the size leaves the image incomplete."""
        state = self._parts.get(part.asset, (part.total, bytearray()))
        if state is None:
            return []
        total, data = state
        if part.total != total or part.offset != len(data):
            self._parts[part.asset] = None
            return []
        data += part.data
        self._parts[part.asset] = state
        if len(data) < total:
            return []
        del self._parts[part.asset]
        return [AssetEvent(ASSET_NAMES[part.asset], bytes(data))]

    def _header_event(self) -> HeaderEvent:
        self.header_done = True
        missing = []
        if self.info is None:
            missing.append("stream info")
        announced = self._header_count or 0
        if self._header_seen < announced:
            missing.append(f"{announced - self._header_seen} header packet(s)")
        head = None
        if HeadModelPacket.TYPE in self._assets:
            a = self._assets
            head = HeadAssets(a[HeadModelPacket.TYPE], a.get(TexturePacket.TYPE, b""),
                              a.get(BackgroundPacket.TYPE, b""), a.get(AlphaPacket.TYPE, b""))
        return HeaderEvent(self.info, head, self._header_bytes, tuple(missing))


def iter_vrt(source: str | Path | BinaryIO | Iterable[bytes], *, chunk_size: int = 4096,
             capacity: int = DEFAULT_CAPACITY) -> Iterator[Event]:
    """Events of a VRT stream read chunk by chunk from a path, a binary file or an iterable
    of byte chunks; raises :class:`VrtError` at the end if the stream was cut short."""
    if isinstance(source, str | Path):
        with open(source, "rb") as fh:
            yield from iter_vrt(fh, chunk_size=chunk_size, capacity=capacity)
        return
    path = getattr(source, "name", None)
    reader = VrtStreamReader(capacity, str(path) if path else None)
    chunks = iter(lambda: source.read(chunk_size), b"") if hasattr(source, "read") \
        else iter(source)
    for chunk in chunks:
        yield from reader.feed(chunk)
    yield from reader.close()
    if reader.error is not None:
        raise reader.error


@dataclass
class VrtFile:
    """A whole VRT stream read: the talk, every packet event and every drop."""

    talk: Talk
    size: int
    header_bytes: int
    packets: list[PacketEvent] = field(default_factory=list)
    drops: list[DropEvent] = field(default_factory=list)
    info: StreamInfo | None = None
    #: the header's preview of each image a complete AssetPart series replaced (version 3)
    previews: dict[str, bytes] = field(default_factory=dict)
    #: images whose full version did not complete (the talk's head keeps the preview)
    incomplete: tuple[str, ...] = ()


def assemble(events: Iterable[Event]) -> VrtFile:
    """Gather reader events into a :class:`VrtFile` (speech and FAP tracks rebuilt; the head
    with the full images of a progressive header where they arrived)."""
    packets: list[PacketEvent] = []
    drops: list[DropEvent] = []
    header: HeaderEvent | None = None
    full: dict[str, bytes] = {}
    size = 0
    for event in events:
        if isinstance(event, PacketEvent):
            packets.append(event)
            size = event.offset + event.size
        elif isinstance(event, DropEvent):
            drops.append(event)
        elif isinstance(event, AssetEvent):
            full[event.name] = event.data
        else:
            header = event
    info = header.info if header is not None else None
    head = header.head if header else None
    previews: dict[str, bytes] = {}
    if head is not None and full:
        previews = {name: getattr(head, name) for name in full}
        head = dataclasses.replace(head, texture=full.get("texture", head.texture),
                                   background=full.get("background", head.background),
                                   alpha=full.get("alpha", head.alpha))
    started = {ASSET_NAMES[e.packet.asset] for e in packets
               if isinstance(e.packet, AssetPartPacket)}
    incomplete = tuple(sorted(started - set(full)))
    if head is not None and incomplete:
        head = dataclasses.replace(head, previews=incomplete)
    talk = Talk(head=head, title=info.title if info else "")
    media = [e.packet for e in packets if isinstance(e.packet, MediaPacket)]
    if info is not None and info.speech_codec:
        talk.speech = SpeechTrack(info.speech_codec, info.speech_rate, info.speech_frame_ms,
                                  info.speech_samples, info.speech_bitrate,
                                  [f for p in media for f in p.speech], info.speech_config)
    if info is not None and info.fap_codec:
        talk.faps = FapTrack(info.fap_codec, info.fap_rate_num / info.fap_rate_den,
                             [u for p in media for u in p.faps], info.fap_config,
                             fap_framing(info.fap_flags))
    return VrtFile(talk, size, header.header_bytes if header else 0, packets, drops, info,
                   previews, incomplete)


def parse_header_packets(blob: bytes, path: str | None = None) -> HeaderEvent:
    """The header carried by VRT header packets laid back to back without a file header
    or End packet (how ASF's Talk object stores them); damaged packets are left out."""
    reader = VrtStreamReader(max(DEFAULT_CAPACITY, len(blob) + FILE_HEADER_SIZE), path)
    events = reader.feed(FileHeader(0).render() + blob) + reader.close()
    return next(e for e in events if isinstance(e, HeaderEvent))


def read_vrt(source: str | Path | bytes, *, capacity: int = DEFAULT_CAPACITY) -> VrtFile:
    """Read a whole VRT file (path or bytes). Damaged packets are skipped and listed in
    ``drops``; a stream cut short raises :class:`VrtError`."""
    if isinstance(source, bytes | bytearray | memoryview):
        return assemble(iter_vrt([bytes(source)], capacity=capacity))
    return assemble(iter_vrt(source, capacity=capacity))
