"""``mpeg4fa mux --faps X.fap|X.fba --speech S.wav [...] -o OUT.vrt|OUT.asf``: mux a talk.

A ``.fba`` or raw FAP stream is carried as it is (``demux`` gives the same bytes back); it
is transcoded only when ``--fap-codec`` names another codec or ``--quant`` is given, and a
``.fap`` file is coded (both said on stderr)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mpeg4fa.cli._common import drop_other_remedy
from mpeg4fa.errors import Mpeg4faError, naming_file
from mpeg4fa.fap.codecs import decode_any, detect_fap_stream, fap_codecs
from mpeg4fa.speech.track import SPEECH_CODECS

if TYPE_CHECKING:
    from mpeg4fa.container.talk import FapTrack, Talk
    from mpeg4fa.fap.sequence import FapSequence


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
    p.add_argument("--fap-codec", choices=list(fap_codecs()), default=None,
                   help="code the FAPs with this codec; default: a .fba or raw FAP stream "
                        "is carried as it is (demux gives its bytes back), a .fap file is "
                        "coded as arith")
    p.add_argument("--quant", type=int, default=None,
                   help="fap_quant to code with (arith, dct); a stream is then transcoded")
    p.add_argument("--drop-other", action="store_true",
                   help="raw: drop FAPs the raw stream cannot carry instead of failing")
    p.add_argument("--head", help="head model (.ply/.obj/.glb with its .json); default: "
                                  "the embedded default head")
    p.add_argument("--title", default="")
    p.add_argument("-o", "--output", required=True, help="OUT.vrt or OUT.asf")
    p.set_defaults(func=run)


def fap_input_track(args: argparse.Namespace) -> FapTrack:
    """The FAP track of ``--faps``: a stream as it is, unless the input is a ``.fap`` file
    or ``--fap-codec``/``--quant`` ask for other coding (then said on stderr)."""
    from mpeg4fa.container.payloads import fap_track, stream_track

    data = Path(args.faps).read_bytes()
    with naming_file(args.faps):
        kind = detect_fap_stream(data)
        if kind != "fap" and args.quant is None and args.fap_codec in (None, kind):
            return stream_track(data, args.faps)
        codec = args.fap_codec or "arith"
        seq: FapSequence = decode_any(data, name=args.faps)
        if args.quant is not None and not 0 <= args.quant <= 31:
            raise MuxError(f"--quant {args.quant} outside 0..31")
        with drop_other_remedy():
            track = fap_track(seq, codec, args.drop_other, args.quant)
    what = "coding the .fap file" if kind == "fap" else f"transcoding the {kind} stream"
    quant = "" if args.quant is None else f" at fap_quant {args.quant}"
    print(f"mpeg4fa mux: {args.faps}: {what} as {codec}{quant}", file=sys.stderr)
    return track


def build_talk(args: argparse.Namespace) -> Talk:
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.payloads import head_assets
    from mpeg4fa.container.talk import Talk
    from mpeg4fa.fdp.head_model import load_head
    from mpeg4fa.speech.codecs import encode_speech_file

    speech = None  # first: its option errors come before the FAP track's coding note
    if args.speech:
        speech = encode_speech_file(args.speech, args.speech_codec,
                                    bitrate=args.speech_bitrate, silence=not args.no_silence)
    track = fap_input_track(args)
    head = load_head(args.head) if args.head else default_head()
    return Talk(speech, track, head_assets(head), args.title or Path(args.faps).stem)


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
