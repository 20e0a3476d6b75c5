"""ASF muxer: a :class:`Talk` to a real ASF file (paper §5.1; docs/formats/asf.md).

FFmpeg's own ASF muxer cannot write a non-audio/video stream (facts §0.1), so this writer
is ours. Stream 1 is the G.723.1 speech (Audio Media, WAVEFORMATEX tag 0x0042, one media
object per 8 slots of 30 ms, untransmitted slots as the 1-byte frame 0x03 so that FFmpeg
decodes the full duration); stream 2 is the FAP stream (Command Media: FFmpeg exposes it as
a data stream), one media object per FAP access unit, without its FBA plane start code when
the stream info says so. The head assets and stream info travel in our Talk header object.
Objects under 256 bytes go into compressed payloads (one length byte each); larger ones
into normal payloads, fragmented across packets when needed. The packet size is computed
from the talk so that the last packet is nearly full.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mpeg4fa.container.asf import guids
from mpeg4fa.container.asf.objects import (
    AUDIO_SPREAD_SPAN1,
    G723_WAVEFORMAT,
    AsfObject,
    ContentDescription,
    DataObjectHeader,
    FileProperties,
    HeaderExtension,
    HeaderObject,
    SimpleIndex,
    StreamBitrateProperties,
    StreamProperties,
    TalkObject,
)
from mpeg4fa.container.asf.packets import (
    MAX_PAYLOADS,
    PACKET_HEADER_BYTES,
    PAYLOAD_HEADER_BYTES,
    DataPacket,
    Payload,
    compressed_payload,
    normal_payload,
)
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.packets import FAP_FLAG_NO_START_CODE, FBA_PLANE_START_CODE
from mpeg4fa.container.vrt.writer import header_packets, stream_info
from mpeg4fa.errors import AsfError
from mpeg4fa.speech.track import g723_slot_stream, split_g723

__all__ = ["FAP_STREAM", "G723_SLOT_MS", "MAX_COMPRESSED_OBJECT", "MAX_PACKET_SIZE",
           "MIN_PACKET_SIZE", "PACKET_MS", "PREROLL_MS", "SAFE_TAIL", "SPEECH_GROUP_SLOTS",
           "SPEECH_STREAM", "media_objects", "mux_asf", "packet_size_for", "write_asf"]

SPEECH_STREAM = 1
FAP_STREAM = 2
#: Our choice: a computed packet size holds about this much of the talk, so that the fixed
#: packet and payload headers cost < 1 % at 6-8 kbit/s while a packet still arrives in
#: under a second on a 56 kbit/s link.
PACKET_MS = 8000
MIN_PACKET_SIZE, MAX_PACKET_SIZE = 100, 65536
#: Our choice: G.723.1 slots per speech media object (8 × 30 ms = 240 ms ≤ the 255 ms a
#: compressed payload's time delta can hold; 8 × 24 bytes ≤ the 255 bytes of a
#: sub-payload). FFmpeg's decoder takes several frames per packet.
SPEECH_GROUP_SLOTS = 8
G723_SLOT_MS = 30
#: Presentation times include this preroll (ms). Our choice: 0, nothing needs buffering
#: beyond the header.
PREROLL_MS = 0
MAX_COMPRESSED_OBJECT = 255
#: Bytes (length byte + data) the last sub-payload of a packet needs for FFmpeg to read it.
SAFE_TAIL = 6


def media_objects(talk: Talk, strip_start_codes: bool = False) -> list[tuple[int, int, bytes]]:
    """(pts ms, stream number, bytes) of every media object, in presentation order; FAP
    units without their FBA plane start code if ``strip_start_codes``."""
    objects: list[tuple[int, int, bytes]] = []
    if talk.speech is not None:
        if talk.speech.codec != "g723_1":
            raise AsfError(f"{talk.speech.codec} speech cannot go into ASF: FFmpeg maps no "
                           "WAVEFORMATEX tag to it (facts §0.5); use G.723.1 or a VRT stream")
        slots = g723_slot_stream(talk.speech)
        objects += [(k * talk.speech.frame_ms, SPEECH_STREAM,
                     b"".join(slots[k:k + SPEECH_GROUP_SLOTS]))
                    for k in range(0, len(slots), SPEECH_GROUP_SLOTS)]
    if talk.faps is not None:
        cut = len(FBA_PLANE_START_CODE) if strip_start_codes else 0
        objects += [(talk.faps.pts_ms(u), FAP_STREAM, u.data[cut:]) for u in talk.faps.units]
    objects.sort(key=lambda o: (o[0], o[1]))
    return objects


class _Packer:
    """Greedy packing of media objects into fixed-size packets."""

    def __init__(self, packet_size: int, preroll: int,
                 splitters: dict[int, tuple[int, Callable[[bytes], list[bytes]]]]) -> None:
        """``splitters``: stream → (frame duration ms, function splitting an object into
        frames) for streams whose objects may be cut between frames to fill a packet."""
        self.size, self.preroll, self.splitters = packet_size, preroll, splitters
        self.packets: list[DataPacket] = []
        self.numbers: dict[int, int] = {}
        self._new()

    def _new(self) -> None:
        self.packet: DataPacket | None = None
        self.last_pts = 0
        self.groups: dict[int, tuple[int, int, int, int]] = {}  # stream -> (idx, last, delta, n)

    def _current(self, pts: int) -> DataPacket:
        if self.packet is None:
            self.packet = DataPacket(pts, 0)
            self.packets.append(self.packet)
        return self.packet

    def flush(self) -> None:
        deferred = self._safe_tail(self.packet) if self.packet is not None else []
        if self.packet is not None:
            first = min(p.presentation_time - self.preroll for p in self.packet.payloads)
            last = max(p.presentation_time - self.preroll for p in self.packet.payloads)
            self.packet.send_time = first
            self.packet.duration = min(max(self.last_pts, last) - first, 0xFFFF)
        self._new()
        for pts, stream, data, number in deferred:
            self._add_small(pts, stream, data, number)

    def _safe_tail(self, packet: DataPacket) -> list[tuple[int, int, bytes, int]]:
        """Make the packet end in a sub-payload of ≥ SAFE_TAIL bytes, or in a normal payload:
        FFmpeg's asf demuxer stops reading a packet once fewer than 6 bytes of payload data
        are left, and so loses a short last sub-payload. Moves another stream's last payload
        to the end if that helps (each stream keeps its order), else turns the short last
        object into a normal payload if there is room (or nothing else in the packet), else
        returns it (and any short ones before it) to go into the next packet."""
        payloads = packet.payloads

        def short(p: Payload) -> bool:
            return p.compressed and len(list(p.sub_payloads())[-1][1]) + 1 < SAFE_TAIL

        deferred: list[tuple[int, int, bytes, int]] = []
        while short(payloads[-1]):
            lasts = {p.stream: i for i, p in enumerate(payloads)}
            safe = [i for i in sorted(lasts.values()) if not short(payloads[i])]
            if safe:
                payloads.append(payloads.pop(safe[0]))
                break
            tail = payloads[-1]
            subs = list(tail.sub_payloads())
            time, data = subs[-1]
            number = (tail.object_number + len(subs) - 1) & 0xFF
            extra = PAYLOAD_HEADER_BYTES + 8 - 1 if len(subs) > 1 else 8 - 1
            if (len(subs) == 1 and len(payloads) == 1) or (
                    self._room() >= extra and len(payloads) < MAX_PAYLOADS):
                # As a normal payload it stays in this packet.
                if len(subs) == 1:
                    payloads.pop()
                else:
                    tail.data = tail.data[:-1 - len(data)]
                payloads.append(normal_payload(tail.stream, number, len(data), 0, time, data,
                                               key=True))
                break
            if len(subs) == 1:
                payloads.pop()
            else:
                tail.data = tail.data[:-1 - len(data)]
            deferred.insert(0, (time - self.preroll, tail.stream, data, number))
        return deferred

    def _number(self, stream: int) -> int:
        n = self.numbers.get(stream, 0)
        self.numbers[stream] = n + 1
        return n

    def add(self, pts: int, stream: int, data: bytes) -> None:
        """Append one media object (objects come in presentation order)."""
        if len(data) <= MAX_COMPRESSED_OBJECT:
            self._add_small(pts, stream, data)
        else:
            self._add_large(pts, stream, data)

    def _room(self) -> int:
        return self.size - (self.packet.used() if self.packet else PACKET_HEADER_BYTES)

    def _add_small(self, pts: int, stream: int, data: bytes, number: int | None = None) -> None:
        number = self._number(stream) if number is None else number
        group = self.groups.get(stream)
        if group is not None:
            index, last, delta, n = group
            step = pts - last
            continues = (n == 1 and 1 <= step <= 255) or (n > 1 and step == delta)
            if continues and self._room() < 1 + len(data) and stream in self.splitters:
                # Fill the packet with the frames that fit; the rest starts the next one.
                frame_ms, split = self.splitters[stream]
                frames, k, used = split(data), 0, 1
                while k < len(frames) and used + len(frames[k]) <= self._room():
                    used += len(frames[k])
                    k += 1
                if 0 < k < len(frames) and used >= SAFE_TAIL:
                    self._add_small(pts, stream, b"".join(frames[:k]), number)
                    self.flush()
                    self._add_small(pts + k * frame_ms, stream, b"".join(frames[k:]))
                    return
            if continues and self._room() >= 1 + len(data):
                payload = self._current(pts).payloads[index]  # the group's packet
                payload.replicated = bytes([step])
                payload.data += bytes([len(data)]) + data
                self.groups[stream] = (index, pts, step, n + 1)
                self.last_pts = pts
                return
        cost = PAYLOAD_HEADER_BYTES + 1 + 1 + len(data)
        if self._room() < cost or (self.packet and len(self.packet.payloads) >= MAX_PAYLOADS):
            self.flush()
        packet = self._current(pts)
        packet.payloads.append(compressed_payload(stream, number, pts + self.preroll, 0,
                                                  [data]))
        self.groups[stream] = (len(packet.payloads) - 1, pts, 0, 1)
        self.last_pts = pts

    def _add_large(self, pts: int, stream: int, data: bytes) -> None:
        number = self._number(stream)
        offset = 0
        while offset < len(data):
            room = self._room() - PAYLOAD_HEADER_BYTES - 8
            if room < 1 or (self.packet and len(self.packet.payloads) >= MAX_PAYLOADS):
                self.flush()
                continue
            chunk = data[offset:offset + room]
            packet = self._current(pts)
            packet.payloads.append(normal_payload(stream, number, len(data), offset,
                                                  pts + self.preroll, chunk, key=True))
            self.groups.pop(stream, None)
            self.last_pts = pts
            offset += len(chunk)


def _pack(objects: list[tuple[int, int, bytes]], packet_size: int,
          preroll: int) -> list[DataPacket]:
    packer = _Packer(packet_size, preroll, {SPEECH_STREAM: (G723_SLOT_MS, split_g723)})
    for pts, stream, data in objects:
        packer.add(pts, stream, data)
    while packer.packet is not None:  # a flush may carry a short last object over
        packer.flush()
    return packer.packets


def packet_size_for(objects: list[tuple[int, int, bytes]], duration_ms: int,
                    preroll: int = PREROLL_MS) -> int:
    """Our choice of packet size: the smallest that packs the objects into one packet per
    PACKET_MS of talk, so that only a few bytes of padding are left (binary search, taking
    the greedy packing to need no more packets as the size grows; where that does not hold
    the result still fits, with a little more padding)."""
    count = max(1, -(-duration_ms // PACKET_MS))
    lo = min(MAX_PACKET_SIZE,
             max(MIN_PACKET_SIZE, -(-sum(len(o[2]) + 1 for o in objects) // count)))
    hi = MAX_PACKET_SIZE
    while lo < hi:
        mid = (lo + hi) // 2
        if len(_pack(objects, mid, preroll)) <= count:
            hi = mid
        else:
            lo = mid + 1
    return lo


def _index(packets: list[DataPacket], duration_ms: int) -> SimpleIndex:
    """Entries every whole number of seconds about one packet's duration apart (our choice:
    finer entries would repeat packets): the last packet starting at or before each time."""
    step = max(1000, duration_ms // max(len(packets), 1) // 1000 * 1000)
    entries = []
    p = 0
    for t in range(0, duration_ms + 1, step):
        while p + 1 < len(packets) and packets[p + 1].send_time <= t:
            p += 1
        entries.append((p, 1))
    return SimpleIndex(step * 10_000, entries)


def mux_asf(talk: Talk, *, packet_size: int | None = None,
            preroll_ms: int = PREROLL_MS) -> bytes:
    """The whole ASF file of ``talk``; ``packet_size`` None = computed
    (:func:`packet_size_for`)."""
    info = stream_info(talk)
    info_packets = header_packets(talk, info)
    strip = bool(info.fap_flags & FAP_FLAG_NO_START_CODE)
    objects = media_objects(talk, strip)
    duration = talk.duration_ms
    if packet_size is None:
        packet_size = packet_size_for(objects, duration, preroll_ms)
    if not MIN_PACKET_SIZE <= packet_size <= MAX_PACKET_SIZE:
        raise AsfError(f"packet size {packet_size} outside {MIN_PACKET_SIZE}.."
                       f"{MAX_PACKET_SIZE}")
    packets = _pack(objects, packet_size, preroll_ms)
    streams, bitrates = [], {}
    if talk.speech is not None:
        streams.append(StreamProperties(guids.AUDIO_MEDIA, guids.AUDIO_SPREAD, SPEECH_STREAM,
                                        G723_WAVEFORMAT.render(), AUDIO_SPREAD_SPAN1))
        bitrates[SPEECH_STREAM] = round(talk.speech.payload_bitrate())
    if talk.faps is not None:
        streams.append(StreamProperties(guids.COMMAND_MEDIA, guids.NO_ERROR_CORRECTION,
                                        FAP_STREAM))
        seconds = max(duration, 1) / 1000
        bitrates[FAP_STREAM] = round(8 * talk.faps.payload_bytes / seconds)
    if not streams:
        raise AsfError("nothing to mux: the talk has neither speech nor FAPs")
    props = FileProperties(packet_count=len(packets), play_duration=(duration + preroll_ms)
                           * 10_000, send_duration=duration * 10_000, preroll=preroll_ms,
                           min_packet_size=packet_size, max_packet_size=packet_size,
                           max_bitrate=sum(bitrates.values()))
    children: list[AsfObject] = [props, HeaderExtension()]
    if talk.title:
        children.append(ContentDescription(title=talk.title))
    children += streams
    children.append(StreamBitrateProperties(bitrates))
    children.append(TalkObject(b"".join(p.render() for p in info_packets)))
    header = HeaderObject(children)
    data_size = DataObjectHeader.SIZE + len(packets) * packet_size
    index = _index(packets, duration).render()
    props.file_size = len(header.render()) + data_size + len(index)
    body = b"".join(p.render(packet_size) for p in packets)
    return header.render() + DataObjectHeader(data_size, bytes(16), len(packets)).render() + \
        body + index


def write_asf(talk: Talk, path: str | Path, **kwargs) -> int:
    """Write ``talk`` as an ASF file; return its size in bytes."""
    data = mux_asf(talk, **kwargs)
    Path(path).write_bytes(data)
    return len(data)
