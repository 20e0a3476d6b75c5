"""``mpeg4fa demo [-o DIR]``: the main job on the embedded defaults.

The shipped speech clip and its transcript, the default portrait (Grace Hopper) → ``DIR/
demo.vrt``, ``DIR/demo.asf`` and ``DIR/demo.mp4``, with a report against the paper.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mpeg4fa.cli.talk import add_talk_options, run_talk

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.pipeline import demo_speech

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    speech, text = demo_speech()
    run_talk(speech, [out / "demo.vrt", out / "demo.asf", out / "demo.mp4"], args,
             text=None if args.no_text else text)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", description=__doc__)
    p.add_argument("-o", "--output", default="demo-out", help="output directory")
    p.add_argument("--no-text", action="store_true",
                   help="lip sync from the audio alone (no transcript)")
    add_talk_options(p)
    p.set_defaults(func=run)
