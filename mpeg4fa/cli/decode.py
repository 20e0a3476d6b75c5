"""``mpeg4fa decode IN -o OUT [--mode fap|arith|raw] [--resync]``.

The input's format is detected from its bytes: an FBA bitstream, a raw FAP stream, an
ASCII .fap, or a VRT/ASF/MP4 container (its FAP or FBA track is decoded). The output's
format is ``--mode`` (default ``fap``, an ASCII FAP file), whatever the file names say.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mpeg4fa.errors import FileFormatError, naming_file
from mpeg4fa.fap.codecs import ARITH, FAP_TEXT, RAW

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("decode")
    p.add_argument("input", help="input stream (.fba, raw FAP stream, .fap) or container "
                                 "(.vrt, .asf, .mp4)")
    p.add_argument("-o", "--output", required=True, help="output file")
    p.add_argument("--mode", choices=[FAP_TEXT, ARITH, RAW], default=FAP_TEXT,
                   help="output format: fap (ASCII, default), arith (FBA) or raw")
    p.add_argument("--resync", action="store_true",
                   help="skip damaged frames to the next plane start code instead of failing")
    p.set_defaults(func=run)


def _stream_bytes(path: Path, data: bytes) -> tuple[bytes, str]:
    """The FAP stream in ``data`` and what it came from: the bytes themselves, or the FAP
    track of a VRT/ASF container."""
    from mpeg4fa.fap.codecs import fap_codecs
    from mpeg4fa.probe import describe, sniff

    kind = sniff(data, str(path))
    if kind == FAP_TEXT or kind in fap_codecs():
        return data, describe(kind)
    if kind in ("vrt", "asf", "mp4"):
        from mpeg4fa.container.files import read_talk
        from mpeg4fa.container.payloads import fap_stream_bytes

        if kind == "mp4":
            from mpeg4fa.container.mp4.talk import read_talk_mp4

            return read_talk_mp4(path).fba_bytes(), "the FBA track of the MP4 file"
        talk = read_talk(path)
        if talk.faps is None or not talk.faps.units:
            raise FileFormatError(f"the {kind.upper()} file carries no FAP track",
                                  path=str(path))
        return fap_stream_bytes(talk.faps), f"the {talk.faps.codec} FAP track of the " \
                                             f"{kind.upper()} file"
    what = "" if kind is None else f"{describe(kind)}: "
    raise FileFormatError(f"{what}not a FAP stream (FBA, raw FAP or ASCII FAP) nor a "
                          "VRT/ASF/MP4 container", path=str(path), offset=0)


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.fap.codecs import decode_any, detect_fap_stream, fap_codec
    from mpeg4fa.fap.fapfile import write_fap
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.encoder import encode_fba
    from mpeg4fa.fap.raw import encode_raw

    path = Path(args.input)
    with naming_file(args.input):
        data, origin = _stream_bytes(path, path.read_bytes())
        kind = detect_fap_stream(data, args.input)
        if kind != FAP_TEXT and fap_codec(kind).carries_all:  # an FBA stream: report losses
            result = decode_fba(data, errors="resync" if args.resync else "strict")
            seq = result.sequence
            for lost in result.lost:
                end = "end of stream" if lost.resume_bit is None else f"bit {lost.resume_bit}"
                print(f"mpeg4fa decode: {args.input}: frames lost from frame {lost.frame} (bit "
                      f"{lost.bit_offset}) to {end}: {lost.reason}", file=sys.stderr)
        else:
            seq = decode_any(data, name=args.input)
    if args.mode == "fap":
        write_fap(seq, args.output)
    elif args.mode == ARITH:
        Path(args.output).write_bytes(encode_fba(seq))
    else:
        Path(args.output).write_bytes(encode_raw(seq))
    print(f"{args.output}: {len(seq)} frames decoded from {origin}")
    return 0
