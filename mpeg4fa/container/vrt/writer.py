"""VRT muxer: a :class:`Talk` to a VRT byte stream (``docs/formats/vrt.md``).

Header packets first (stream info, head model, texture, background, alpha table), then
Media packets each covering one time window, with speech frames and FAP units interleaved
by timestamp, then the End packet. The first windows are short so that a player reading
over a slow link starts soon after the header; later windows are longer to keep the
per-packet overhead (14 bytes) small.
"""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.packets import (
    FAP_FLAG_BYTE_STREAM,
    FAP_FLAG_NO_START_CODE,
    AlphaPacket,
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
from mpeg4fa.packet import Packet

__all__ = ["START_WINDOWS_MS", "WINDOW_MS", "header_packets", "media_packets", "mux_vrt",
           "stream_info", "write_vrt"]

#: Media window lengths (ms): the first ones, then WINDOW_MS repeated.
START_WINDOWS_MS = (250, 500, 1000)
WINDOW_MS = 2000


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
    """``info`` (:func:`stream_info` of ``talk``) then one packet per head asset present."""
    packets: list[VrtPacket] = [info]
    if talk.head is not None:
        packets.append(HeadModelPacket(talk.head.model))
        for cls, data in ((TexturePacket, talk.head.texture),
                          (BackgroundPacket, talk.head.background),
                          (AlphaPacket, talk.head.alpha)):
            if data:
                packets.append(cls(data))
    return packets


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


def mux_vrt(talk: Talk) -> bytes:
    """The whole VRT stream of ``talk``."""
    info = stream_info(talk)
    head = header_packets(talk, info)
    body: list[VrtPacket] = [*head, *media_packets(talk, info)]
    parts = [FileHeader(len(head)).render()] + [p.render() for p in body]
    parts.append(EndPacket(len(body), talk.duration_ms).render())
    return b"".join(parts)


def write_vrt(talk: Talk, path: str | Path) -> int:
    """Write ``talk`` as a VRT file; return its size in bytes."""
    data = mux_vrt(talk)
    Path(path).write_bytes(data)
    return len(data)
