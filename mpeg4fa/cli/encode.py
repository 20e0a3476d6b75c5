"""``mpeg4fa encode IN -o OUT [--mode arith|raw|dct] [--quant Q] [--intra N] [--epf PARAMS.epf]
[--max-error STEPS | --max-rms FAPU] [--clamp]``.

The input may be any FAP stream (format detected from its bytes, usually an ASCII .fap);
the output is an FBA face bitstream (``arith``, predictive arithmetic coding) or the raw
FAP stream, or an FBA stream in the DCT mode (``dct``, the mpeg4fa DCT profile,
docs/formats/fap-dct.md; 16-frame look-ahead; ``--max-rms``: the RMS error of its
low-level FAPs within a budget). ``--epf`` drives the encoder by an encoder
parameter file exactly as the reference encoder does (the input must then be the FAP file
the EPF refers to).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mpeg4fa.cli._common import add_rate_control_options, drop_other_remedy
from mpeg4fa.errors import UsageError, naming_file
from mpeg4fa.fap.codecs import ARITH, DCT, DEFAULT_CODEC, RAW, decode_any, fap_codecs
from mpeg4fa.fap.sequence import VE_CODABLE_MAX, ClampReport, FapSequence
from mpeg4fa.fap.tables import MAX_BLEND

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("encode")
    p.add_argument("input", help="input FAP data (.fap, .fba, raw stream)")
    p.add_argument("-o", "--output", required=True, help="output file")
    p.add_argument("--mode", choices=list(fap_codecs()), default=DEFAULT_CODEC,
                   help="arith: FBA predictive arithmetic coding (default); raw: raw FAP stream;"
                        " dct: FBA DCT mode (mpeg4fa DCT profile)")
    p.add_argument("--quant", type=int, default=None,
                   help="fap_quant 0..31 (default 2; dct: 5, with --max-rms the largest tried)")
    p.add_argument("--intra", type=int, default=None,
                   help="intra frame every N frames (0: first only; default 25; dct: every "
                        "--intra-seconds)")
    p.add_argument("--minmax", choices=["always", "auto", "needed"], default="always",
                   help="send the min/max tables in every intra frame (default), only when "
                        "the decoder's ranges do not hold the data (auto), or table by table "
                        "(needed)")
    p.add_argument("--frame-rate", type=float, default=None, help="fps written in the stream")
    p.add_argument("--time-codes", action="store_true", help="time codes in intra frames")
    p.add_argument("--time-code-start", type=_clock, default=None, metavar="[H:]M:S",
                   help="clock time of the first frame for --time-codes (default 0:00)")
    p.add_argument("--no-start-codes", action="store_true",
                   help="no plane start code before intra frames")
    p.add_argument("--p-start-codes", action="store_true",
                   help="a plane start code before every P frame as well")
    p.add_argument("--mask-type", type=_mask_types, default=None, metavar="T[,T...]",
                   help="fap_mask_type (1 or 2) of partly coded groups; one value, "
                        "or 10 comma-separated values, one per group (default 1)")
    add_rate_control_options(p, None)
    p.add_argument("--max-rms", type=float, default=None, metavar="FAPU",
                   help="dct: rate control, the RMS error of the low-level FAPs within FAPU "
                        "(default: the encoder's fixed λ)")
    p.add_argument("--epf", help="encoder parameter file (reference-encoder behaviour)")
    p.add_argument("--drop-other", action="store_true",
                   help="raw mode: drop FAPs the raw stream cannot carry instead of failing")
    p.add_argument("--clamp", action="store_true",
                   help="clamp values beyond what the stream can carry (low-level FAPs to "
                        "±1860·QP, blend/intensities to 0..75, raw: 0..63) and report them, "
                        "instead of failing")
    p.set_defaults(func=run)


def _clock(text: str) -> float:
    """``[H:]M:S`` or plain seconds → seconds."""
    try:
        parts = [float(x) for x in text.split(":")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a time: {text!r}") from None
    if len(parts) > 3 or any(x < 0 for x in parts):
        raise argparse.ArgumentTypeError(f"not a time: {text!r}")
    seconds = 0.0
    for x in parts:
        seconds = 60 * seconds + x
    return seconds


def _mask_types(text: str) -> int | tuple[int, ...]:
    try:
        types = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not mask types: {text!r}") from None
    return types[0] if len(types) == 1 else types


def _options(kind: type, args: argparse.Namespace, **extra):
    """``kind`` (FbaEncoderOptions or a subclass) from the command line; unset options keep
    the class's defaults."""
    chosen = {"quant": args.quant, "intra_period": args.intra,
              "time_code_start": args.time_code_start, "explicit_mask_type": args.mask_type}
    # a bad value is a ParameterError (an Mpeg4faError): one line from main()
    return kind(frame_rate=args.frame_rate, time_codes=args.time_codes,
                start_codes=not args.no_start_codes, p_start_codes=args.p_start_codes,
                **extra, **{k: v for k, v in chosen.items() if v is not None})


