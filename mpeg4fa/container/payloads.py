"""FAP and head payloads for the containers: a FapSequence as one access unit per frame
(through the FAP codecs' packetisers), a head model as its container assets, and back."""

from __future__ import annotations

import dataclasses
import struct
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from mpeg4fa.container.talk import FapTrack, HeadAssets
from mpeg4fa.errors import HeadModelError, PayloadError, naming_file
from mpeg4fa.fap.codecs import (
    DEFAULT_CODEC,
    FAP_TEXT,
    RAW,
    decode_any,
    detect_fap_stream,
    fap_codec,
)
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.syntax import PLANE_START_CODES
from mpeg4fa.fap.raw import RawHeader, decode_raw
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.packet import Packet

if TYPE_CHECKING:
    from mpeg4fa.fap.fba.rate_control import RateControlOptions

__all__ = ["TEXTURE_QUALITY", "TEXTURE_SIDE", "fap_frame_count", "fap_sequence", "fap_stream_bytes",
           "fap_track", "head_assets", "head_from_assets", "scaled_head", "stream_track"]

#: Our choice for the carried texture: longest side 256 pixels (the paper's 256×256
#: texture budget), JPEG quality 80.
TEXTURE_SIDE = 256
TEXTURE_QUALITY = 80


def fap_track(seq: FapSequence, codec: str = DEFAULT_CODEC, drop_other: bool = False,
              quant: int | None = None, rate_control: RateControlOptions | None = None
              ) -> FapTrack:
    """Encode ``seq`` as one access unit per frame with the packetiser of the codec table's
    entry (:class:`mpeg4fa.fap.codecs.PacketEncoder`): FBA arithmetic or DCT packets
    (config = the 5-byte decoder configuration) or raw FAP packets (config = the 16-byte
    raw header; ``drop_other`` drops the FAPs it cannot carry instead of failing).
    ``quant`` is the FBA modes' ``fap_quant`` (None: the encoder's default). With
    ``rate_control`` (arith) the rate-controlled encoder codes it: frames it skips have no
    unit (the previous unit's ``skip_frames`` counts them)."""
    config, units = fap_codec(codec).encode_packets(seq, drop_other=drop_other, quant=quant,
                                                    rate_control=rate_control)
    return FapTrack(codec, seq.frame_rate, units, config)


def fap_stream_bytes(track: FapTrack) -> bytes:
    """The stand-alone FAP stream of ``track``: a ``.fba`` file (arith, dct) or a raw FAP
    file — configuration, the access units in order, and the FBA end code unless the last
    unit already ends with it (a stream carried as given, :func:`stream_track`; the FBA
    stuffing rule keeps ``00 00 01`` out of coded data, so the test is exact)."""
    body = track.config + b"".join(u.data for u in track.units)
    end = fap_codec(track.codec).end_code
    return body if body.endswith(end) else body + end


