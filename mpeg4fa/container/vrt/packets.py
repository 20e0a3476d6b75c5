"""VRT stream layout (``docs/formats/vrt.md``): file header, packet framing and one class per
packet type, registered by its type code, each with symmetric ``parse``/``render``.

Everything is little-endian. A packet is::

    0   2  sync  b"VP"
    2   1  type
    3   3  payload length n (unsigned 24-bit)
    6   4  pts, milliseconds (header packets: 0)
    10  n  payload
    10+n 4 CRC-32 (zlib.crc32) of bytes 2 .. 10+n (type, length, pts, payload)
"""

from __future__ import annotations

import struct
import zlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from mpeg4fa._bytes import ByteReader, leb128
from mpeg4fa.errors import SpeechCodecError, VrtError
from mpeg4fa.fap.codecs import fap_codec, fap_codec_by_id
from mpeg4fa.packet import Packet
from mpeg4fa.probe import matches, signature
from mpeg4fa.speech.track import g723_frame_size

__all__ = ["ASSET_NAMES", "CRC_SIZE", "FAP_FLAG_BYTE_STREAM", "FAP_FLAG_NO_START_CODE",
           "FBA_PLANE_START_CODE", "FILE_HEADER_SIZE", "MAGIC", "MAX_PAYLOAD", "MAX_RICE_K",
           "PACKET_HEADER_SIZE", "PACKET_OVERHEAD", "PACKET_TYPES", "RUN_FAP", "RUN_SPEECH",
           "SPEECH_CODECS", "SPEECH_CODEC_NAMES", "SYNC", "VERSION", "VERSIONS", "AlphaPacket",
           "AssetPartPacket", "BackgroundPacket", "EndPacket", "FileHeader", "HeadModelPacket",
           "KnownPacket", "MediaPacket", "PacketHeader", "StreamInfo", "TexturePacket",
           "UnknownPacket", "VrtPacket", "check_crc", "crc32", "fap_framing", "frame_packet",
           "parse_packet", "read_rice_lengths", "rice_lengths"]

MAGIC = signature("vrt")
#: The version the writer writes: 3 (a progressive header: small images first, the full ones
#: in AssetPart packets among the media). Version 2 streams (no AssetPart) are read too.
VERSION = 3
VERSIONS = (2, 3)
FILE_HEADER_SIZE = 12
SYNC = b"VP"
PACKET_HEADER_SIZE = 10
CRC_SIZE = 4
PACKET_OVERHEAD = PACKET_HEADER_SIZE + CRC_SIZE
MAX_PAYLOAD = (1 << 24) - 1

#: Speech codec ids in the StreamInfo packet.
SPEECH_CODECS: dict[str, int] = {"g723_1": 1, "opus": 2}
SPEECH_CODEC_NAMES: dict[int, str] = {v: k for k, v in SPEECH_CODECS.items()}
#: Run stream ids inside a Media packet.
RUN_SPEECH, RUN_FAP = 0, 1
#: StreamInfo FAP flag: every FAP unit began with the FBA plane start code, which is not
#: stored (a reader puts it back), like start codes in length-prefixed video samples.
FAP_FLAG_NO_START_CODE = 0x01
#: StreamInfo FAP flag: the units are consecutive pieces of one FBA stream carried as
#: given (FapTrack.framing "stream"), not one plane each.
FAP_FLAG_BYTE_STREAM = 0x02
FBA_PLANE_START_CODE = b"\x00\x00\x01\xbb"


def fap_framing(fap_flags: int) -> str:
    """FapTrack.framing from the StreamInfo FAP flags."""
    return "stream" if fap_flags & FAP_FLAG_BYTE_STREAM else "plane"


def crc32(data: bytes) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


# -- file header --------------------------------------------------------------------------

@dataclass(frozen=True)
class FileHeader:
    """The 12-byte file header: magic, version, flags, header packet count, CRC-32."""

    header_packets: int
    version: int = VERSION
    flags: int = 0

    def render(self) -> bytes:
        head = MAGIC + struct.pack("<BBH", self.version, self.flags, self.header_packets)
        return head + struct.pack("<I", crc32(head))

    @classmethod
    def parse(cls, data: bytes, path: str | None = None) -> FileHeader:
        if len(data) < FILE_HEADER_SIZE:
            raise VrtError(f"file header needs {FILE_HEADER_SIZE} bytes, got {len(data)}",
                           path=path, offset=0)
        if not matches(data, "vrt"):
            raise VrtError(f"bad magic {data[:4]!r}, expected {MAGIC!r}", path=path, offset=0)
        version, flags, count = struct.unpack_from("<BBH", data, 4)
        if version not in VERSIONS:
            raise VrtError(f"unsupported VRT version {version}", path=path, offset=4)
        (crc,) = struct.unpack_from("<I", data, 8)
        if crc != crc32(data[:8]):
            raise VrtError("file header CRC mismatch", path=path, offset=8)
        return cls(count, version, flags)


