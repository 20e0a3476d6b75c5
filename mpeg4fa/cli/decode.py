"""``mpeg4fa decode IN -o OUT [--mode fap|arith|raw] [--resync]``.

The input's format is detected from its bytes (FBA bitstream, raw FAP stream or ASCII
.fap); the output's format is ``--mode`` (default ``fap``, an ASCII FAP file), whatever
the file names say.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: How the summary line names what was decoded (the kinds of ``detect_fap_stream``).
_STREAM_KINDS = {"arith": "an FBA stream (arithmetic coding)", "dct": "an FBA stream (DCT)",
                 "raw": "a raw FAP stream", "fap": "an ASCII .fap file"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("decode", help="decode an FBA/raw FAP stream to a FAP file")
    p.add_argument("input", help="input stream (.fba, raw FAP stream, .fap)")
    p.add_argument("-o", "--output", required=True, help="output file")
    p.add_argument("--mode", choices=["fap", "arith", "raw"], default="fap",
                   help="output format: fap (ASCII, default), arith (FBA) or raw")
    p.add_argument("--resync", action="store_true",
                   help="skip damaged frames to the next plane start code instead of failing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.fap.codecs import decode_any, detect_fap_stream
    from mpeg4fa.fap.fapfile import write_fap
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.encoder import encode_fba
    from mpeg4fa.fap.raw import encode_raw

    data = Path(args.input).read_bytes()
    kind = detect_fap_stream(data)
    if kind in ("arith", "dct"):
        result = decode_fba(data, errors="resync" if args.resync else "strict")
        seq = result.sequence
        for lost in result.lost:
            end = "end of stream" if lost.resume_bit is None else f"bit {lost.resume_bit}"
            print(f"mpeg4fa decode: frames lost from frame {lost.frame} (bit "
                  f"{lost.bit_offset}) to {end}: {lost.reason}", file=sys.stderr)
    else:
        seq = decode_any(data)
    if args.mode == "fap":
        write_fap(seq, args.output)
    elif args.mode == "arith":
        Path(args.output).write_bytes(encode_fba(seq))
    else:
        Path(args.output).write_bytes(encode_raw(seq))
    print(f"{args.output}: {len(seq)} frames decoded from {_STREAM_KINDS.get(kind, kind)}")
    return 0
