"""``mpeg4fa mux --faps X.fap|X.fba --speech S.wav [...] -o OUT.vrt|OUT.asf|OUT.mp4``: mux a
talk.

A ``.fba`` or raw FAP stream is carried as it is (``demux`` gives the same bytes back); it
is transcoded only when ``--fap-codec`` names another codec or ``--quant`` is given, and a
``.fap`` file is coded (both said on stderr). An MP4 carries the FBA stream as its own
track, the speech coded as Opus or AAC-LC from the audio file, and with ``--video`` the
face rendered as H.264; it carries no head model (docs/formats/mp4.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

__all__ = ["build_mp4", "build_talk", "fap_input_track", "fba_input", "register", "run"]

if TYPE_CHECKING:
    from mpeg4fa.container.talk import FapTrack, Talk
    from mpeg4fa.fap.sequence import FapSequence

from mpeg4fa.cli._common import add_rate_control_options, drop_other_remedy
from mpeg4fa.container.mp4.talk import MP4_SPEECH_CODECS
from mpeg4fa.errors import MuxError, naming_file
from mpeg4fa.fap.codecs import (
    ARITH,
    DEFAULT_CODEC,
    FAP_TEXT,
    decode_any,
    detect_fap_stream,
    fap_codec,
    fap_codecs,
)
from mpeg4fa.speech.track import SPEECH_CODECS


def register(subparsers: argparse._SubParsersAction) -> None:

    p = subparsers.add_parser("mux", description=__doc__)
    p.add_argument("--faps", required=True, help="FAP input: .fap text, .fba or raw FAP")
    p.add_argument("--speech", help="any audio file PyAV can open")
    p.add_argument("--speech-codec",
                   choices=list(dict.fromkeys((*SPEECH_CODECS, *MP4_SPEECH_CODECS))),
                   help="default g723_1 (.vrt/.asf), opus (.mp4; aac also possible)")
    p.add_argument("--speech-bitrate", type=int, help="bit/s (G.723.1: 6300 only)")
    p.add_argument("--no-silence", action="store_true",
                   help="send every speech frame (no SID/dropped frames in pauses)")
    p.add_argument("--fap-codec", choices=list(fap_codecs()), default=None,
                   help="code the FAPs with this codec; default: a .fba or raw FAP stream "
                        "is carried as it is (demux gives its bytes back), a .fap file is "
                        "coded as arith")
    p.add_argument("--quant", type=int, default=None,
                   help="fap_quant to code with (arith, dct); a stream is then transcoded")
    add_rate_control_options(p, None)
    p.add_argument("--drop-other", action="store_true",
                   help="raw: drop FAPs the raw stream cannot carry instead of failing")
    p.add_argument("--head", help="head model (.ply/.obj/.glb with its .json); default: "
                                  "the embedded default head")
    p.add_argument("--title", default="")
    p.add_argument("--video", action="store_true",
                   help=".mp4: also the face rendered as H.264 (on --head)")
    p.add_argument("--size", type=int, default=256, help="--video frame size in px")
    p.add_argument("-o", "--output", required=True, help="OUT.vrt, OUT.asf or OUT.mp4")
    p.set_defaults(func=run)


def _speech_codec(args: argparse.Namespace, allowed: tuple[str, ...], where: str) -> str:
    """``--speech-codec``, or the first of ``allowed`` (the container's default)."""
    codec = args.speech_codec or allowed[0]
    if codec not in allowed:
        raise MuxError(f"{where} carries speech as {' or '.join(allowed)}, not {codec!r}")
    return codec


def fap_input_track(args: argparse.Namespace) -> FapTrack:
    """The FAP track of ``--faps``: a stream as it is, unless the input is a ``.fap`` file
    or ``--fap-codec``/``--quant`` ask for other coding (then said on stderr)."""
    from mpeg4fa.container.payloads import fap_track, stream_track
    from mpeg4fa.fap.fba.rate_control import rate_options

    data = Path(args.faps).read_bytes()
    with naming_file(args.faps):
        kind = detect_fap_stream(data)
        if (kind != FAP_TEXT and args.quant is None and args.max_error is None
                and args.fap_codec in (None, kind)):
            return stream_track(data, args.faps)
        codec = args.fap_codec or DEFAULT_CODEC
        seq: FapSequence = decode_any(data, name=args.faps)
        if args.quant is not None and not 0 <= args.quant <= 31:
            raise MuxError(f"--quant {args.quant} outside 0..31")
        control = None
        if args.max_error is not None:
            if codec != ARITH:
                raise MuxError(f"--max-error needs --fap-codec {ARITH}")
            control = rate_options(args.max_error, args.intra_seconds)
        with drop_other_remedy():
            track = fap_track(seq, codec, args.drop_other, args.quant, control)
    what = "coding the .fap file" if kind == FAP_TEXT else f"transcoding the {kind} stream"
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
        codec = _speech_codec(args, SPEECH_CODECS, ".vrt/.asf")
        speech = encode_speech_file(args.speech, codec,
                                    bitrate=args.speech_bitrate, silence=not args.no_silence)
    track = fap_input_track(args)
    head = load_head(args.head) if args.head else default_head()
    return Talk(speech, track, head_assets(head), args.title or Path(args.faps).stem)


def fba_input(args: argparse.Namespace) -> bytes:
    """The FBA stream to carry in an MP4: ``--faps`` as :func:`fap_input_track` has it (a
    ``.fba`` byte for byte), as a stream."""
    from mpeg4fa.container.payloads import fap_stream_bytes

    track = fap_input_track(args)
    if not fap_codec(track.codec).carries_all:
        fba = " or ".join(c.name for c in fap_codecs().values() if c.carries_all)
        raise MuxError(f"an MP4 carries an FBA stream, not a {track.codec} FAP stream: "
                       f"--fap-codec {fba}")
    return fap_stream_bytes(track)


def build_mp4(args: argparse.Namespace) -> tuple[bytes, float]:
    """The MP4 file's bytes and its duration in seconds."""
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.mp4.talk import mux_talk, speech_track
    from mpeg4fa.decoder.video import render_video
    from mpeg4fa.fdp.head_model import load_head
    from mpeg4fa.speech.audio import load_audio

    # the speech options first: their errors come before the FAP track's coding note
    codec = _speech_codec(args, tuple(MP4_SPEECH_CODECS), ".mp4") if args.speech else None
    fba = fba_input(args)
    speech = None
    if codec is not None:
        speech = speech_track(load_audio(args.speech, 16000), 16000, codec,
                              args.speech_bitrate)
    seq = decode_any(fba)
    video = None
    if args.video:
        from mpeg4fa.render.composite import check_frame_size

        check_frame_size(args.size)
        head = load_head(args.head) if args.head else default_head()
        video = render_video(seq, head, args.size)
    data = mux_talk(fba, speech, video)
    tracks = [t for t in (speech, *(video or [])) if t is not None]
    return data, max([seq.duration, *(t.seconds for t in tracks)])


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.container.asf.mux import write_asf
    from mpeg4fa.container.vrt.writer import write_vrt

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".vrt", ".asf", ".mp4"):
        raise MuxError(f"output must end in .vrt, .asf or .mp4, not {out.name!r}")
    if suffix == ".mp4":
        data, seconds = build_mp4(args)
        out.write_bytes(data)
        size = len(data)
        print(f"{out}: {size} bytes, {seconds:.2f} s, {8 * size / seconds / 1000:.2f} kbit/s")
        return 0
    if args.video:
        raise MuxError("--video is for .mp4 output")
    talk = build_talk(args)
    size = write_vrt(talk, out) if suffix == ".vrt" else write_asf(talk, out)
    seconds = max(talk.duration_ms, 1) / 1000
    print(f"{out}: {size} bytes, {seconds:.2f} s, {8 * size / seconds / 1000:.2f} kbit/s")
    return 0
