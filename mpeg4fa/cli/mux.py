"""``mpeg4fa mux --faps X.fap|X.fba --speech S.wav [...] -o OUT.vrt|OUT.asf``: mux a talk."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mpeg4fa.container.talk import Talk
    from mpeg4fa.fap.sequence import FapSequence

from mpeg4fa.cli._common import drop_other_remedy
from mpeg4fa.errors import Mpeg4faError
from mpeg4fa.fap.codecs import DEFAULT_CODEC, fap_codecs
from mpeg4fa.speech.track import SPEECH_CODECS


class MuxError(Mpeg4faError, ValueError):
    """The mux command line asks for something impossible."""


def register(subparsers: argparse._SubParsersAction) -> None:

    p = subparsers.add_parser("mux", help="mux FAPs, speech and a head into .vrt or .asf",
                              description=__doc__)
    p.add_argument("--faps", required=True, help="FAP input: .fap text, .fba or raw FAP")
    p.add_argument("--speech", help="any audio file PyAV can open")
    p.add_argument("--speech-codec", choices=SPEECH_CODECS, default="g723_1")
    p.add_argument("--speech-bitrate", type=int, help="bit/s (G.723.1: 6300 only)")
    p.add_argument("--no-silence", action="store_true",
                   help="send every speech frame (no SID/dropped frames in pauses)")
    p.add_argument("--fap-codec", choices=list(fap_codecs()), default=DEFAULT_CODEC)
    p.add_argument("--drop-other", action="store_true",
                   help="raw: drop FAPs the raw stream cannot carry instead of failing")
    p.add_argument("--head", help="head model (.ply/.obj/.glb with its .json); default: "
                                  "the embedded default head")
    p.add_argument("--title", default="")
    p.add_argument("-o", "--output", required=True, help="OUT.vrt or OUT.asf")
    p.set_defaults(func=run)


def build_talk(args: argparse.Namespace) -> Talk:
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.payloads import fap_track, head_assets
    from mpeg4fa.container.talk import Talk
    from mpeg4fa.fap.codecs import decode_any
    from mpeg4fa.fdp.head_model import load_head
    from mpeg4fa.speech.codecs import encode_speech_file

    seq: FapSequence = decode_any(Path(args.faps).read_bytes())
    speech = None
    if args.speech:
        speech = encode_speech_file(args.speech, args.speech_codec,
                                    bitrate=args.speech_bitrate, silence=not args.no_silence)
    head = load_head(args.head) if args.head else default_head()
    with drop_other_remedy():
        faps = fap_track(seq, args.fap_codec, args.drop_other)
    return Talk(speech, faps, head_assets(head),
                args.title or Path(args.faps).stem)


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.container.asf.mux import write_asf
    from mpeg4fa.container.vrt.writer import write_vrt

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".vrt", ".asf"):
        raise MuxError(f"output must end in .vrt or .asf, not {out.name!r}")
    talk = build_talk(args)
    size = write_vrt(talk, out) if suffix == ".vrt" else write_asf(talk, out)
    seconds = max(talk.duration_ms, 1) / 1000
    print(f"{out}: {size} bytes, {seconds:.2f} s, {8 * size / seconds / 1000:.2f} kbit/s")
    return 0