def stream_track(data: bytes, name: str | None = None) -> FapTrack:
    """A FAP stream (``.fba`` or raw FAP) as a FAP track that carries its bytes unchanged:
    :func:`fap_stream_bytes` of the result is ``data``.

    Raw: config = the 16-byte header, one unit per frame. FBA: the stream is cut where
    each plane ends — before the plane start code of the next plane where there is one,
    else after the byte holding the plane's last bit; the unit of a plane is what
    completes it (planes ending in the byte of the previous cut get no unit of their own;
    a DCT segment's plane also stands for the frames its data fills, so its unit lasts
    until the next one), the last unit keeps the stuffing and end code. When every plane
    but the first begins with a plane start code the units are whole planes
    (``framing="plane"``, what :func:`fap_track` makes); otherwise ``framing="stream"``.
    ``name`` labels errors.
    """
    with naming_file(name):
        kind = detect_fap_stream(data)
        if kind == FAP_TEXT:
            raise PayloadError("an ASCII .fap file is not a FAP stream: code it with "
                               "fap_track")
        if kind == RAW:
            header = RawHeader.parse(data)
            seq = decode_raw(data)
            size, base = header.frame_bytes, len(data) - len(seq) * header.frame_bytes
            units = [Packet(int(n), data[base + i * size:base + (i + 1) * size])
                     for i, n in enumerate(seq.frame_numbers - seq.frame_numbers[:1])]
            return FapTrack(RAW, header.frame_rate, units, data[:base])
        result = decode_fba(data)
    n = len(result)
    if not n:
        raise PayloadError("the FBA stream holds no frame")
    start, end = result.bit_offset, result.bit_offset + result.bits

    codes = [struct.pack(">I", c) for c in PLANE_START_CODES]

    def plane_code_at(i: int) -> int:
        # the plane start code of frame i follows the next_start_code stuffing after the
        # bit where frame i begins (the whole 4 bytes: a stuffing byte may be 00)
        return min(at for at in (data.find(c, int(start[i]) // 8) for c in codes) if at >= 0)

    # a frame of no bits is one its plane's data fills (a DCT segment, fap-dct.md §2): it
    # belongs to that plane's unit
    planes = [i for i in range(n) if i == 0 or result.bits[i]]
    cuts = [plane_code_at(0) if result.start_code[0] else 4]
    cuts += [plane_code_at(i) if result.start_code[i] else -(-int(end[i - 1]) // 8)
             for i in planes[1:]]
    cuts.append(len(data))
    numbers = result.sequence.frame_numbers
    units = [Packet(int(numbers[i]), data[cuts[k]:cuts[k + 1]]) for k, i in enumerate(planes)
             if cuts[k + 1] > cuts[k]]
    codec = detect_fap_stream(data)
    framing = "plane" if bool(result.start_code[planes[1:]].all()) else "stream"
    return FapTrack(codec, result.frame_rate, units, data[:cuts[0]], framing)


def fap_frame_count(track: FapTrack) -> int:
    """Frames in ``track``, decoded to count them: a unit is a plane, and a DCT segment's
    plane stands for all its frames (a stream carried as given is cut at frame ends)."""
    return len(fap_sequence(track))


def fap_sequence(track: FapTrack) -> FapSequence:
    """Decode ``track`` back to FAP values."""
    return decode_any(fap_stream_bytes(track))


def scaled_head(head: HeadModel, side: int = TEXTURE_SIDE) -> HeadModel:
    """``head`` with its texture and alpha table scaled down (aspect kept) so that the
    longer side is at most ``side`` pixels; the image plane is rescaled to match, and the
    uv coordinates, being normalised, stay valid."""
    # a head has both texture and alpha table or neither (HeadModel checks)
    if head.texture is None or head.alpha is None or max(head.texture.shape[:2]) <= side:
        return head
    h, w = head.texture.shape[:2]
    scale = side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    texture = np.asarray(Image.fromarray(head.texture).resize(size, Image.Resampling.LANCZOS))
    alpha = np.asarray(Image.fromarray(head.alpha).resize(size, Image.Resampling.BILINEAR))
    sx, sy = size[0] / w, size[1] / h
    return dataclasses.replace(head, texture=texture, alpha=alpha,
                               pixel_mm=head.pixel_mm / sx,
                               image_origin=head.image_origin * np.array([sx, sy], np.float32))


def head_assets(head: HeadModel, side: int = TEXTURE_SIDE) -> HeadAssets:
    """The container assets of ``head``: model blob, texture JPEG (scaled by
    :func:`scaled_head`), alpha table PNG."""
    head = scaled_head(head, side)
    texture = head.texture_jpeg(TEXTURE_QUALITY) if head.texture is not None else b""
    alpha = head.alpha_bytes() if head.alpha is not None else b""
    return HeadAssets(head.to_bytes(), texture, b"", alpha)


def head_from_assets(assets: HeadAssets, path: str | None = None) -> HeadModel:
    """Rebuild the head model (with texture and alpha if carried); errors name ``path``,
    the container the assets came from, when given."""
    try:
        texture = HeadModel.texture_from_jpeg(assets.texture) if assets.texture else None
        alpha = HeadModel.alpha_from_bytes(assets.alpha) if assets.alpha else None
        return HeadModel.from_bytes(assets.model, texture, alpha, fit=assets.previews)
    except HeadModelError as exc:
        if path is None:
            raise
        # the blob's own offsets are kept in the message: they are not offsets in ``path``
        raise exc.located(path=path, offset=None,
                          reason=f"head assets: {exc.location()}: {exc.reason}") from None