def run(args: argparse.Namespace) -> int:
    with naming_file(args.input):
        data, seq = _encode(args, decode_any(Path(args.input).read_bytes(), name=args.input))
    Path(args.output).write_bytes(data)
    duration = seq.duration
    rate = 8 * len(data) / duration / 1000 if duration else 0.0
    print(f"{args.output}: {len(seq)} frames, {len(data)} bytes, {rate:.3f} kbit/s")
    return 0


def _clamp(args: argparse.Namespace, seq: FapSequence, scaled_max: int) -> FapSequence:
    """``seq`` clamped (``--clamp``), the report on stderr."""
    if not args.clamp:
        return seq
    seq, report = seq.clamped(scaled_max=scaled_max)
    _report(args, report)
    return seq


def _report(args: argparse.Namespace, report: ClampReport) -> None:
    if args.clamp:
        print(f"mpeg4fa encode: {args.input}: {report.summary()}", file=sys.stderr)


def _encode(args: argparse.Namespace, seq: FapSequence) -> tuple[bytes, FapSequence]:
    from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
    from mpeg4fa.fap.fba.epf import encode_with_epf, read_epf
    from mpeg4fa.fap.raw import encode_raw

    if args.frame_rate is not None and not args.frame_rate > 0:
        raise UsageError(f"--frame-rate {args.frame_rate:g}: must be positive")
    fba_only = {"--time-code-start": args.time_code_start is not None,
                "--p-start-codes": args.p_start_codes, "--mask-type": args.mask_type is not None}
    used = [name for name, given in fba_only.items() if given]
    if used and (args.epf or args.mode == RAW):
        raise UsageError(f"{', '.join(used)} needs --mode arith or dct, without --epf")
    if args.max_rms is not None and (args.mode != DCT or args.epf):
        raise UsageError(f"--max-rms needs --mode {DCT}, without --epf")
    if args.epf:
        if args.mode != ARITH:
            raise UsageError(f"--epf needs --mode {ARITH}")
        data = encode_with_epf(read_epf(args.epf), _clamp(args, seq, VE_CODABLE_MAX))
    elif args.max_error is not None:
        from mpeg4fa.fap.fba.rate_control import encode_rate_controlled, rate_options

        if args.mode != ARITH:
            raise UsageError(f"--max-error needs --mode {ARITH}")
        control = rate_options(args.max_error, args.intra_seconds,
                               frame_rate=args.frame_rate, time_codes=args.time_codes,
                               start_codes=not args.no_start_codes)
        data = encode_rate_controlled(_clamp(args, seq, VE_CODABLE_MAX), control).data
    elif args.mode == RAW:
        with drop_other_remedy():
            data = encode_raw(_clamp(args, seq, MAX_BLEND), drop_other=args.drop_other)
    elif args.mode == DCT:
        from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba

        # --intra N (frames) replaces the default of an intra segment every --intra-seconds
        seconds = None if args.intra is not None else args.intra_seconds
        data = encode_dct_fba(_clamp(args, seq, VE_CODABLE_MAX),
                              _options(DctEncoderOptions, args, max_rms=args.max_rms,
                                       intra_seconds=seconds))
    else:
        options = _options(FbaEncoderOptions, args, minmax=args.minmax, clamp=args.clamp)
        result = FbaEncoder(options).encode(seq)
        _report(args, result.clamped)
        raised = [(f, q) for f, q in zip(result.intra_frames, result.quants, strict=True)
                  if q != options.quant]
        if raised:
            where = ", ".join(f"frame {f}: {q}" for f, q in raised[:5])
            more = f", ... ({len(raised) - 5} more)" if len(raised) > 5 else ""
            print(f"mpeg4fa encode: {args.input}: fap_quant raised from {options.quant} in "
                  f"{len(raised)} intra period(s) whose values it cannot code ({where}{more})",
                  file=sys.stderr)
        data = result.data
    return data, seq
