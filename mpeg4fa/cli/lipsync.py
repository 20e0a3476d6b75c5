"""``mpeg4fa lipsync SPEECH [--text T | --text-file F] [--fps 30] [--emotion joy:30]
-o OUT.fap|OUT.fba``: speech-driven FAP stream (visemes, jaw/lips, optional emotion)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mpeg4fa.errors import Mpeg4faError


class LipsyncArgumentError(Mpeg4faError):
    """A bad command-line argument of ``mpeg4fa lipsync``."""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "lipsync", help="speech (+ optional transcript) → FAP stream (.fap or .fba)",
        description="Recognise (or, with a transcript, force-align) the phones of SPEECH with "
                    "pocketsphinx, map them to the MPEG-4 visemes and write a coarticulated "
                    "FAP 1 track with jaw/lip FAPs (and FAP 2 emotion). At --fps 100 frame i "
                    "covers [i*10 ms, (i+1)*10 ms).")
    p.add_argument("speech", type=Path, help="audio file (any format PyAV reads)")
    text = p.add_mutually_exclusive_group()
    text.add_argument("--text", help="transcript of the speech (forced alignment)")
    text.add_argument("--text-file", type=Path, help="file holding the transcript")
    p.add_argument("--fps", type=float, default=30.0, help="output frame rate (default 30)")
    p.add_argument("--emotion", action="append", default=[], metavar="NAME[:I][@S-E]",
                   help="expression (joy, sadness, anger, fear, disgust, surprise) with "
                        "intensity 0..63, optionally for seconds S to E; repeatable")
    p.add_argument("--language", default="en", help="viseme table language (default en)")
    p.add_argument("--phones", action="store_true",
                   help="also print the timed phones and visemes as JSON")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="output .fap (ASCII FAP file) or .fba (FBA bitstream)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.speech.coarticulation import EmotionSpan
    from mpeg4fa.speech.lipsync import lipsync

    suffix = args.output.suffix.lower()
    if suffix not in (".fap", ".fba"):
        raise LipsyncArgumentError(f"output {args.output}: extension must be .fap or .fba")
    if not args.fps > 0:
        raise LipsyncArgumentError(f"--fps {args.fps}: must be positive")
    try:
        spans = [EmotionSpan.parse(e) for e in args.emotion]
    except ValueError as exc:
        raise LipsyncArgumentError(str(exc)) from None
    text = args.text
    if args.text_file is not None:
        text = args.text_file.read_text(encoding="utf-8")
    seq = lipsync(args.speech, text, fps=args.fps, emotion=spans, language=args.language)
    seq.name = args.speech.stem
    if suffix == ".fap":
        from mpeg4fa.fap.fapfile import write_fap
        write_fap(seq, args.output)
    else:
        from mpeg4fa.fap.fba.encoder import encode_fba
        args.output.write_bytes(encode_fba(seq))
    if args.phones:
        def rows(items: list[tuple]) -> list[list]:
            return [[label, round(start, 4), round(end, 4)] for label, start, end in items]
        print(json.dumps({"phones": rows(seq.meta["phones"]),
                          "visemes": rows(seq.meta["visemes"])}))
    return 0