# -- packet framing -----------------------------------------------------------------------

def frame_packet(ptype: int, pts_ms: int, payload: bytes) -> bytes:
    """Sync, header, payload and CRC of one packet."""
    if len(payload) > MAX_PAYLOAD:
        raise VrtError(f"packet payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if not 0 <= pts_ms <= 0xFFFFFFFF:
        raise VrtError(f"pts {pts_ms} ms outside 0..2^32-1")
    body = struct.pack("<B", ptype) + len(payload).to_bytes(3, "little") + \
        struct.pack("<I", pts_ms) + payload
    return SYNC + body + struct.pack("<I", crc32(body))


@dataclass(frozen=True)
class PacketHeader:
    """The fixed 10 bytes before a payload."""

    ptype: int
    length: int
    pts_ms: int

    @classmethod
    def parse(cls, data: bytes) -> PacketHeader | None:
        """The header at the start of ``data`` (≥ 10 bytes), or None if the sync is wrong."""
        if data[:2] != SYNC:
            return None
        ptype = data[2]
        length = int.from_bytes(data[3:6], "little")
        (pts,) = struct.unpack_from("<I", data, 6)
        return cls(ptype, length, pts)

    @property
    def total(self) -> int:
        return PACKET_OVERHEAD + self.length


def check_crc(packet: bytes) -> bool:
    """True when the CRC at the end of ``packet`` (a whole framed packet) matches."""
    (crc,) = struct.unpack_from("<I", packet, len(packet) - CRC_SIZE)
    return crc == crc32(packet[2:-CRC_SIZE])


# -- bounded reads ------------------------------------------------------------------------

class _Cursor(ByteReader):
    """The shared bounds-checked reader over one packet payload, raising :class:`VrtError`
    at the stream offset."""

    ERROR = VrtError

    def __init__(self, data: bytes, offset: int, path: str | None) -> None:
        super().__init__(data, offset, path)

    def string(self) -> str:
        (n,) = self.unpack("<H")
        try:
            return self.take(n).decode("utf-8")
        except UnicodeDecodeError:
            raise self.fail("string is not UTF-8") from None


# -- packet types -------------------------------------------------------------------------

PACKET_TYPES: dict[int, type[KnownPacket]] = {}


def _register(cls: type[KnownPacket]) -> type[KnownPacket]:
    PACKET_TYPES[cls.TYPE] = cls
    return cls


class VrtPacket(ABC):
    """Base of all packets: ``TYPE`` code, ``HEADER`` (part of the stream header); each
    renders its payload (the types this reader interprets also parse it:
    :class:`KnownPacket`)."""

    TYPE: ClassVar[int]
    HEADER: ClassVar[bool] = True
    pts_ms: int = 0

    @abstractmethod
    def render_payload(self) -> bytes:
        """The packet's payload bytes (after type and length)."""

    def render(self) -> bytes:
        return frame_packet(self.TYPE, self.pts_ms, self.render_payload())


class KnownPacket(VrtPacket):
    """A packet of a type this reader interprets (registered by ``TYPE``): parsed from its
    payload."""

    @classmethod
    @abstractmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int) -> VrtPacket:
        """The packet whose payload ``cursor`` holds."""



def parse_packet(packet: bytes, offset: int = 0, path: str | None = None,
                 info: StreamInfo | None = None) -> VrtPacket:
    """The typed packet of one framed, CRC-checked packet starting at stream ``offset``.

    ``info`` (the stream's StreamInfo packet) says how the units of Media packets are
    stored.
    """
    header = PacketHeader.parse(packet)
    if header is None:
        raise VrtError("no packet sync", path=path, offset=offset)
    cls = PACKET_TYPES.get(header.ptype)
    if cls is None:
        return UnknownPacket(header.ptype, packet[PACKET_HEADER_SIZE:-CRC_SIZE], header.pts_ms)
    cursor = _Cursor(packet[PACKET_HEADER_SIZE:-CRC_SIZE], offset + PACKET_HEADER_SIZE, path)
    if cls is MediaPacket:
        result: VrtPacket = MediaPacket.parse_payload(cursor, header.pts_ms, info)
    else:
        result = cls.parse_payload(cursor, header.pts_ms)
    if cursor.left:
        raise cursor.fail(f"{cursor.left} unexpected bytes at the end of a "
                          f"{cls.__name__}")
    return result


