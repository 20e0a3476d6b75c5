"""MPEG-4 Systems descriptors (ISO/IEC 14496-1 §7.2.6) as carried in ``esds`` and ``iods``.

A descriptor is a tag (8 bits), a size in 1–4 bytes of 7 bits each (the top bit says
another size byte follows, §8.3.3) and the body. One class per descriptor, symmetric
``parse``/``render``; unknown descriptors inside an ES_Descriptor are kept as bytes.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from mpeg4fa.container.mp4.boxes import Reader
from mpeg4fa.errors import ParameterError

__all__ = ["DECODER_CONFIG_TAG", "DECODER_SPECIFIC_INFO_TAG", "ES_DESCRIPTOR_TAG", "ES_ID_INC_TAG",
           "MP4_IOD_TAG", "OTI_MPEG4_VISUAL", "SL_CONFIG_TAG", "SL_PREDEFINED_MP4",
           "STREAM_TYPE_VISUAL", "DecoderConfig", "EsDescriptor", "InitialObjectDescriptor",
           "read_header", "render_descriptor"]

ES_DESCRIPTOR_TAG = 0x03
DECODER_CONFIG_TAG = 0x04
DECODER_SPECIFIC_INFO_TAG = 0x05
SL_CONFIG_TAG = 0x06
ES_ID_INC_TAG = 0x0E
MP4_IOD_TAG = 0x10

#: objectTypeIndication (14496-1 Table 5; MP4RA): Visual ISO/IEC 14496-2.
OTI_MPEG4_VISUAL = 0x20
#: streamType (14496-1 Table 6).
STREAM_TYPE_VISUAL = 0x04
#: SLConfigDescriptor predefined = 2: the one 14496-14 §3.1.2 requires in MP4 files.
SL_PREDEFINED_MP4 = 2


def read_header(r: Reader) -> tuple[int, int]:
    """Tag and body size of the descriptor at the reader's position."""
    tag = r.u8()
    size = 0
    for _ in range(4):
        b = r.u8()
        size = (size << 7) | (b & 0x7F)
        if not b & 0x80:
            break
    else:
        raise r.fail("descriptor size runs past 4 bytes")
    if size > r.left:
        raise r.fail(f"descriptor tag {tag:#x} has size {size}, {r.left} bytes are left")
    return tag, size


def render_descriptor(tag: int, body: bytes) -> bytes:
    """Tag, the shortest size field, body."""
    n = len(body)
    if n >= 1 << 28:
        raise ParameterError(f"descriptor body of {n} bytes is too long")
    size = [n & 0x7F]
    n >>= 7
    while n:
        size.append(0x80 | (n & 0x7F))
        n >>= 7
    return bytes([tag, *reversed(size)]) + body


def _expect(r: Reader, tag: int, name: str) -> Reader:
    start = r.pos
    got, size = read_header(r)
    if got != tag:
        r.pos = start
        raise r.fail(f"expected {name} (tag {tag:#x}), found tag {got:#x}")
    return r.sub(size)


@dataclass
class DecoderConfig:
    """DecoderConfigDescriptor (§7.2.6.6) with its DecoderSpecificInfo (§7.2.6.7)."""

    object_type: int
    stream_type: int
    specific_info: bytes = b""
    buffer_size: int = 0
    max_bitrate: int = 0
    avg_bitrate: int = 0
    up_stream: bool = False
    extra: bytes = b""  # profileLevelIndicationIndexDescriptors etc., kept as bytes

    def render(self) -> bytes:
        flags = (self.stream_type << 2) | (int(self.up_stream) << 1) | 1  # reserved bit = 1
        body = (bytes([self.object_type, flags]) + self.buffer_size.to_bytes(3, "big")
                + struct.pack(">II", self.max_bitrate, self.avg_bitrate))
        if self.specific_info:
            body += render_descriptor(DECODER_SPECIFIC_INFO_TAG, self.specific_info)
        return render_descriptor(DECODER_CONFIG_TAG, body + self.extra)

    @classmethod
    def parse(cls, r: Reader) -> DecoderConfig:
        body = _expect(r, DECODER_CONFIG_TAG, "DecoderConfigDescriptor")
        object_type, flags = body.unpack("BB")
        buffer_size = int.from_bytes(body.take(3), "big")
        max_bitrate, avg_bitrate = body.unpack("II")
        info = b""
        if body.left and body.data[body.pos] == DECODER_SPECIFIC_INFO_TAG:
            _, size = read_header(body)
            info = body.take(size)
        return cls(object_type, flags >> 2, info, buffer_size, max_bitrate, avg_bitrate,
                   bool(flags & 2), body.take(body.left))


