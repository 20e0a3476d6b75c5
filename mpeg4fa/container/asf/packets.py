"""ASF data packets (facts §1.10): error-correction bytes, payload parsing information and
payloads (single or multiple, normal or compressed), padding to the fixed packet size.

The parser accepts every length-type combination the specification allows; the renderer
writes what FFmpeg writes and all readers tested accept: EC ``82 00 00``, multiple payloads
with WORD payload lengths, padding length as a WORD, property flags ``0x5D`` (replicated
data length BYTE, offset DWORD, media object number BYTE, stream number BYTE).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

from mpeg4fa.container.asf.objects import Reader
from mpeg4fa.errors import AsfError

__all__ = ["EC_BYTES", "LENGTH_FLAGS", "MAX_PAYLOADS", "PACKET_HEADER_BYTES",
           "PAYLOAD_HEADER_BYTES", "PAYLOAD_LENGTH_WORD", "PROPERTY_FLAGS", "DataPacket",
           "Payload", "compressed_payload", "normal_payload"]

EC_BYTES = b"\x82\x00\x00"
#: Length type flags: multiple payloads, padding length WORD, no packet length/sequence.
LENGTH_FLAGS = 0x01 | (2 << 3)
PROPERTY_FLAGS = 0x5D
#: Payload flags bits 6-7: payload length type WORD.
PAYLOAD_LENGTH_WORD = 2 << 6
MAX_PAYLOADS = 63
#: Bytes of a rendered packet before the first payload (EC, flags, padding, times,
#: payload flags).
PACKET_HEADER_BYTES = len(EC_BYTES) + 2 + 2 + 4 + 2 + 1
#: Bytes of one payload before its data, without the replicated data.
PAYLOAD_HEADER_BYTES = 1 + 1 + 4 + 1 + 2


@dataclass
class Payload:
    """One payload. ``replicated`` holds 8+ bytes (object size, presentation time ms,
    extension data) for normal payloads, or 1 byte (the time delta) for a compressed
    payload, where ``offset`` is the presentation time and ``data`` the sub-payloads."""

    stream: int
    object_number: int
    offset: int
    replicated: bytes
    data: bytes
    key: bool = False

    @property
    def compressed(self) -> bool:
        return len(self.replicated) == 1

    @property
    def object_size(self) -> int:
        return struct.unpack_from("<I", self.replicated)[0] if len(self.replicated) >= 8 \
            else len(self.data)

    @property
    def presentation_time(self) -> int:
        """Presentation time in ms, preroll included (of the first sub-payload if
        compressed)."""
        if self.compressed:
            return self.offset
        return struct.unpack_from("<I", self.replicated, 4)[0] if len(self.replicated) >= 8 \
            else 0

    def sub_payloads(self, base: int = 0, path: str | None = None) -> Iterator[tuple[int, bytes]]:
        """(presentation time ms, object bytes) of each sub-payload of a compressed
        payload."""
        r = Reader(self.data, base, path)
        time, delta = self.offset, self.replicated[0]
        while r.left:
            (n,) = r.unpack("B")
            yield time, r.take(n)
            time += delta

    def render(self) -> bytes:
        stream = (self.stream & 0x7F) | (0x80 if self.key else 0)
        return struct.pack("<BBIB", stream, self.object_number & 0xFF, self.offset,
                           len(self.replicated)) + self.replicated + \
            struct.pack("<H", len(self.data)) + self.data

    @property
    def size(self) -> int:
        return PAYLOAD_HEADER_BYTES + len(self.replicated) + len(self.data)


def normal_payload(stream: int, number: int, object_size: int, offset: int, pts_ms: int,
                   data: bytes, key: bool = False) -> Payload:
    """A payload carrying ``data`` at ``offset`` of a media object of ``object_size``."""
    return Payload(stream, number, offset, struct.pack("<II", object_size, pts_ms), data, key)


def compressed_payload(stream: int, number: int, pts_ms: int, delta_ms: int,
                       objects: list[bytes]) -> Payload:
    """A compressed payload: whole objects < 256 bytes, ``delta_ms`` apart."""
    data = b"".join(bytes([len(o)]) + o for o in objects)
    return Payload(stream, number, pts_ms, bytes([delta_ms]), data)


@dataclass
class DataPacket:
    """One fixed-size data packet: send time and duration (ms), payloads."""

    send_time: int
    duration: int
    payloads: list[Payload] = field(default_factory=list)

    def used(self) -> int:
        return PACKET_HEADER_BYTES + sum(p.size for p in self.payloads)

    def render(self, packet_size: int) -> bytes:
        if len(self.payloads) > MAX_PAYLOADS:
            raise AsfError(f"{len(self.payloads)} payloads in one packet, at most "
                           f"{MAX_PAYLOADS}")
        padding = packet_size - self.used()
        if padding < 0:
            raise AsfError(f"packet content of {self.used()} bytes exceeds the packet size "
                           f"{packet_size}")
        return EC_BYTES + struct.pack("<BBHIHB", LENGTH_FLAGS, PROPERTY_FLAGS, padding,
                                      self.send_time, self.duration,
                                      PAYLOAD_LENGTH_WORD | len(self.payloads)) + \
            b"".join(p.render() for p in self.payloads) + bytes(padding)

    @classmethod
    def parse(cls, data: bytes, base: int = 0, path: str | None = None) -> DataPacket:
        """Parse one packet of exactly ``len(data)`` bytes starting at file offset ``base``."""
        r = Reader(data, base, path)
        (first,) = r.unpack("B")
        if first & 0x80:
            if first & 0x60:
                r.pos -= 1
                raise r.fail(f"error correction length type {(first >> 5) & 3} must be 0")
            if first & 0x10:
                r.pos -= 1
                raise r.fail("opaque error correction data is not supported")
            r.take(first & 0x0F)
            (flags,) = r.unpack("B")
        else:
            flags = first
        (props,) = r.unpack("B")
        packet_length = r.sized((flags >> 5) & 3)
        r.sized((flags >> 1) & 3)
        padding = r.sized((flags >> 3) & 3)
        send_time, duration = r.unpack("IH")
        if packet_length:
            if packet_length > len(data):
                raise r.fail(f"packet length {packet_length} exceeds the packet size "
                             f"{len(data)}")
            padding += len(data) - packet_length
        end = len(data) - padding
        if end < r.pos:
            raise r.fail(f"padding of {padding} bytes overlaps the packet header")
        body = Reader(data[:end], base, path)
        body.pos = r.pos
        packet = cls(send_time, duration)
        rep_t, off_t, num_t, str_t = props & 3, (props >> 2) & 3, (props >> 4) & 3, \
            (props >> 6) & 3
        if str_t != 1:
            raise body.fail(f"stream number length type {str_t} must be 1 (BYTE)")
        if flags & 1:
            (pflags,) = body.unpack("B")
            count, len_t = pflags & 0x3F, pflags >> 6
            if len_t == 0:
                raise body.fail("payload length type 0 in a multiple-payload packet")
            for _ in range(count):
                packet.payloads.append(_parse_payload(body, rep_t, off_t, num_t, len_t))
        else:
            packet.payloads.append(_parse_payload(body, rep_t, off_t, num_t, None))
        return packet


def _parse_payload(r: Reader, rep_t: int, off_t: int, num_t: int,
                   len_t: int | None) -> Payload:
    (stream,) = r.unpack("B")
    number = r.sized(num_t)
    offset = r.sized(off_t)
    rep_len = r.sized(rep_t)
    if 2 <= rep_len <= 7:
        raise r.fail(f"replicated data length {rep_len} (must be 0, 1 or ≥ 8)")
    replicated = r.take(rep_len)
    size = r.left if len_t is None else r.sized(len_t)
    payload = Payload(stream & 0x7F, number, offset, replicated, r.take(size),
                      bool(stream & 0x80))
    if payload.compressed:
        # Validate the sub-payload chain now so that a bad one names its packet.
        for _ in payload.sub_payloads(r.base + r.pos - size, r.path):
            pass
    return payload
