"""``mpeg4fa lipsync SPEECH [--text T | --text-file F] [--fps 30] [--emotion joy:30]
-o OUT.fap|OUT.fba``: speech-driven FAP stream (visemes, jaw/lips, optional emotion)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mpeg4fa.cli._common import add_emotion_option, emotion_spans, read_transcript, writable
from mpeg4fa.errors import UsageError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "lipsync",
        description="Recognise (or, with a transcript, force-align) the phones of SPEECH with "
                    "pocketsphinx, map them to the MPEG-4 visemes and write a coarticulated "
                    "FAP 1 track with jaw/lip FAPs (and FAP 2 emotion). At --fps 100 frame i "
                    "covers [i*10 ms, (i+1)*10 ms).")
    p.add_argument("speech", type=Path, help="audio file (any format PyAV reads)")
    text = p.add_mutually_exclusive_group()
    text.add_argument("--text", help="transcript of the speech (forced alignment)")
    text.add_argument("--text-file", type=Path, help="file holding the transcript")
    p.add_argument("--fps", type=float, default=30.0, help="output frame rate (default 30)")
    add_emotion_option(p)
    p.add_argument("--language", default="en",
                   help="language of the transcript: en, de, fr, es (default en; read by "
                        "espeak-ng, docs/lipsync-languages.md)")
    p.add_argument("--keyframes", type=Path, metavar="KEYS.json",
                   help="viseme key frames (mpeg4fa capture keyframes) for the jaw and lip "
                        "FAPs instead of the built-in ones")
    p.add_argument("--phones", action="store_true",
                   help="also print the timed phones and visemes as JSON")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="output .fap (ASCII FAP file) or .fba (FBA bitstream)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.speech.lipsync import check_fps, lipsync

    suffix = args.output.suffix.lower()
    if suffix not in (".fap", ".fba"):
        raise UsageError(f"output {args.output}: extension must be .fap or .fba")
    writable(args.output)
    check_fps(args.fps, "--fps")
    spans = emotion_spans(args)
    text = args.text
    if args.text_file is not None:
        text = read_transcript(args.text_file)
    keys = None
    if args.keyframes is not None:
        from mpeg4fa.fap.keyframe_file import read_keyframes
        keys = read_keyframes(args.keyframes)
    seq = lipsync(args.speech, text, fps=args.fps, emotion=spans, language=args.language,
                  keyframes=keys)
    seq.name = args.speech.stem
    if suffix == ".fap":
        from mpeg4fa.fap.fapfile import write_fap
        write_fap(seq, args.output)
    else:
        from mpeg4fa.fap.fba.encoder import encode_fba
        args.output.write_bytes(encode_fba(seq))
    # With --phones stdout holds the JSON; the summary then goes to stderr.
    print(f"{args.output}: {len(seq)} frames at {seq.frame_rate:g} fps, "
          f"{len(seq.faps_used())} FAPs, {args.output.stat().st_size} bytes",
          file=sys.stderr if args.phones else sys.stdout)
    if args.phones:
        def rows(items: list[tuple]) -> list[list]:
            return [[label, round(start, 4), round(end, 4)] for label, start, end in items]
        print(json.dumps({"phones": rows(seq.meta["phones"]),
                          "visemes": rows(seq.meta["visemes"])}))
    return 0
