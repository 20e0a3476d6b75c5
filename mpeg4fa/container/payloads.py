"""FAP and head payloads for the containers: a FapSequence as one access unit per frame
(through the FAP codecs' packetisers), a head model as its container assets, and back."""

from __future__ import annotations

import dataclasses

import numpy as np
from PIL import Image

from mpeg4fa.container.talk import FapTrack, HeadAssets
from mpeg4fa.fap.codecs import DEFAULT_CODEC, decode_any, fap_codec
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.packet import Packet

#: Our choice for the carried texture: longest side 256 pixels (the paper's 256×256
#: texture budget), JPEG quality 80.
TEXTURE_SIDE = 256
TEXTURE_QUALITY = 80


def fap_track(seq: FapSequence, codec: str = DEFAULT_CODEC,
              drop_other: bool = False) -> FapTrack:
    """Encode ``seq`` as one access unit per frame with the codec's packetiser: FBA
    arithmetic or DCT packets (config = the 5-byte decoder configuration) or raw FAP packets
    (config = the 16-byte raw header; ``drop_other`` drops the FAPs it cannot carry instead
    of failing). :class:`~mpeg4fa.fap.codecs.FapCodecError` for an unknown codec."""
    config, packets = fap_codec(codec).encode_packets(seq, drop_other)
    return FapTrack(codec, seq.frame_rate, [Packet(i, p) for i, p in enumerate(packets)],
                    config)


def fap_stream_bytes(track: FapTrack) -> bytes:
    """The stand-alone FAP stream of ``track``: a ``.fba`` file (arith, dct) or a raw FAP
    file — configuration, the access units in order, and the FBA end code."""
    return fap_codec(track.codec).stream_bytes(track.config, [u.data for u in track.units])


def fap_sequence(track: FapTrack) -> FapSequence:
    """Decode ``track`` back to FAP values."""
    return decode_any(fap_stream_bytes(track))


def scaled_head(head: HeadModel, side: int = TEXTURE_SIDE) -> HeadModel:
    """``head`` with its texture and alpha table scaled down (aspect kept) so that the
    longer side is at most ``side`` pixels; the image plane is rescaled to match, and the
    uv coordinates, being normalised, stay valid."""
    if head.texture is None or max(head.texture.shape[:2]) <= side:
        return head
    h, w = head.texture.shape[:2]
    scale = side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    texture = np.asarray(Image.fromarray(head.texture).resize(size, Image.LANCZOS))
    alpha = np.asarray(Image.fromarray(head.alpha).resize(size, Image.BILINEAR))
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


def head_from_assets(assets: HeadAssets) -> HeadModel:
    """Rebuild the head model (with texture and alpha if carried)."""
    texture = HeadModel.texture_from_jpeg(assets.texture) if assets.texture else None
    alpha = HeadModel.alpha_from_bytes(assets.alpha) if assets.alpha else None
    return HeadModel.from_bytes(assets.model, texture, alpha)
