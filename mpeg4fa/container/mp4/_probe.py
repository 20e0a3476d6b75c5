"""The ``mp4`` prober: what ``mpeg4fa inspect`` prints for an MP4 file (tracks, codec,
duration, sample count, bit rate, sync samples; the FBA track's descriptor fields)."""

from __future__ import annotations

from mpeg4fa.container.mp4.boxes import FileType
from mpeg4fa.container.mp4.fba import fba_es_descriptor, profile_level
from mpeg4fa.container.mp4.file import read_mp4
from mpeg4fa.container.mp4.tracks import Mp4Track
from mpeg4fa.probe import Prober

__all__ = ["PROBER", "describe_track"]


def describe_track(track: Mp4Track, path: str | None, show_frames: bool) -> dict:
    """One track's summary (duration in seconds, bit rate in bit/s)."""
    seconds = track.seconds
    info = {"id": track.track_id, "handler": track.handler.decode("latin-1"),
            "codec": track.codec, "timescale": track.timescale, "duration": seconds,
            "samples": len(track.samples), "bytes": track.payload_bytes,
            "bitrate": 8 * track.payload_bytes / seconds if seconds else 0.0,
            "sync_samples": sum(s.sync for s in track.samples)}
    es = fba_es_descriptor(track, path)
    if es is not None:
        info.update({"type": "fba", "stream_type": es.decoder.stream_type,
                     "object_type": es.decoder.object_type,
                     "profile_level": profile_level(es.decoder.specific_info)})
    else:
        info["type"] = {b"vide": "video", b"soun": "audio"}.get(track.handler, "data")
    if show_frames:
        info["frames"] = [{"index": i, "dts": s.dts, "pts": s.dts + s.cts_offset,
                           "duration": s.duration, "bytes": len(s.data), "sync": s.sync}
                          for i, s in enumerate(track.samples)]
    return info


def _probe(path: str, show_frames: bool) -> dict:
    f = read_mp4(path)
    ftyp = f.boxes[0]
    assert isinstance(ftyp, FileType)  # parse_mp4 checks that the file starts with one
    tracks = [describe_track(t, path, show_frames) for t in f.tracks]
    iod = f.iod
    payload = sum(t["bytes"] for t in tracks)
    info = {"filename": path, "format": "mp4", "brand": ftyp.major.decode("latin-1"),
            "size": f.size, "duration": f.duration,
            "bitrate": 8 * f.size / f.duration if f.duration else 0.0,
            "payload_bytes": payload,
            "fba_track": next((t["id"] for t in tracks if t["type"] == "fba"), None),
            "tracks": tracks, "overhead_bytes": f.size - payload}
    if iod is not None:
        info["visual_profile_level"] = iod.visual_profile
    return info


PROBER = Prober("mp4", _probe, read_mp4)
