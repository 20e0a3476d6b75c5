"""Read any audio file PyAV opens, as mono float32 samples at a chosen rate; the prober of
the audio kinds :func:`mpeg4fa.probe.sniff` recognises (WAV, FLAC, Ogg, AIFF, MP3)."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np

from mpeg4fa.errors import AudioError
from mpeg4fa.probe import Prober

__all__ = ["PROBER", "load_audio", "save_wav"]


def _open(path: str) -> av.container.InputContainer:
    try:
        return av.open(path)
    except av.error.InvalidDataError:
        raise AudioError("not an audio file (FFmpeg recognises no audio or video format "
                         "in it)", path=path) from None
    except (av.error.FFmpegError, UnicodeDecodeError) as exc:
        raise AudioError(f"cannot open audio: {getattr(exc, 'strerror', None) or exc}",
                         path=path) from None


def _audio_stream(container: av.container.InputContainer, path: str) -> av.AudioStream:
    streams = container.streams.audio
    if not streams:
        raise AudioError(f"not an audio file: it holds no audio stream (format "
                         f"{container.format.name})", path=path)
    return streams[0]


def load_audio(path: str | Path, sample_rate: int = 16000, mono: bool = True) -> np.ndarray:
    """Decode the first audio stream of ``path``, resampled to ``sample_rate`` Hz.

    Returns float32 samples in [-1, 1], shape ``(n,)`` when ``mono`` else ``(channels, n)``.
    """
    path = str(path)
    layout = "mono" if mono else None
    with _open(path) as container:
        stream = _audio_stream(container, path)
        resampler = av.AudioResampler(format="flt", layout=layout or stream.layout.name,
                                      rate=sample_rate)
        chunks: list[np.ndarray] = []
        try:
            for frame in container.decode(stream):
                for out in resampler.resample(frame):
                    chunks.append(out.to_ndarray())
            for out in resampler.resample(None):
                chunks.append(out.to_ndarray())
        except av.error.FFmpegError as exc:
            raise AudioError(f"cannot decode audio: {exc.strerror or exc}", path=path) \
                from None
    if not chunks:
        channels = 1 if mono else stream.channels
        data = np.zeros((channels, 0), dtype=np.float32)
    else:
        data = np.concatenate(chunks, axis=1).astype(np.float32, copy=False)
    return data[0] if mono else data


def save_wav(path: str | Path, samples: np.ndarray, sample_rate: int = 16000) -> None:
    """Write mono float samples in [-1, 1] as a 16-bit PCM WAV file."""
    pcm = np.clip(np.asarray(samples, dtype=np.float64), -1.0, 1.0)
    pcm = np.round(pcm * 32767).astype(np.int16)
    with av.open(str(path), "w", format="wav") as out:
        stream = out.add_stream("pcm_s16le", rate=sample_rate, layout="mono")
        frame = av.AudioFrame.from_ndarray(pcm.reshape(1, -1), format="s16", layout="mono")
        frame.sample_rate = sample_rate
        for packet in stream.encode(frame):
            out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)


def _probe(path: str, show_frames: bool) -> dict:
    """Container format, codec, rate (Hz), channels and duration (s) of the first audio
    stream, as FFmpeg reads them (``show_frames`` adds nothing: no frames of ours)."""
    with _open(path) as container:
        stream = _audio_stream(container, path)
        if stream.duration is not None and stream.time_base is not None:
            seconds = float(stream.duration * stream.time_base)
        else:  # the container's duration, in AV_TIME_BASE units (µs)
            seconds = container.duration / av.time_base if container.duration else 0.0
        return {"format": "audio", "filename": path, "container": container.format.name,
                "codec": stream.codec_context.name, "sample_rate": stream.codec_context.rate,
                "channels": stream.codec_context.channels, "duration": seconds}


#: Audio files: ``inspect`` describes them, ``mpeg4fa.open`` returns 16 kHz mono samples.
PROBER = Prober("audio", _probe, lambda path: load_audio(path))
