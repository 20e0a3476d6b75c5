"""``mpeg4fa inspect`` for VRT streams: packets with offsets, sizes and timestamps, bit rate
per stream, header size (ffprobe-like dict)."""

from __future__ import annotations

from mpeg4fa.container.vrt.packets import (
    FAP_FLAG_NO_START_CODE,
    FBA_PLANE_START_CODE,
    PACKET_OVERHEAD,
    MediaPacket,
    UnknownPacket,
)
from mpeg4fa.container.vrt.reader import read_vrt
from mpeg4fa.probe import Prober

__all__ = ["PROBER"]


def _probe(path: str, show_frames: bool) -> dict:
    vrt = read_vrt(path)
    talk = vrt.talk
    seconds = max(talk.duration_ms, 1) / 1000
    media = [e for e in vrt.packets if isinstance(e.packet, MediaPacket)]
    streams: list[dict] = []
    if talk.speech is not None:
        s = talk.speech
        streams.append({"index": 0, "type": "audio", "codec": s.codec,
                        "sample_rate": s.sample_rate, "frame_ms": s.frame_ms,
                        "frames": len(s.frames), "bytes": s.payload_bytes,
                        "bitrate": round(8 * s.payload_bytes / seconds),
                        "duration": s.duration})
    if talk.faps is not None:
        from mpeg4fa.container.payloads import fap_frame_count

        f = talk.faps
        # Bytes as stored: without the implied FBA plane start codes when flagged.
        stored = f.payload_bytes
        if vrt.info is not None and vrt.info.fap_flags & FAP_FLAG_NO_START_CODE:
            stored -= len(FBA_PLANE_START_CODE) * len(f.units)
        streams.append({"index": len(streams), "type": "data", "codec": f.codec,
                        "frame_rate": f.frame_rate, "frames": fap_frame_count(f),
                        "framing": f.framing, "units": len(f.units),
                        "bytes": stored, "access_unit_bytes": f.payload_bytes,
                        "bitrate": round(8 * stored / seconds),
                        "duration": f.duration_ms / 1000})
    payload = sum(s["bytes"] for s in streams)
    media_bytes = sum(e.size for e in media)
    result = {
        "format": "vrt", "path": path, "size": vrt.size, "duration": talk.duration_ms / 1000,
        "bitrate": round(8 * vrt.size / seconds), "header_bytes": vrt.header_bytes,
        "title": talk.title, "packets": len(vrt.packets),
        "overhead": {"media_packet_bytes": media_bytes,
                     "framing_bytes": media_bytes - payload,
                     "ratio": round((media_bytes - payload) / payload, 4) if payload else 0.0},
        "streams": streams,
        "head": None if talk.head is None else {
            "model_bytes": len(talk.head.model), "texture_bytes": len(talk.head.texture),
            "background_bytes": len(talk.head.background),
            "alpha_bytes": len(talk.head.alpha),
            # version 3: the header's previews of the images that followed in full
            "preview_bytes": {name: len(data) for name, data in vrt.previews.items()},
            "incomplete": list(talk.head.previews)},
        "drops": [{"offset": d.offset, "size": d.size, "reason": d.reason}
                  for d in vrt.drops],
    }
    if show_frames:
        result["packet_list"] = [{
            "offset": e.offset, "size": e.size,
            "type": type(e.packet).__name__ if not isinstance(e.packet, UnknownPacket)
            else f"unknown 0x{e.packet.ptype:02x}",
            "pts": e.packet.pts_ms / 1000, "payload": e.size - PACKET_OVERHEAD,
            **({"speech_frames": len(e.packet.speech), "fap_units": len(e.packet.faps)}
               if isinstance(e.packet, MediaPacket) else {}),
        } for e in vrt.packets]
    return result


PROBER = Prober("vrt", _probe, lambda path: read_vrt(path).talk)