@dataclass
class UnknownPacket(VrtPacket):
    """A packet of a type this version does not know (kept, skipped by players)."""

    ptype: int
    payload: bytes
    pts_ms: int = 0

    def render_payload(self) -> bytes:
        return self.payload

    def render(self) -> bytes:
        return frame_packet(self.ptype, self.pts_ms, self.payload)


@_register
@dataclass
class StreamInfo(KnownPacket):
    """Type 0x01, the first header packet: what the streams are.

    ``speech_codec`` is "" when there is no speech; ``fap_codec`` "" when no FAPs.
    """

    TYPE: ClassVar[int] = 0x01
    duration_ms: int = 0
    speech_codec: str = ""
    speech_rate: int = 0
    speech_frame_ms: int = 0
    speech_bitrate: int = 0
    speech_samples: int = 0
    speech_config: bytes = b""
    fap_codec: str = ""
    fap_flags: int = 0
    fap_rate_num: int = 25
    fap_rate_den: int = 1
    fap_frames: int = 0
    fap_config: bytes = b""
    title: str = ""
    pts_ms: int = 0

    def render_payload(self) -> bytes:
        title = self.title.encode("utf-8")
        return b"".join([
            struct.pack("<I", self.duration_ms),
            struct.pack("<BIHII", SPEECH_CODECS.get(self.speech_codec, 0), self.speech_rate,
                        self.speech_frame_ms, self.speech_bitrate, self.speech_samples),
            struct.pack("<H", len(self.speech_config)), self.speech_config,
            struct.pack("<BBHHI", fap_codec(self.fap_codec).id if self.fap_codec else 0,
                        self.fap_flags,
                        self.fap_rate_num, self.fap_rate_den, self.fap_frames),
            struct.pack("<I", len(self.fap_config)), self.fap_config,
            struct.pack("<H", len(title)), title,
        ])

    @classmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int) -> StreamInfo:
        (duration,) = cursor.unpack("<I")
        sc, rate, frame_ms, bitrate, samples = cursor.unpack("<BIHII")
        if sc and sc not in SPEECH_CODEC_NAMES:
            raise cursor.fail(f"unknown speech codec id {sc}")
        (n,) = cursor.unpack("<H")
        speech_config = cursor.take(n)
        fc, fap_flags, num, den, frames = cursor.unpack("<BBHHI")
        codec = fap_codec_by_id(fc)
        if fc and codec is None:
            raise cursor.fail(f"unknown FAP codec id {fc}")
        if fc and (num == 0 or den == 0):
            raise cursor.fail(f"FAP frame rate {num}/{den} is not positive")
        if sc and (rate == 0 or frame_ms == 0):
            raise cursor.fail("speech sample rate and frame duration must be positive")
        (n,) = cursor.unpack("<I")
        fap_config = cursor.take(n)
        title = cursor.string()
        return cls(duration, SPEECH_CODEC_NAMES.get(sc, ""), rate, frame_ms, bitrate, samples,
                   speech_config, codec.name if codec else "", fap_flags, num, den, frames,
                   fap_config, title, pts_ms)


@dataclass
class _BlobPacket(KnownPacket):
    """A header packet whose payload is one opaque blob."""

    data: bytes = b""
    pts_ms: int = 0

    def render_payload(self) -> bytes:
        return self.data

    @classmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int) -> _BlobPacket:
        return cls(cursor.take(cursor.left), pts_ms)


@_register
class HeadModelPacket(_BlobPacket):
    """Type 0x02: the serialised head model (``HeadModel.to_bytes()``)."""

    TYPE: ClassVar[int] = 0x02


@_register
class TexturePacket(_BlobPacket):
    """Type 0x03: the face texture, a JPEG file."""

    TYPE: ClassVar[int] = 0x03


