"""The main job: speech in, talking head out (paper Fig. 1 end to end).

speech audio → lip sync (FAP 1 visemes, jaw/lip FAPs, FAP 2 emotion) → FAP stream
(raw, arithmetic or DCT) → individualised 2½-D head → VRT stream and/or ASF file with the
speech (G.723.1 or Opus) → for ``.mp4`` the FBA stream as its own track, the speech coded as
Opus (or AAC-LC) from the source audio, and the reference decoder's frames as H.264.

The MP4's video shows what a receiver of the stream shows: it is rendered from the
*decoded* FAP stream.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from mpeg4fa.animation.idle_motion import add_idle_motion
from mpeg4fa.container.asf.mux import mux_asf
from mpeg4fa.container.payloads import (
    fap_sequence,
    fap_stream_bytes,
    fap_track,
    head_assets,
)
from mpeg4fa.container.talk import FapTrack, Talk
from mpeg4fa.container.vrt.packets import FileHeader
from mpeg4fa.container.vrt.writer import mux_vrt, progressive_header, stream_info
from mpeg4fa.errors import TalkError
from mpeg4fa.exchange import load
from mpeg4fa.fap.codecs import ARITH, DEFAULT_CODEC, fap_codec, fap_codecs
from mpeg4fa.fap.fba.rate_control import hold_skipped, rate_options
from mpeg4fa.fap.keyframe_file import KeyFrameFile
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.probe import probe
from mpeg4fa.speech.audio import load_audio
from mpeg4fa.speech.coarticulation import EmotionSpan
from mpeg4fa.speech.codecs import encode_speech
from mpeg4fa.speech.languages import check_language
from mpeg4fa.speech.lipsync import check_fps, lipsync
from mpeg4fa.speech.track import SPEECH_CODECS

__all__ = ["LIPSYNC_RATE", "OUTPUT_SUFFIXES", "PAPER_HEADER_KB", "PAPER_KBITS", "TalkResult",
           "demo_speech", "paper_faps", "resolve_head", "talk"]

#: Bit rate and header size of the paper's system (Section 5), for the report.
PAPER_KBITS = 14.0
PAPER_HEADER_KB = 120.0
OUTPUT_SUFFIXES = (".vrt", ".asf", ".mp4")
LIPSYNC_RATE = 16000


@dataclass
class TalkResult:
    """What :func:`talk` made: the FAP sequence, the container record, the files written
    and a JSON-ready report (durations in s, rates in kbit/s, sizes in bytes)."""

    sequence: FapSequence
    container: Talk
    head: HeadModel
    outputs: dict[str, int] = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    keyframes: KeyFrameFile | None = None


def resolve_head(*, head: str | Path | HeadModel | None = None,
                 portrait: str | Path | None = None,
                 points: str | Path | None = None) -> HeadModel:
    """The head to animate: a given model, a portrait individualised from its feature points,
    or the embedded default (Grace Hopper)."""
    if head is not None and portrait is not None:
        raise TalkError("give either a head model or a portrait with points, not both")
    if portrait is not None:
        if points is None:
            raise TalkError("a portrait needs its feature-point file (--points)")
        from mpeg4fa.animation.individualise import individualise_files

        return individualise_files(portrait, points)
    if isinstance(head, HeadModel):
        return head
    return load("head", head)


def _emotion_spans(emotion: str | EmotionSpan | Sequence[str | EmotionSpan] | None
                   ) -> list[EmotionSpan]:
    if emotion is None:
        return []
    items = [emotion] if isinstance(emotion, (str, EmotionSpan)) else list(emotion)
    return [EmotionSpan.parse(e) if isinstance(e, str) else e for e in items]


def talk(speech: str | Path, outputs: Sequence[str | Path], *, text: str | None = None,
         language: str = "en",
         head: str | Path | HeadModel | None = None, portrait: str | Path | None = None,
         points: str | Path | None = None,
         emotion: str | EmotionSpan | Sequence[str | EmotionSpan] | None = None,
         background: str | Path | None = None, mode: str = DEFAULT_CODEC,
         speech_codec: str = "g723_1", fps: float = 30.0, size: int = 256,
         faps: str = "paper", max_error: float | None = 1.0, intra_seconds: float = 2.0,
         video: bool = True, mp4_speech: str = "opus", keyframes: str | Path | None = None,
         progress: Callable[[str, int, int], None] | None = None) -> TalkResult:
    """Run the whole pipeline on the audio file ``speech`` and write every path in
    ``outputs`` (``.vrt``, ``.asf`` and/or ``.mp4``, chosen by suffix).

    ``text`` is the transcript (sharper lip sync by forced alignment) in ``language``
    (ISO 639: en, de, fr, es, zh/cmn — characters and/or pinyin with tone digits; see
    docs/lipsync-languages.md); ``emotion`` e.g.
    ``"joy:30"``; ``background`` (MP4) an image file or a colour (``"white"``,
    ``"#rrggbb"``, ``"r,g,b"``); ``mode`` the FAP coding (``arith``, ``dct`` or ``raw``);
    ``size`` the MP4 frame size in px; ``faps`` ``"paper"`` sends the paper's nine
    high-level FAPs (viseme, expression, eyelids with blinks, head rotation with a slow sway;
    the decoder derives the lips from the visemes), ``"all"`` also the lip sync's low-level
    jaw and lip FAPs. ``max_error`` (arith) runs the rate-controlled encoder with that error
    budget in quantiser steps and an intra frame every ``intra_seconds`` at least (None: the
    plain encoder, fap_quant 2). ``progress(step, done, total)`` is called while rendering.
    ``keyframes`` a key-frame file (``docs/formats/keyframes.md``) whose visemes and
    expressions replace the built-in ones in the lip sync and the rendering.
    """
    paths = [Path(p) for p in outputs]
    if not paths:
        raise TalkError("no output: give at least one .vrt, .asf or .mp4 path")
    for p in paths:
        if p.suffix.lower() not in OUTPUT_SUFFIXES:
            raise TalkError(f"output {p.name!r} must end in .vrt, .asf or .mp4")
    if faps not in ("paper", "all"):
        raise TalkError(f"faps must be 'paper' or 'all', not {faps!r}")
    if mode not in fap_codecs():
        raise TalkError(f"mode must be one of {', '.join(fap_codecs())}, not {mode!r}")
    fba = " or ".join(repr(c.name) for c in fap_codecs().values() if c.carries_all)
    if not fap_codec(mode).carries_all and faps == "all":
        raise TalkError(f"mode {mode!r} carries only FAPs 1, 2, 19-22 and 48-50, not the lip "
                        f"FAPs that faps 'all' adds: use faps 'paper', or mode {fba}")
    if speech_codec not in SPEECH_CODECS:
        raise TalkError(f"speech codec must be one of {', '.join(SPEECH_CODECS)}, not "
                        f"{speech_codec!r}")
    if any(p.suffix.lower() == ".mp4" for p in paths):
        from mpeg4fa.container.mp4.talk import MP4_SPEECH_CODECS

        if not fap_codec(mode).carries_all:
            raise TalkError(f"an MP4 carries an FBA stream: mode {fba}, not {mode!r}")
        if mp4_speech not in MP4_SPEECH_CODECS:
            raise TalkError(f"MP4 speech codec must be one of {', '.join(MP4_SPEECH_CODECS)}, "
                            f"not {mp4_speech!r}")
    # Every argument is checked before the (seconds-long) lip sync starts.
    check_fps(fps)
    check_language(language)
    spans = _emotion_spans(emotion)
    bg = None
    if any(p.suffix.lower() == ".mp4" for p in paths):
        from mpeg4fa.render.composite import background_from, check_frame_size

        check_frame_size(size)
        bg = background_from(background, size, size) if background is not None else None
    head_model = resolve_head(head=head, portrait=portrait, points=points)
    report: dict = {"speech": str(speech)}
    t0 = time.perf_counter()
    samples = load_audio(speech, LIPSYNC_RATE)
    if not len(samples):
        raise TalkError(f"{speech}: no audio samples")
    keys = load("keyframes", keyframes) if keyframes is not None else None
    seq = lipsync(samples, text, fps=fps, emotion=spans, keyframes=keys, language=language)
    if faps == "paper":
        seq = paper_faps(seq)
    report["lipsync_seconds"] = time.perf_counter() - t0
    track = encode_speech(samples, LIPSYNC_RATE, speech_codec)
    control = None
    if mode == ARITH and max_error is not None:
        control = rate_options(max_error, intra_seconds)
    faps_track = fap_track(seq, mode, rate_control=control)
    container = Talk(track, faps_track, head_assets(head_model), Path(speech).stem)
    duration = max(container.duration_ms, 1) / 1000
    # the VRT header: what a player waits for before the first frame (version 3: the head
    # model and previews of its images; the full images follow among the media)
    head_packets, _ = progressive_header(container, stream_info(container))
    header = len(FileHeader(len(head_packets)).render()) + sum(
        len(p.render()) for p in head_packets)
    report.update({
        "duration": duration, "frames": len(seq), "frame_rate": fps, "fap_mode": mode,
        "speech_codec": speech_codec,
        "speech_kbits": 8 * track.payload_bytes / duration / 1000,
        # FAP units as coded; the containers carry them without their plane start codes
        # where the format signals packet boundaries (see the per-file figures).
        "fap_kbits": 8 * faps_track.payload_bytes / duration / 1000,
        "header_bytes": header,
        "head_bytes": container.head.total_bytes if container.head is not None else 0,
        "paper": {"total_kbits": PAPER_KBITS, "header_kb": PAPER_HEADER_KB},
        "files": {},
    })
    result = TalkResult(seq, container, head_model, report=report, keyframes=keys)
    mp4_faps = faps_track
    if control is not None and control.skip_frames and any(
            p.suffix.lower() == ".mp4" for p in paths):
        # Our choice: the MP4 gets every frame coded. A skipped frame lengthens the sample
        # before it, and each change of duration is an 8-byte ``stts`` entry (and uneven
        # chunks ``stsc`` entries): on a 30 s talk skipping 227 of 900 frames saves 259 B of
        # FBA samples and costs ~2 KB of sample tables (the file: 30,013 B with skips, 28,227
        # with every frame coded; docs/formats/mp4.md). VRT and ASF carry a skipped frame for
        # nothing.
        mp4_faps = fap_track(seq, mode, rate_control=replace(control, skip_frames=False))
    for p in paths:
        if p.suffix.lower() == ".mp4":
            _write_mp4(result, mp4_faps, p, samples, bg, size if video else 0, mp4_speech,
                       progress)
            continue
        data = mux_vrt(container) if p.suffix.lower() == ".vrt" else mux_asf(container)
        p.write_bytes(data)
        result.outputs[str(p)] = len(data)
        report["files"][str(p)] = _container_figures(p, duration)
    carried = [f for f in report["files"].values() if "fap_kbits" in f]
    if carried:
        report["fap_kbits"] = carried[0]["fap_kbits"]
    return result


def _container_figures(path: Path, duration: float) -> dict:
    """What a written VRT/ASF file carries, as its prober reports it (kbit/s over the talk's
    duration; *media* is everything but the one-off header)."""
    info = probe(path)
    streams = {s["type"]: s for s in info["streams"]}
    size = info["size"]
    return {"bytes": size, "header_bytes": info["header_bytes"],
            "speech_kbits": streams["audio"]["bitrate"] / 1000,
            "fap_kbits": streams["data"]["bitrate"] / 1000,
            "media_kbits": 8 * (size - info["header_bytes"]) / duration / 1000,
            "total_kbits": 8 * size / duration / 1000}


def paper_faps(seq: FapSequence) -> FapSequence:
    """Keep FAPs 1 and 2 of ``seq`` and add blinks and head sway: the paper's nine
    high-level FAPs (Section 5.1)."""
    high = seq.copy()
    high.mask[:, 2:] = False
    return add_idle_motion(high)


def _write_mp4(result: TalkResult, faps: FapTrack, path: Path, samples, background,
               size: int, speech_codec: str,
               progress: Callable[[str, int, int], None] | None) -> None:
    """The MP4: FBA track, speech coded from the source ``samples`` (16 kHz), and when
    ``size`` > 0 the face rendered from the decoded FAPs on ``background`` (an image array
    or None)."""
    from mpeg4fa.container.mp4.talk import mux_talk, speech_track
    from mpeg4fa.decoder.video import render_video

    fba = fap_stream_bytes(faps)
    speech = speech_track(samples, LIPSYNC_RATE, speech_codec)
    video = None
    if size:
        # frames the stream skipped show the frame before them
        decoded = hold_skipped(fap_sequence(faps), np.arange(len(result.sequence)))
        started = [time.perf_counter()]

        def timed(step: str, done: int, total: int) -> None:
            if done == 1:  # time from the second frame: the first one compiles the kernels
                started[0] = time.perf_counter()
            if progress is not None:
                progress(step, done, total)

        video = render_video(decoded, result.head, size, background, timed,
                             keyframes=result.keyframes)
        seconds = time.perf_counter() - started[0]
        # Frames per second of rendering plus H.264 encoding, wall clock.
        result.report["render_fps"] = (len(decoded) - 1) / seconds if seconds > 0 else 0.0
    data = mux_talk(fba, speech, video)
    path.write_bytes(data)
    result.outputs[str(path)] = len(data)
    info = probe(path)  # the mp4 prober, as `mpeg4fa inspect` prints it
    tracks = {t["type"]: t for t in info["tracks"]}
    duration = max(info["duration"], 1e-3)
    result.report["files"][str(path)] = {
        "bytes": len(data), "frames": tracks["fba"]["samples"], "size": size,
        "speech_kbits": tracks["audio"]["bitrate"] / 1000,
        "fap_kbits": tracks["fba"]["bitrate"] / 1000,
        "video_kbits": tracks["video"]["bitrate"] / 1000 if "video" in tracks else 0.0,
        "overhead_bytes": info["overhead_bytes"],
        "total_kbits": 8 * len(data) / duration / 1000}


def demo_speech() -> tuple[Path, str]:
    """The embedded demo clip (espeak-ng, see ``mpeg4fa/data/demo/SOURCE.md``) and its
    transcript."""
    base = Path(__file__).resolve().parent / "data" / "demo"
    return base / "demo.flac", (base / "demo.txt").read_text().strip()

