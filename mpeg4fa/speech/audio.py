"""Read any audio file PyAV opens, as mono float32 samples at a chosen rate."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np

from mpeg4fa.errors import AudioError


def load_audio(path: str | Path, sample_rate: int = 16000, mono: bool = True) -> np.ndarray:
    """Decode the first audio stream of ``path``, resampled to ``sample_rate`` Hz.

    Returns float32 samples in [-1, 1], shape ``(n,)`` when ``mono`` else ``(channels, n)``.
    """
    path = str(path)
    layout = "mono" if mono else None
    try:
        container = av.open(path)
    except av.error.InvalidDataError:
        raise AudioError("not an audio file (FFmpeg recognises no audio or video format "
                         "in it)", path=path) from None
    except (av.error.FFmpegError, UnicodeDecodeError) as exc:
        raise AudioError(f"cannot open audio: {getattr(exc, 'strerror', None) or exc}",
                         path=path) from None
    with container:
        streams = container.streams.audio
        if not streams:
            raise AudioError(f"not an audio file: it holds no audio stream (format "
                             f"{container.format.name})", path=path)
        stream = streams[0]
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
