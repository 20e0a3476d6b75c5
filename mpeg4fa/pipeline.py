"""The main job: speech in, talking head out (paper Fig. 1 end to end).

speech audio → lip sync (FAP 1 visemes, jaw/lip FAPs, FAP 2 emotion) → FAP stream
(raw, arithmetic or DCT) → individualised 2½-D head → VRT stream and/or ASF file with the
speech (G.723.1 or Opus) → for ``.mp4`` the reference decoder's frames with the speech.

The MP4 shows what a receiver of the VRT/ASF stream shows: it is rendered from the *decoded*
FAP stream and carries the *decoded* speech.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mpeg4fa.animation.idle_motion import add_idle_motion
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.container.asf.mux import mux_asf
from mpeg4fa.container.payloads import fap_sequence, fap_track, head_assets
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.packets import FileHeader
from mpeg4fa.container.vrt.writer import header_packets, mux_vrt
from mpeg4fa.errors import Mpeg4faError
from mpeg4fa.fap.codecs import DEFAULT_CODEC, fap_codecs
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel, load_head
from mpeg4fa.probe import probe
from mpeg4fa.speech.audio import load_audio
from mpeg4fa.speech.coarticulation import EmotionSpan
from mpeg4fa.speech.codecs import SPEECH_CODECS, decode_speech, encode_speech
from mpeg4fa.speech.lipsync import check_fps, lipsync

#: Bit rate and header size of the paper's system (Section 5), for the report.
PAPER_KBITS = 14.0
PAPER_HEADER_KB = 120.0
OUTPUT_SUFFIXES = (".vrt", ".asf", ".mp4")
LIPSYNC_RATE = 16000


class TalkError(Mpeg4faError, ValueError):
    """The talk pipeline was asked for something it cannot do."""


@dataclass
class TalkResult:
    """What :func:`talk` made: the FAP sequence, the container record, the files written
    and a JSON-ready report (durations in s, rates in kbit/s, sizes in bytes)."""

    sequence: FapSequence
    container: Talk
    head: HeadModel
    outputs: dict[str, int] = field(default_factory=dict)
    report: dict = field(default_factory=dict)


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
    return load_head(head) if head is not None else default_head()


def _emotion_spans(emotion: str | EmotionSpan | Sequence[str | EmotionSpan] | None
                   ) -> list[EmotionSpan]:
    if emotion is None:
        return []
    items = [emotion] if isinstance(emotion, (str, EmotionSpan)) else list(emotion)
    return [EmotionSpan.parse(e) if isinstance(e, str) else e for e in items]


def talk(speech: str | Path, outputs: Sequence[str | Path], *, text: str | None = None,
         head: str | Path | HeadModel | None = None, portrait: str | Path | None = None,
         points: str | Path | None = None,
         emotion: str | EmotionSpan | Sequence[str | EmotionSpan] | None = None,
         background: str | Path | None = None, mode: str = DEFAULT_CODEC,
         speech_codec: str = "g723_1", fps: float = 30.0, size: int = 256,
         faps: str = "paper",
         progress: Callable[[str, int, int], None] | None = None) -> TalkResult:
    """Run the whole pipeline on the audio file ``speech`` and write every path in
    ``outputs`` (``.vrt``, ``.asf`` and/or ``.mp4``, chosen by suffix).

    ``text`` is the transcript (sharper lip sync by forced alignment); ``emotion`` e.g.
    ``"joy:30"``; ``background`` (MP4) an image file or a colour (``"white"``,
    ``"#rrggbb"``, ``"r,g,b"``); ``mode`` the FAP coding (``arith``, ``dct`` or ``raw``);
    ``size`` the MP4 frame size in px; ``faps`` ``"paper"`` sends the paper's nine
    high-level FAPs (viseme, expression, eyelids with blinks, head rotation with a slow sway;
    the decoder derives the lips from the visemes), ``"all"`` also the lip sync's low-level
    jaw and lip FAPs.
    ``progress(step, done, total)`` is called while rendering.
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
    if mode == "raw" and faps == "all":
        raise TalkError("mode 'raw' carries only FAPs 1, 2, 19-22 and 48-50, not the lip FAPs "
                        "that faps 'all' adds: use faps 'paper', or mode 'arith' or 'dct'")
    if speech_codec not in SPEECH_CODECS:
        raise TalkError(f"speech codec must be one of {', '.join(SPEECH_CODECS)}, not "
                        f"{speech_codec!r}")
    # Every argument is checked before the (seconds-long) lip sync starts.
    check_fps(fps)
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
    seq = lipsync(samples, text, fps=fps, emotion=spans)
    if faps == "paper":
        seq = paper_faps(seq)
    report["lipsync_seconds"] = time.perf_counter() - t0
    track = encode_speech(samples, LIPSYNC_RATE, speech_codec)
    container = Talk(track, fap_track(seq, mode), head_assets(head_model),
                     Path(speech).stem)
    duration = max(container.duration_ms, 1) / 1000
    head_packets = header_packets(container)
    header = len(FileHeader(len(head_packets)).render()) + sum(
        len(p.render()) for p in head_packets)
    report.update({
        "duration": duration, "frames": len(seq), "frame_rate": fps, "fap_mode": mode,
        "speech_codec": speech_codec,
        "speech_kbits": 8 * track.payload_bytes / duration / 1000,
        # FAP units as coded; the containers carry them without their plane start codes
        # where the format signals packet boundaries (see the per-file figures).
        "fap_kbits": 8 * container.faps.payload_bytes / duration / 1000,
        "header_bytes": header,
        "paper": {"total_kbits": PAPER_KBITS, "header_kb": PAPER_HEADER_KB},
        "files": {},
    })
    result = TalkResult(seq, container, head_model, report=report)
    for p in paths:
        if p.suffix.lower() == ".mp4":
            _write_mp4(result, p, bg, size, progress)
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


def _write_mp4(result: TalkResult, path: Path, background, size: int,
               progress: Callable[[str, int, int], None] | None) -> None:
    from mpeg4fa.decoder.renderer import FaceRenderer
    from mpeg4fa.decoder.video import Mp4Writer

    decoded = fap_sequence(result.container.faps)
    speech = result.container.speech
    audio = (decode_speech(speech), speech.sample_rate) if speech is not None else None
    renderer = FaceRenderer(result.head, size, background=background)
    t0 = time.perf_counter()
    with Mp4Writer(path, size, size, decoded.frame_rate, audio) as sink:
        for i, picture in enumerate(renderer.frames(decoded)):
            if i == 1:  # time from the second frame: the first one compiles the kernels
                t0 = time.perf_counter()
            sink.write(picture)
            if progress is not None:
                progress("render", i + 1, len(decoded))
    seconds = time.perf_counter() - t0
    result.outputs[str(path)] = path.stat().st_size
    # Frames per second of rendering plus H.264 encoding, wall clock.
    result.report["render_fps"] = (len(decoded) - 1) / seconds if seconds > 0 else 0.0
    result.report["files"][str(path)] = {"bytes": path.stat().st_size, "frames": len(decoded),
                                         "size": size}


def demo_speech() -> tuple[Path, str]:
    """The embedded demo clip (espeak-ng, see ``mpeg4fa/data/demo/SOURCE.md``) and its
    transcript."""
    base = Path(__file__).resolve().parent / "data" / "demo"
    return base / "demo.flac", (base / "demo.txt").read_text().strip()

