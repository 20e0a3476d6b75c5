"""``mpeg4fa inspect`` for ASF files: objects and data packets with offsets and sizes,
payload timestamps, bit rate per stream (ffprobe-like dict)."""

from __future__ import annotations

from mpeg4fa.container.asf import guids
from mpeg4fa.container.asf.demux import read_asf
from mpeg4fa.container.asf.objects import StreamProperties, TalkObject, WaveFormat
from mpeg4fa.probe import Prober

__all__ = ["PROBER"]


def _probe(path: str, show_frames: bool) -> dict:
    asf = read_asf(path)
    fp = asf.file_properties
    duration = fp.send_duration / 1e7 if fp.send_duration else asf.talk.duration_ms / 1000
    seconds = max(duration, 1e-3)
    streams: list[dict] = []
    for number, sp in sorted(asf.streams.items()):
        objects = [o for o in asf.objects if o.stream == number]
        nbytes = sum(len(o.data) for o in objects)
        entry = {"index": len(streams), "stream_number": number,
                 "type": {"audio": "audio", "video": "video"}.get(sp.type_name, "data"),
                 "asf_type": sp.type_name, "objects": len(objects), "bytes": nbytes,
                 "bitrate": round(8 * nbytes / seconds)}
        if sp.stream_type == guids.AUDIO_MEDIA:
            fmt = WaveFormat.parse(sp.type_specific)
            entry.update(codec="g723_1" if fmt.format_tag == 0x0042 else
                         f"0x{fmt.format_tag:04x}", format_tag=fmt.format_tag,
                         sample_rate=fmt.sample_rate, channels=fmt.channels)
        else:
            faps = asf.talk.faps
            entry["codec"] = faps.codec if faps is not None else "unknown"
        streams.append(entry)
    header_objects: list[dict] = []
    for child in asf.header.children:
        item = {"object": getattr(child, "NAME", "unknown"), "size": len(child.render())}
        if isinstance(child, StreamProperties):
            item["stream_number"] = child.stream_number
        header_objects.append(item)
    talk_objects = asf.header.find(TalkObject)
    result = {
        "format": "asf", "path": path, "size": asf.size, "duration": duration,
        "bitrate": round(8 * asf.size / seconds), "header_bytes": asf.header_bytes,
        "talk_object_bytes": len(talk_objects[0].render()) if talk_objects else 0,
        "packet_size": fp.min_packet_size, "packets": len(asf.packets),
        "preroll_ms": fp.preroll, "title": asf.talk.title, "streams": streams,
        "header_objects": header_objects,
        "simple_index_entries": len(asf.index.entries) if asf.index else 0,
    }
    if show_frames:
        result["packet_list"] = [{
            "offset": r.offset, "send_time": r.packet.send_time / 1000,
            "duration": r.packet.duration / 1000,
            "payloads": [{"stream": p.stream, "compressed": p.compressed,
                          "pts": (p.presentation_time - fp.preroll) / 1000,
                          "size": len(p.data)} for p in r.packet.payloads],
        } for r in asf.packets]
    return result


PROBER = Prober("asf", _probe, lambda path: read_asf(path).talk)
