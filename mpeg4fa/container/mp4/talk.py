"""A talk as an MP4 file: the FBA track beside the speech (Opus or AAC-LC, coded by PyAV)
and optionally the rendered H.264 video (made by :func:`mpeg4fa.decoder.video.render_video`),
and back.

The speech and video samples and sample entries come from MP4s PyAV writes (FFmpeg's
encoders and muxer, so that their ``dOps``/``esds``/``avcC`` are what players expect);
:func:`mux_talk` takes their tracks over unchanged and adds the FBA track.
"""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpeg4fa.container.mp4.fba import (
    SIMPLE_FACE_ANIMATION_L1,
    fba_es_descriptor,
    fba_stream,
    fba_track,
)
from mpeg4fa.container.mp4.file import Mp4File, parse_mp4, write_mp4
from mpeg4fa.container.mp4.tracks import Mp4Track
from mpeg4fa.errors import Mp4Error

__all__ = ["MP4_SPEECH_BITRATE", "MP4_SPEECH_CODECS", "OPUS_FRAME_MS", "Mp4Talk", "decode_audio",
           "mux_talk", "read_talk_mp4", "speech_track", "video_tracks"]

#: Speech codecs of the MP4 speech track, with PyAV's encoder names.
MP4_SPEECH_CODECS: dict[str, str] = {"opus": "libopus", "aac": "aac"}
#: Default speech bit rates (bit/s). Opus: the talk's 6 kbit/s (speech.codecs); AAC-LC: our
#: choice, the lowest rate at which FFmpeg's encoder keeps 16 kHz speech intelligible.
MP4_SPEECH_BITRATE: dict[str, int] = {"opus": 6000, "aac": 16000}
#: Opus frame length (ms) in MP4: our choice, 60 ms (fewer samples, smaller tables).
OPUS_FRAME_MS = 60


def speech_track(samples: np.ndarray, rate: int, codec: str = "opus",
                 bitrate: int | None = None) -> Mp4Track:
    """The speech ``samples`` (float32 mono at ``rate`` Hz) coded as an MP4 audio track."""
    import av

    if codec not in MP4_SPEECH_CODECS:
        raise Mp4Error(f"MP4 speech codec must be one of {sorted(MP4_SPEECH_CODECS)}, not "
                       f"{codec!r}")
    buf = io.BytesIO()
    with av.open(buf, "w", format="mp4") as out:
        stream = out.add_stream(MP4_SPEECH_CODECS[codec], rate=int(rate))
        stream.layout = "mono"
        stream.bit_rate = bitrate or MP4_SPEECH_BITRATE[codec]
        if codec == "opus":
            stream.options = {"application": "voip", "frame_duration": str(OPUS_FRAME_MS)}
        ctx = stream.codec_context
        size = ctx.frame_size or 1024
        x = np.clip(np.asarray(samples, np.float32), -1.0, 1.0)
        x = np.concatenate([x, np.zeros(-len(x) % size, np.float32)])
        fmt = ctx.format.name
        for start in range(0, len(x), size):
            chunk = x[start:start + size][None, :]
            if fmt.startswith("s16"):
                chunk = np.round(chunk * 32767).astype(np.int16)
            frame = av.AudioFrame.from_ndarray(chunk, format=fmt, layout="mono")
            frame.sample_rate, frame.pts = int(rate), start
            out.mux(stream.encode(frame))
        out.mux(stream.encode(None))
    return parse_mp4(buf.getvalue(), "<speech>").tracks[0]


def video_tracks(path: str | Path) -> list[Mp4Track]:
    """The video tracks of the MP4 at ``path`` (e.g. what decoder.video.Mp4Writer wrote)."""
    return [t for t in parse_mp4(Path(path).read_bytes(), str(path)).tracks
            if t.handler == b"vide"]


def mux_talk(fba: bytes, speech: Mp4Track | None = None,
             video: list[Mp4Track] | None = None) -> bytes:
    """An MP4 of the ``.fba`` stream ``fba`` with the speech and video tracks (in the order
    video, speech, FBA). The initial object descriptor names Simple Face Animation as the
    visual profile when the FBA stream is the only visual stream."""
    tracks = [*(video or []), *([speech] if speech is not None else []), fba_track(fba)]
    profile = 0xFE if video else SIMPLE_FACE_ANIMATION_L1
    return write_mp4(tracks, visual_profile=profile)


@dataclass
class Mp4Talk:
    """What an MP4 talk holds: the file, its FBA track (None if there is none) and the
    first audio and video tracks that are not the FBA track."""

    file: Mp4File
    fba: Mp4Track | None
    speech: Mp4Track | None
    video: Mp4Track | None

    def fba_bytes(self) -> bytes:
        """The FBA stream, byte for byte as muxed."""
        if self.fba is None:
            raise Mp4Error("the MP4 file has no FBA track", path=self.file.path)
        return fba_stream(self.fba, self.file.path)

    def fap_sequence(self):
        """The FBA track decoded to FAP values (:class:`mpeg4fa.fap.sequence.FapSequence`)."""
        from mpeg4fa.fap.codecs import decode_any

        return decode_any(self.fba_bytes())

    def speech_samples(self) -> tuple[np.ndarray, int] | None:
        """The speech track decoded to float32 mono and its sample rate (by PyAV)."""
        if self.speech is None:
            return None
        return decode_audio(self.file, self.speech)


def read_talk_mp4(path: str | Path) -> Mp4Talk:
    """Parse the MP4 at ``path`` and find its FBA, speech and video tracks."""
    f = parse_mp4(Path(path).read_bytes(), str(path))
    fba = next((t for t in f.tracks if fba_es_descriptor(t, f.path) is not None), None)
    speech = next((t for t in f.tracks if t.handler == b"soun"), None)
    video = next((t for t in f.tracks if t.handler == b"vide" and t is not fba), None)
    return Mp4Talk(f, fba, speech, video)


def decode_audio(f: Mp4File, track: Mp4Track) -> tuple[np.ndarray, int]:
    """Decode ``track`` of ``f`` with PyAV to float32 mono (from an MP4 of just that
    track, so that PyAV sees the samples exactly as stored) and its sample rate."""
    import av

    data = write_mp4([dataclasses.replace(track)])
    out: list[np.ndarray] = []
    rate = 0
    try:
        with av.open(io.BytesIO(data), "r") as container:
            stream = next(iter(container.streams.audio), None)
            # a damaged sample description can leave FFmpeg with no audio stream or no codec
            if stream is None or stream.codec_context is None:
                raise Mp4Error(f"speech track {track.track_id}: FFmpeg finds no audio codec "
                               "in its sample description", path=f.path)
            rate = stream.codec_context.sample_rate
            resampler = av.AudioResampler(format="flt", layout="mono", rate=rate)
            for frame in container.decode(stream):
                for mono in resampler.resample(frame):
                    out.append(mono.to_ndarray().reshape(-1))
    except av.FFmpegError as exc:
        raise Mp4Error(f"speech track {track.track_id} does not decode: {exc}",
                       path=f.path) from None
    if not out and track.samples:  # damaged samples FFmpeg skips: say so, no empty speech
        raise Mp4Error(f"speech track {track.track_id}: none of its {len(track.samples)} "
                       "samples decodes", path=f.path)
    return (np.concatenate(out) if out else np.zeros(0, np.float32)), rate
