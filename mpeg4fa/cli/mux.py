"""``mpeg4fa mux --faps X.fap|X.fba --speech S.wav [...] -o OUT.vrt|OUT.asf|OUT.mp4``: mux a
talk.

An MP4 carries the FBA stream as its own track (a given ``.fba`` byte for byte), the speech
coded as Opus or AAC-LC from the audio file, and with ``--video`` the face rendered as
H.264; it carries no head model (docs/formats/mp4.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpeg4fa.animation.individualise import default_head
from mpeg4fa.cli._common import drop_other_remedy
from mpeg4fa.container.asf.mux import write_asf
from mpeg4fa.container.mp4.talk import MP4_SPEECH_CODECS
from mpeg4fa.container.payloads import (
    PACKETISED_FAP_CODECS,
    fap_stream_bytes,
    fap_track,
    head_assets,
)
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.writer import write_vrt
from mpeg4fa.errors import Mpeg4faError
from mpeg4fa.fap.codecs import decode_any, detect_fap_stream
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import load_head
from mpeg4fa.speech.codecs import encode_speech_file
from mpeg4fa.speech.track import SPEECH_CODECS


class MuxError(Mpeg4faError, ValueError):
    """The mux command line asks for something impossible."""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("mux", help="mux FAPs, speech and a head into .vrt, .asf or .mp4",
                              description=__doc__)
    p.add_argument("--faps", required=True, help="FAP input: .fap text, .fba or raw FAP")
    p.add_argument("--speech", help="any audio file PyAV can open")
    p.add_argument("--speech-codec",
                   choices=list(dict.fromkeys((*SPEECH_CODECS, *MP4_SPEECH_CODECS))),
                   help="default g723_1 (.vrt/.asf), opus (.mp4; aac also possible)")
    p.add_argument("--speech-bitrate", type=int, help="bit/s (G.723.1: 6300 only)")
    p.add_argument("--no-silence", action="store_true",
                   help="send every speech frame (no SID/dropped frames in pauses)")
    p.add_argument("--fap-codec", choices=PACKETISED_FAP_CODECS, default="arith")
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


def build_talk(args: argparse.Namespace) -> Talk:
    seq: FapSequence = decode_any(Path(args.faps).read_bytes())
    speech = None
    if args.speech:
        codec = _speech_codec(args, SPEECH_CODECS, ".vrt/.asf")
        speech = encode_speech_file(args.speech, codec,
                                    bitrate=args.speech_bitrate, silence=not args.no_silence)
    head = load_head(args.head) if args.head else default_head()
    with drop_other_remedy():
        faps = fap_track(seq, args.fap_codec, args.drop_other)
    return Talk(speech, faps, head_assets(head),
                args.title or Path(args.faps).stem)


def fba_input(path: str, codec: str) -> bytes:
    """The FBA stream to carry: a ``.fba`` file's bytes unchanged, any other FAP input coded
    as ``codec`` (arith or dct) one access unit per frame."""
    data = Path(path).read_bytes()
    if detect_fap_stream(data) in ("arith", "dct"):
        return data
    if codec not in ("arith", "dct"):
        raise MuxError(f"an MP4 carries an FBA stream: --fap-codec arith or dct, not {codec!r}")
    return fap_stream_bytes(fap_track(decode_any(data), codec))


def build_mp4(args: argparse.Namespace) -> tuple[bytes, float]:
    """The MP4 file's bytes and its duration in seconds."""
    from mpeg4fa.container.mp4.talk import mux_talk, speech_track
    from mpeg4fa.decoder.video import render_video
    from mpeg4fa.speech.audio import load_audio

    fba = fba_input(args.faps, args.fap_codec)
    speech = None
    if args.speech:
        codec = _speech_codec(args, tuple(MP4_SPEECH_CODECS), ".mp4")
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
