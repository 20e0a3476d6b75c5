"""Frame sinks: an MP4 file (H.264 video via PyAV/libx264, AAC speech track when there is
speech) or a directory of numbered PNG frames; :func:`render_video`, the face as the H.264
track of an MP4 talk."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from PIL import Image

from mpeg4fa.errors import RenderError

__all__ = ["AAC_BITRATE", "H264_CRF", "Mp4Writer", "PngWriter", "frame_rate_fraction"]

#: Constant rate factor of the H.264 encoder (our choice: visually lossless for faces).
H264_CRF = 18
#: AAC bit rate of the speech track, bit/s.
AAC_BITRATE = 64000


def frame_rate_fraction(fps: float) -> Fraction:
    """``fps`` as a fraction with a denominator ≤ 1001 (float(30000/1001) → 30000/1001)."""
    if not fps > 0:
        raise RenderError(f"frame rate must be positive, got {fps}")
    return Fraction(fps).limit_denominator(1001)


class Mp4Writer:
    """Encode frames into ``path`` as H.264 (yuv420p, even width and height) at ``fps``;
    ``speech`` = ``(samples float32 mono, sample_rate)`` adds an AAC track starting at 0 s.

    Use as a context manager; :meth:`write` takes ``(height, width, 3)`` uint8 frames.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float,
                 speech: tuple[np.ndarray, int] | None = None) -> None:
        if width % 2 or height % 2:
            raise RenderError(f"H.264 (yuv420p) needs an even frame size, got {width}×{height}")
        self.path, self.width, self.height = Path(path), width, height
        self._speech = speech
        self._container = av.open(str(self.path), mode="w", format="mp4")
        self._video = self._container.add_stream("libx264", rate=frame_rate_fraction(fps))
        self._video.width, self._video.height = width, height
        self._video.pix_fmt = "yuv420p"
        self._video.options = {"crf": str(H264_CRF), "preset": "medium"}
        self._audio: av.AudioStream | None = None
        if speech is not None:
            self._audio = self._container.add_stream("aac", rate=int(speech[1]))
            self._audio.layout = "mono"
            self._audio.bit_rate = AAC_BITRATE
        self.frames = 0
        self._next_slot = 0

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._container.close()

    def write(self, frame: np.ndarray, slot: int | None = None) -> None:
        """Append one ``(height, width, 3)`` uint8 RGB frame, shown from frame slot ``slot``
        (``slot / fps`` seconds; default: right after the previous frame). Slots must
        increase; a gap holds the previous picture, so the video stays in step with the
        speech when a stream skips frames."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise RenderError(f"frame must be ({self.height}, {self.width}, 3) uint8, got "
                              f"{frame.shape} {frame.dtype}")
        slot = self._next_slot if slot is None else int(slot)
        if slot < self._next_slot:
            raise RenderError(f"frame slot {slot} does not follow slot {self._next_slot - 1}")
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
        vf.pts = slot
        self._container.mux(self._video.encode(vf))
        self._next_slot = slot + 1
        self.frames += 1

    def _write_speech(self, audio: av.AudioStream, samples: np.ndarray, rate: int) -> None:
        x = np.ascontiguousarray(np.clip(np.asarray(samples, np.float32), -1.0, 1.0))
        size = audio.codec_context.frame_size or 1024
        for start in range(0, len(x), size):
            chunk = x[start:start + size]
            if len(chunk) < size:
                chunk = np.concatenate([chunk, np.zeros(size - len(chunk), np.float32)])
            af = av.AudioFrame.from_ndarray(chunk[None, :], format="fltp", layout="mono")
            af.sample_rate = int(rate)
            af.pts = start
            self._container.mux(audio.encode(af))
        self._container.mux(audio.encode(None))

    def close(self) -> None:
        """Flush the encoders and finish the file."""
        self._container.mux(self._video.encode(None))
        if self._audio is not None and self._speech is not None:
            self._write_speech(self._audio, *self._speech)
        self._container.close()


def render_video(seq, head, size: int, background=None, progress=None, *,
                 keyframes=None) -> list:
    """The face of ``seq`` (a :class:`~mpeg4fa.fap.sequence.FapSequence`, as decoded)
    rendered by the reference decoder on ``head`` at ``size``² pixels over ``background``
    and coded as H.264: the video track(s) (:class:`mpeg4fa.container.mp4.tracks.Mp4Track`)
    of the MP4 :class:`Mp4Writer` writes. ``progress(step, done, total)`` per frame;
    ``keyframes`` (:class:`mpeg4fa.fap.keyframe_file.KeyFrameFile`) replace the built-in
    viseme/expression key frames."""
    import tempfile

    from mpeg4fa.container.mp4.talk import video_tracks
    from mpeg4fa.decoder.renderer import FaceRenderer

    renderer = FaceRenderer(head, size, background=background, keyframes=keyframes)
    with tempfile.TemporaryDirectory(prefix="mpeg4fa-mp4-") as tmp:
        path = Path(tmp) / "video.mp4"
        with Mp4Writer(path, size, size, seq.frame_rate) as sink:
            for i, picture in enumerate(renderer.frames(seq)):
                sink.write(picture)
                if progress is not None:
                    progress("render", i + 1, len(seq))
        return video_tracks(path)


class PngWriter:
    """Write frames as ``frame_000000.png``, ``frame_000001.png``, … into ``directory``."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise RenderError(f"{self.directory} exists and is not a directory")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.frames = 0

    def __enter__(self) -> PngWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        return None

    def write(self, frame: np.ndarray, slot: int | None = None) -> None:
        """Write the next frame (numbered in decoding order; ``slot`` is not used)."""
        Image.fromarray(frame).save(self.directory / f"frame_{self.frames:06d}.png")
        self.frames += 1
