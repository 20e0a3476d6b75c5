"""``mpeg4fa talk SPEECH [...] -o OUT.vrt|OUT.asf|OUT.mp4``: speech in, talking head out."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from mpeg4fa.cli._common import (
    add_emotion_option,
    add_rate_control_options,
    emotion_spans,
    progress_updates,
    read_transcript,
    writable,
)
from mpeg4fa.errors import UsageError
from mpeg4fa.fap.codecs import DEFAULT_CODEC, fap_codec, fap_codecs
from mpeg4fa.speech.track import SPEECH_CODECS

__all__ = ["add_talk_options", "print_report", "register", "run", "run_talk"]

if TYPE_CHECKING:
    from mpeg4fa.pipeline import TalkResult


def add_talk_options(p: argparse.ArgumentParser) -> None:
    """The options `talk` and `demo` share."""
    add_emotion_option(p)
    p.add_argument("--background", metavar="IMG|COLOUR",
                   help="MP4 background: an image file or a colour (name, #rrggbb, r,g,b)")
    p.add_argument("--mode", choices=list(fap_codecs()), default=DEFAULT_CODEC,
                   help="FAP coding in the stream (default arith)")
    add_rate_control_options(p, 1.0)
    p.add_argument("--plain", action="store_true",
                   help="arith: the plain encoder (fap_quant 2, intra every 25 frames)")
    p.add_argument("--speech-codec", choices=SPEECH_CODECS, default="g723_1")
    p.add_argument("--fps", type=float, default=30.0, help="FAP frame rate (default 30)")
    p.add_argument("--size", type=int, default=256, help="MP4 frame size in px (default 256)")
    p.add_argument("--faps", choices=["paper", "all"], default="paper",
                   help="paper: the nine high-level FAPs (default); all: also lip FAPs")
    p.add_argument("--no-video", dest="video", action="store_false",
                   help=".mp4: only the FBA track and the speech (no rendered H.264)")
    p.add_argument("--mp4-speech", choices=["opus", "aac"], default="opus",
                   help="speech codec of the .mp4 (default opus)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--keyframes", metavar="KEYS.json",
                   help="viseme/expression key frames (mpeg4fa capture keyframes) instead of "
                        "the built-in ones")


def run_talk(speech: str | Path, outputs: list[Path], args: argparse.Namespace,
             **kwargs) -> TalkResult:
    """Run :func:`mpeg4fa.pipeline.talk` with a progress bar and print its report."""
    from mpeg4fa.pipeline import talk
    from mpeg4fa.speech.lipsync import check_fps

    for out in outputs:
        writable(out)
    check_fps(args.fps, "--fps")
    if fap_codec(args.mode).carries_all:  # an FBA stream: its 8-bit frame rate
        from mpeg4fa.fap.fba.encoder import check_frame_rate

        check_frame_rate(args.fps, "--fps")
    spans = emotion_spans(args)
    with progress_updates(args.quiet or args.json, "lip sync, coding, muxing") as progress:
        result = talk(speech, outputs, emotion=spans, background=args.background,
                      mode=args.mode, speech_codec=args.speech_codec, fps=args.fps,
                      size=args.size, faps=args.faps, video=args.video,
                      mp4_speech=args.mp4_speech, progress=progress,
                      max_error=None if args.plain else args.max_error,
                      intra_seconds=args.intra_seconds, keyframes=args.keyframes, **kwargs)
    print_report(result.report, args.json)
    return result


def print_report(report: dict, as_json: bool) -> None:
    """The talk report: duration, bit rate per stream against the paper, header, speed."""
    from rich.console import Console
    from rich.table import Table

    if as_json:
        print(json.dumps(report, indent=2))
        return
    paper = report["paper"]
    table = Table(title=f"talk: {report['speech']} ({report['duration']:.2f} s, "
                        f"{report['frames']} frames at {report['frame_rate']:g} fps)")
    for col in ("what", "value", "paper"):
        table.add_column(col)
    total = report["speech_kbits"] + report["fap_kbits"]
    table.add_row(f"speech ({report['speech_codec']})", f"{report['speech_kbits']:.2f} kbit/s",
                  "")
    table.add_row(f"FAPs ({report['fap_mode']})", f"{report['fap_kbits']:.3f} kbit/s", "")
    table.add_row("speech + FAPs", f"{total:.2f} kbit/s", f"{paper['total_kbits']:g} kbit/s")
    table.add_row("VRT header (head model, previews of texture and alpha)",
                  f"{report['header_bytes'] / 1000:.1f} KB", f"{paper['header_kb']:g} KB")
    table.add_row("head in all (the full images follow among the media)",
                  f"{report['head_bytes'] / 1000:.1f} KB", "")
    for path, info in report["files"].items():
        if "media_kbits" in info:
            # a VRT 3 file sends the head's full images after its header, among the media
            rest = "framing and the head's full images" if path.lower().endswith(".vrt") \
                else "framing"
            table.add_row(path, f"{info['bytes']} B: speech {info['speech_kbits']:.2f} + FAPs "
                                f"{info['fap_kbits']:.2f} + {rest} = {info['media_kbits']:.2f} "
                                f"kbit/s, header {info['header_bytes'] / 1000:.1f} KB", "")
        else:
            video = (f", video {info['video_kbits']:.1f} kbit/s {info['size']}×{info['size']}"
                     if info["size"] else "")
            table.add_row(path, f"{info['bytes']} B: speech {info['speech_kbits']:.2f} + FBA "
                                f"{info['fap_kbits']:.2f} kbit/s ({info['frames']} samples)"
                                f"{video}, {info['total_kbits']:.2f} kbit/s in all", "")
    table.add_row("lip sync time", f"{report['lipsync_seconds']:.2f} s", "")
    if "render_fps" in report:
        table.add_row("render + H.264 speed", f"{report['render_fps']:.0f} frames/s",
                      "20 fps (software)")
    Console().print(table)


def run(args: argparse.Namespace) -> int:
    if args.text is not None and args.text_file:
        raise UsageError("give either --text or --text-file, not both")
    text = read_transcript(args.text_file) if args.text_file else args.text
    run_talk(args.speech, [Path(o) for o in args.output], args, text=text, head=args.head,
             portrait=args.portrait, points=args.points, language=args.language)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("talk", description=__doc__)
    p.add_argument("speech", help="any audio file PyAV can open")
    p.add_argument("--text", help="transcript (forced alignment: sharper lip sync)")
    p.add_argument("--text-file", help="transcript from a file")
    p.add_argument("--language", default="en",
                   help="language of the transcript: en, de, fr, es, zh/cmn (characters or pinyin "
                        "with tone digits) (default en)")
    p.add_argument("--portrait", help="front photo to individualise the head from")
    p.add_argument("--points", help="the photo's feature points (JSON)")
    p.add_argument("--head", help="a saved head model instead of the default")
    p.add_argument("-o", "--output", action="append", required=True,
                   help="OUT.vrt, OUT.asf or OUT.mp4 (repeatable)")
    add_talk_options(p)
    p.set_defaults(func=run)