@_register
class BackgroundPacket(_BlobPacket):
    """Type 0x04: the optional background image, a JPEG file."""

    TYPE: ClassVar[int] = 0x04


@_register
class AlphaPacket(_BlobPacket):
    """Type 0x05: the alpha-blending table in texture space, a greyscale PNG file."""

    TYPE: ClassVar[int] = 0x05


#: The header image an AssetPart completes, by the type of its header packet.
ASSET_NAMES: dict[int, str] = {0x03: "texture", 0x04: "background", 0x05: "alpha"}


@_register
@dataclass
class AssetPartPacket(KnownPacket):
    """Type 0x11 (version 3): bytes ``offset .. offset + len(data)`` of a header image of
    ``total`` bytes (``asset``: the type of its header packet, 0x03/0x04/0x05). The parts of
    one image come in order; once they are all in, the image replaces the one of the header
    (there a small preview of it)."""

    TYPE: ClassVar[int] = 0x11
    HEADER: ClassVar[bool] = False
    asset: int = 0x03
    total: int = 0
    offset: int = 0
    data: bytes = b""
    pts_ms: int = 0

    def render_payload(self) -> bytes:
        return struct.pack("<BII", self.asset, self.total, self.offset) + self.data

    @classmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int) -> AssetPartPacket:
        asset, total, offset = cursor.unpack("<BII")
        if asset not in ASSET_NAMES:
            raise cursor.fail(f"asset part of unknown header image type 0x{asset:02x}")
        data = cursor.take(cursor.left)
        if offset + len(data) > total:
            raise cursor.fail(f"asset part {offset}..{offset + len(data)} runs past the "
                              f"image's {total} bytes")
        return cls(asset, total, offset, data, pts_ms)


@_register
@dataclass
class MediaPacket(KnownPacket):
    """Type 0x10: speech frames and FAP access units of one time window, as runs.

    Run: stream (BYTE, 0 speech / 1 FAP), first slot or frame index (LEB128), count
    (LEB128, ≥ 1), then ``count`` units on consecutive indices. G.723.1 frames are stored
    back to back (self-delimiting by their type bits); for Opus frames and FAP units a
    Rice-coded length table (:func:`rice_lengths`) comes first, then the units back to
    back. The speech codec comes from the StreamInfo packet
    (``speech_codec``).
    """

    TYPE: ClassVar[int] = 0x10
    HEADER: ClassVar[bool] = False
    pts_ms: int = 0
    speech: list[Packet] = field(default_factory=list)
    faps: list[Packet] = field(default_factory=list)
    speech_codec: str = "g723_1"
    fap_flags: int = 0

    def render_payload(self) -> bytes:
        out = bytearray()
        strip = len(FBA_PLANE_START_CODE) if self.fap_flags & FAP_FLAG_NO_START_CODE else 0
        for stream, units in ((RUN_SPEECH, self.speech), (RUN_FAP, self.faps)):
            self_delimiting = stream == RUN_SPEECH and self.speech_codec == "g723_1"
            for run in _runs(units):
                out += bytes([stream]) + leb128(run[0].index) + leb128(len(run))
                datas = [u.data[strip:] if stream == RUN_FAP else u.data for u in run]
                if self_delimiting:
                    # the reader finds each frame's end from its type bits alone (§5)
                    for u in run:
                        if not u.data or len(u.data) != g723_frame_size(u.data[0]):
                            need = g723_frame_size(u.data[0]) if u.data else 1
                            raise SpeechCodecError(
                                f"G.723.1 frame {u.index}: {len(u.data)} bytes, its type bits "
                                f"say {need}")
                else:
                    out += rice_lengths([len(d) for d in datas])
                out += b"".join(datas)
        return bytes(out)

    @classmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int,
                      info: StreamInfo | None = None) -> MediaPacket:
        speech_codec = info.speech_codec if info is not None and info.speech_codec else \
            "g723_1"
        fap_flags = info.fap_flags if info is not None else 0
        prefix = FBA_PLANE_START_CODE if fap_flags & FAP_FLAG_NO_START_CODE else b""
        packet = cls(pts_ms, speech_codec=speech_codec, fap_flags=fap_flags)
        while cursor.left:
            (stream,) = cursor.take(1)
            first = cursor.leb128()
            count = cursor.leb128()
            if stream not in (RUN_SPEECH, RUN_FAP):
                raise cursor.fail(f"unknown run stream {stream}")
            # Every unit takes at least one bit of the length table or one byte of a
            # G.723.1 frame: the count cannot exceed what is left.
            if count == 0 or count > 8 * cursor.left:
                raise cursor.fail(f"run count {count} impossible with {cursor.left} bytes "
                                  "left")
            self_delimiting = stream == RUN_SPEECH and speech_codec == "g723_1"
            if self_delimiting and count > cursor.left:
                raise cursor.fail(f"run count {count} impossible with {cursor.left} bytes "
                                  "left")
            sizes = None if self_delimiting else read_rice_lengths(cursor, count)
            for k in range(count):
                size = g723_frame_size(cursor.peek_byte()) if sizes is None else sizes[k]
                data = cursor.take(size)
                if stream == RUN_SPEECH:
                    packet.speech.append(Packet(first + k, data))
                else:
                    packet.faps.append(Packet(first + k, prefix + data))
        return packet