@dataclass
class EsDescriptor:
    """ES_Descriptor (§7.2.6.5): ES_ID, the decoder configuration and the SL configuration
    (``predefined`` 2 in MP4 files); ES_ID is 0 in an ``esds`` (14496-14 §3.1.2)."""

    decoder: DecoderConfig
    es_id: int = 0
    priority: int = 0
    sl_predefined: int = SL_PREDEFINED_MP4
    depends_on: int | None = None
    url: bytes | None = None
    ocr_es_id: int | None = None
    extra: bytes = b""

    def render(self) -> bytes:
        flags = ((self.depends_on is not None) << 7 | (self.url is not None) << 6
                 | (self.ocr_es_id is not None) << 5 | (self.priority & 0x1F))
        body = struct.pack(">HB", self.es_id, flags)
        if self.depends_on is not None:
            body += struct.pack(">H", self.depends_on)
        if self.url is not None:
            body += bytes([len(self.url)]) + self.url
        if self.ocr_es_id is not None:
            body += struct.pack(">H", self.ocr_es_id)
        body += self.decoder.render()
        body += render_descriptor(SL_CONFIG_TAG, bytes([self.sl_predefined]))
        return render_descriptor(ES_DESCRIPTOR_TAG, body + self.extra)

    @classmethod
    def parse(cls, r: Reader) -> EsDescriptor:
        body = _expect(r, ES_DESCRIPTOR_TAG, "ES_Descriptor")
        es_id, flags = body.unpack("HB")
        depends_on = body.u16() if flags & 0x80 else None
        url = body.take(body.u8()) if flags & 0x40 else None
        ocr = body.u16() if flags & 0x20 else None
        decoder = DecoderConfig.parse(body)
        sl = _expect(body, SL_CONFIG_TAG, "SLConfigDescriptor")
        predefined = sl.u8()
        sl.take(sl.left)  # custom SL fields (predefined 0) are not used in MP4 files
        return cls(decoder, es_id, flags & 0x1F, predefined, depends_on, url, ocr,
                   body.take(body.left))


@dataclass
class InitialObjectDescriptor:
    """MP4_IOD (14496-14 §3.1.2, tag 0x10; body as the InitialObjectDescriptor §7.2.6.4):
    the profile-and-level indications and the ES_ID_Inc of each track."""

    od_profile: int = 0xFF
    scene_profile: int = 0xFF
    audio_profile: int = 0xFF
    visual_profile: int = 0xFF
    graphics_profile: int = 0xFF
    track_ids: list[int] = field(default_factory=list)
    od_id: int = 1

    def render(self) -> bytes:
        # ObjectDescriptorID (10), URL_Flag 0, includeInlineProfileLevelFlag 0, reserved 1111
        head = struct.pack(">H5B", (self.od_id << 6) | 0x0F, self.od_profile,
                           self.scene_profile, self.audio_profile, self.visual_profile,
                           self.graphics_profile)
        incs = b"".join(render_descriptor(ES_ID_INC_TAG, struct.pack(">I", t))
                        for t in self.track_ids)
        return render_descriptor(MP4_IOD_TAG, head + incs)

    @classmethod
    def parse(cls, r: Reader) -> InitialObjectDescriptor:
        start = r.pos
        tag, size = read_header(r)
        if tag not in (MP4_IOD_TAG, 0x02):
            r.pos = start
            raise r.fail(f"expected an initial object descriptor, found tag {tag:#x}")
        body = r.sub(size)
        word = body.u16()
        if word & 0x20:  # URL_Flag: the descriptor is elsewhere, no profiles here
            body.take(body.left)
            return cls(od_id=word >> 6)
        od, scene, audio, visual, graphics = body.unpack("5B")
        tracks = []
        while body.left:
            sub_tag, sub_size = read_header(body)
            sub = body.sub(sub_size)
            if sub_tag == ES_ID_INC_TAG:
                tracks.append(sub.u32())
        return cls(od, scene, audio, visual, graphics, tracks, word >> 6)
