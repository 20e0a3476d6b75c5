"""VRT muxer: a :class:`Talk` to a VRT byte stream (``docs/formats/vrt.md``).

Header packets first (stream info, head model, then small previews of the texture,
background and alpha table), then Media packets each covering one time window, with speech
frames and FAP units interleaved by timestamp, the full images in AssetPart packets among
them, then the End packet. The first windows are short so that a player reading over a slow
link starts soon after the header; later windows are longer to keep the per-packet overhead
(14 bytes) small.
"""

from __future__ import annotations

import io
from pathlib import Path

from PIL import Image

from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.packets import (
    FAP_FLAG_BYTE_STREAM,
    FAP_FLAG_NO_START_CODE,
    PACKET_OVERHEAD,
    AlphaPacket,
    AssetPartPacket,
    BackgroundPacket,
    EndPacket,
    FileHeader,
    HeadModelPacket,
    MediaPacket,
    StreamInfo,
    TexturePacket,
    VrtPacket,
)
from mpeg4fa.errors import VrtError
from mpeg4fa.fap.codecs import fap_codec
from mpeg4fa.fdp.head_model import MAX_IMAGE_PIXELS
from mpeg4fa.packet import Packet

__all__ = ["MAX_PART", "MIN_PART", "PREVIEW_QUALITY", "PREVIEW_SIDE", "REFINE_BYTES_PER_S",
           "START_WINDOWS_MS", "WINDOW_MS", "header_packets", "interleave", "media_packets",
           "mux_vrt", "preview_image", "progressive_header", "stream_info", "write_vrt"]

#: Media window lengths (ms): the first ones, then WINDOW_MS repeated.
START_WINDOWS_MS = (250, 500, 1000)
WINDOW_MS = 2000
#: Our choice for the progressive header (version 3): previews at most 48 pixels on their
#: longer side (the texture JPEG at quality 50: 870 B for the default head, against
#: 12.9 KB for the 256-px texture) ...
PREVIEW_SIDE = 48
PREVIEW_QUALITY = 50
#: ... and the full images spread among the Media packets so that, after the header, the
#: stream up to the end of each media window carries at most this many bytes per second of
#: talk (12 kbit/s: a 14.4 kbit/s modem link stays ahead of playback while they arrive).
REFINE_BYTES_PER_S = 1500
#: An AssetPart is at least this long (smaller budgets wait for the next window) and at
#: most MAX_PART bytes (after the last Media packet the rest goes in parts of this size).
MIN_PART = 256
MAX_PART = 1 << 16


def stream_info(talk: Talk) -> StreamInfo:
    """The StreamInfo packet describing ``talk``."""
    info = StreamInfo(duration_ms=talk.duration_ms, title=talk.title)
    if talk.speech is not None:
        s = talk.speech
        info.speech_codec, info.speech_rate, info.speech_frame_ms = s.codec, s.sample_rate, \
            s.frame_ms
        info.speech_bitrate, info.speech_samples, info.speech_config = s.bitrate, \
            s.num_samples, s.config
    if talk.faps is not None:
        f = talk.faps
        rate = f.rate_fraction
        if not (0 < rate.numerator <= 0xFFFF and 0 < rate.denominator <= 0xFFFF):
            raise VrtError(f"FAP frame rate {f.frame_rate} cannot be stored as a 16/16-bit "
                           "fraction")
        info.fap_codec, info.fap_rate_num, info.fap_rate_den = f.codec, rate.numerator, \
            rate.denominator
        info.fap_frames = len(f.units)
        info.fap_config = f.config
        code = fap_codec(f.codec).unit_start_code
        if code and f.units and all(u.data.startswith(code) for u in f.units):
            info.fap_flags |= FAP_FLAG_NO_START_CODE
        if f.framing == "stream":
            info.fap_flags |= FAP_FLAG_BYTE_STREAM
    return info


def header_packets(talk: Talk, info: StreamInfo) -> list[VrtPacket]:
    """``info`` (:func:`stream_info` of ``talk``) then one packet per head asset present (the
    full assets: what ASF's Talk object carries)."""
    packets: list[VrtPacket] = [info]
    if talk.head is not None:
        packets.append(HeadModelPacket(talk.head.model))
        for cls, data in ((TexturePacket, talk.head.texture),
                          (BackgroundPacket, talk.head.background),
                          (AlphaPacket, talk.head.alpha)):
            if data:
                packets.append(cls(data))
    return packets


def preview_image(data: bytes, kind: str) -> bytes | None:
    """A small version of a header image (``kind`` "jpeg" or "png"): longer side scaled to
    :data:`PREVIEW_SIDE`, JPEG at :data:`PREVIEW_QUALITY` or 8-bit greyscale PNG; None when
    the image does not decode (it is carried as it is) or the preview would not be smaller."""
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.width * im.height > MAX_IMAGE_PIXELS:
                return None  # not decoded here either (HeadModel refuses it)
            im.load()
            scale = PREVIEW_SIDE / max(im.size)
            size = (max(1, round(im.width * scale)), max(1, round(im.height * scale)))
            buf = io.BytesIO()
            if kind == "jpeg":
                im.convert("RGB").resize(size, Image.Resampling.LANCZOS).save(
                    buf, format="JPEG", quality=PREVIEW_QUALITY, optimize=True)
            else:
                im.convert("L").resize(size, Image.Resampling.BILINEAR).save(buf, format="PNG",
                                                                  optimize=True)
    except Exception:  # Pillow raises many types; a damaged image is carried unchanged
        return None
    preview = buf.getvalue()
    return preview if len(preview) < len(data) else None