#: Largest Rice parameter a length table may use (lengths < 2**24 need no more).
MAX_RICE_K = 24


def rice_lengths(lengths: list[int]) -> bytes:
    """The length table of a run (docs/formats/vrt.md, "Length table"): LEB128 base (the
    smallest length), BYTE k, then each length − base Rice-coded with parameter k (quotient
    in unary as 1-bits ended by a 0-bit, then the k low bits, most significant first),
    packed MSB-first and zero-padded to a byte. The writer picks the k that codes shortest."""
    base = min(lengths)
    deltas = [n - base for n in lengths]
    best_k = min(range(MAX_RICE_K + 1),
                 key=lambda k: sum((d >> k) + 1 + k for d in deltas))
    bits: list[str] = []
    for d in deltas:
        low = format(d & ((1 << best_k) - 1), f"0{best_k}b") if best_k else ""
        bits.append("1" * (d >> best_k) + "0" + low)
    joined = "".join(bits)
    joined += "0" * (-len(joined) % 8)
    return leb128(base) + bytes([best_k]) + int(joined, 2).to_bytes(len(joined) // 8, "big")


def read_rice_lengths(cursor: _Cursor, count: int) -> list[int]:
    """Read the length table of a run of ``count`` units (see :func:`rice_lengths`); every
    length is checked against the bytes left in the payload."""
    base = cursor.leb128()
    (k,) = cursor.take(1)
    if k > MAX_RICE_K:
        raise cursor.fail(f"Rice parameter {k} above {MAX_RICE_K}")
    limit = cursor.left
    if base > limit:
        raise cursor.fail(f"unit length {base} exceeds the {limit} bytes left")
    table = cursor.data[cursor.pos:cursor.pos + limit]
    lengths, bit, total = [], 0, 0
    nbits = 8 * len(table)
    for _ in range(count):
        q = 0
        while True:
            if bit >= nbits:
                raise cursor.fail("length table runs past the payload")
            one = (table[bit >> 3] >> (7 - (bit & 7))) & 1
            bit += 1
            if not one:
                break
            q += 1
        if bit + k > nbits:
            raise cursor.fail("length table runs past the payload")
        low = 0
        for _ in range(k):
            low = (low << 1) | ((table[bit >> 3] >> (7 - (bit & 7))) & 1)
            bit += 1
        size = base + (q << k) + low
        total += size
        if total + (bit + 7) // 8 > limit:
            raise cursor.fail(f"units of {total} bytes exceed the {limit} bytes left")
        lengths.append(size)
    cursor.take((bit + 7) // 8)
    return lengths


def _runs(units: list) -> list[list]:
    """Split units (sorted by index) into runs of consecutive indices."""
    runs: list[list] = []
    for unit in units:
        if runs and unit.index == runs[-1][-1].index + 1:
            runs[-1].append(unit)
        else:
            runs.append([unit])
    return runs


@_register
@dataclass
class EndPacket(KnownPacket):
    """Type 0x7F, the last packet: how many packets came before it (file header excluded).

    Its pts is the duration in ms. A stream without it was cut short.
    """

    TYPE: ClassVar[int] = 0x7F
    HEADER: ClassVar[bool] = False
    packet_count: int = 0
    pts_ms: int = 0

    def render_payload(self) -> bytes:
        return struct.pack("<I", self.packet_count)

    @classmethod
    def parse_payload(cls, cursor: _Cursor, pts_ms: int) -> EndPacket:
        (count,) = cursor.unpack("<I")
        return cls(count, pts_ms)