def progressive_header(talk: Talk, info: StreamInfo
                       ) -> tuple[list[VrtPacket], list[tuple[int, bytes]]]:
    """The header packets of a version-3 stream — the head images replaced by their
    previews where :func:`preview_image` makes one — and the full images still to send, as
    (header packet type, bytes), texture first."""
    packets = header_packets(talk, info)
    later: list[tuple[int, bytes]] = []
    for k, packet in enumerate(packets):
        if isinstance(packet, TexturePacket | BackgroundPacket | AlphaPacket):
            preview = preview_image(packet.data,
                                    "png" if isinstance(packet, AlphaPacket) else "jpeg")
            if preview is not None:
                later.append((packet.TYPE, packet.data))
                packets[k] = type(packet)(preview)
    order = (TexturePacket.TYPE, AlphaPacket.TYPE, BackgroundPacket.TYPE)
    return packets, sorted(later, key=lambda item: order.index(item[0]))


def _window_starts(duration_ms: int) -> list[int]:
    starts, t = [], 0
    for length in START_WINDOWS_MS:
        starts.append(t)
        t += length
    while t < duration_ms:
        starts.append(t)
        t += WINDOW_MS
    return starts


def media_packets(talk: Talk, info: StreamInfo) -> list[MediaPacket]:
    """The Media packets of ``talk`` (stored as ``info`` says): one per non-empty window."""
    units: list[tuple[int, int, Packet]] = []
    if talk.speech is not None:
        units += [(talk.speech.pts_ms(f), 0, f) for f in talk.speech.frames]
    if talk.faps is not None:
        units += [(talk.faps.pts_ms(u), 1, u) for u in talk.faps.units]
    last = max((t for t, _, _ in units), default=0)
    starts = _window_starts(last + 1)
    codec = talk.speech.codec if talk.speech is not None else "g723_1"
    packets = [MediaPacket(start, speech_codec=codec, fap_flags=info.fap_flags)
               for start in starts]
    w = 0
    for t, stream, unit in sorted(units, key=lambda u: (u[0], u[1])):
        while w + 1 < len(starts) and starts[w + 1] <= t:
            w += 1
        (packets[w].speech if stream == 0 else packets[w].faps).append(unit)
    for packet in packets:
        packet.speech.sort(key=lambda f: f.index)
        packet.faps.sort(key=lambda u: u.index)
    return [p for p in packets if p.speech or p.faps]


def _window_end(starts: list[int], pts_ms: int, duration_ms: int) -> int:
    return next((t for t in starts if t > pts_ms), max(duration_ms, pts_ms))


def interleave(media: list[MediaPacket], later: list[tuple[int, bytes]], duration_ms: int
               ) -> list[VrtPacket]:
    """The timed packets: the Media packets with the full images cut into AssetParts after
    them, within :data:`REFINE_BYTES_PER_S` of talk up to each window's end; what is left
    follows the last Media packet."""
    starts = _window_starts(duration_ms)
    queue = [(asset, data, 0) for asset, data in later]
    out: list[VrtPacket] = []
    sent = 0

    def part(budget: int, pts: int) -> int:
        asset, data, offset = queue[0]
        size = min(len(data) - offset, budget)
        out.append(AssetPartPacket(asset, len(data), offset, data[offset:offset + size], pts))
        if offset + size == len(data):
            queue.pop(0)
        else:
            queue[0] = (asset, data, offset + size)
        return PACKET_OVERHEAD + 9 + size

    for packet in media:
        out.append(packet)
        sent += len(packet.render())
        budget = REFINE_BYTES_PER_S * _window_end(starts, packet.pts_ms, duration_ms) // 1000
        while queue and budget - sent - PACKET_OVERHEAD - 9 >= MIN_PART:
            sent += part(budget - sent - PACKET_OVERHEAD - 9, packet.pts_ms)
    pts = media[-1].pts_ms if media else 0
    while queue:
        part(MAX_PART, pts)
    return out


def mux_vrt(talk: Talk) -> bytes:
    """The whole VRT stream of ``talk`` (version 3, progressive header)."""
    info = stream_info(talk)
    head, later = progressive_header(talk, info)
    body = head + interleave(media_packets(talk, info), later, talk.duration_ms)
    parts = [FileHeader(len(head)).render()] + [p.render() for p in body]
    parts.append(EndPacket(len(body), talk.duration_ms).render())
    return b"".join(parts)


def write_vrt(talk: Talk, path: str | Path) -> int:
    """Write ``talk`` as a VRT file; return its size in bytes."""
    data = mux_vrt(talk)
    Path(path).write_bytes(data)
    return len(data)
