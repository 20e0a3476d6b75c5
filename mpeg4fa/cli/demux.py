"""``mpeg4fa demux IN.vrt|IN.asf|IN.mp4 -o DIR``: write the FAP stream, the speech and the
head (an MP4: the FBA stream byte for byte, the speech track as an MP4 of its own and
decoded to WAV, the video track as an MP4 of its own)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from mpeg4fa.errors import FileFormatError, Mp4Error, UsageError
from mpeg4fa.fap.codecs import FAP_TEXT, fap_codec, fap_codecs
from mpeg4fa.probe import HEAD_BYTES, describe, sniff

__all__ = ["demux_mp4", "register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demux", description=__doc__)
    p.add_argument("input")
    p.add_argument("-o", "--output", required=True, help="directory to write into")
    p.set_defaults(func=run)


def demux_mp4(path: str, out: Path) -> list[Path]:
    """The streams of the MP4 talk at ``path`` written into ``out``."""
    from mpeg4fa.container.mp4.file import write_mp4
    from mpeg4fa.container.mp4.talk import read_talk_mp4
    from mpeg4fa.speech.audio import save_wav

    talk = read_talk_mp4(path)
    if talk.fba is None:
        raise Mp4Error("no FBA track (an MP4 without face animation)", path=path)
    written = [out / "faps.fba"]
    written[0].write_bytes(talk.fba_bytes())
    decoded = talk.speech_samples()  # None without a speech track
    if talk.speech is not None and decoded is not None:
        written.append(out / "speech.mp4")
        written[-1].write_bytes(write_mp4([dataclasses.replace(talk.speech)]))
        written.append(out / "speech.wav")
        save_wav(written[-1], *decoded)
    if talk.video is not None:
        written.append(out / "video.mp4")
        written[-1].write_bytes(write_mp4([dataclasses.replace(talk.video)]))
    return written


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.container.files import read_talk
    from mpeg4fa.container.payloads import fap_stream_bytes, head_from_assets
    from mpeg4fa.fdp.head_model import save_head
    from mpeg4fa.speech.audio import save_wav
    from mpeg4fa.speech.codecs import decode_speech
    from mpeg4fa.speech.track import g723_slot_stream

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {out}: a file is there; demux writes a directory of streams")
    with open(args.input, "rb") as fh:
        kind = sniff(fh.read(HEAD_BYTES), args.input)
    if kind == FAP_TEXT or kind in fap_codecs():
        raise FileFormatError(f"{describe(kind)}, not a container: `mpeg4fa "
                              f"decode {args.input} -o OUT.fap` decodes it, `mpeg4fa mux "
                              "--faps` puts it in one",
                              path=args.input, offset=0)
    if kind == "mp4":
        out.mkdir(parents=True, exist_ok=True)
        for path in demux_mp4(args.input, out):
            print(path)
        return 0
    talk = read_talk(args.input)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if talk.faps is not None:
        path = out / f"faps{fap_codec(talk.faps.codec).suffix}"
        path.write_bytes(fap_stream_bytes(talk.faps))
        written.append(path)
    if talk.speech is not None:
        if talk.speech.codec == "g723_1":
            path = out / "speech.tco"
            path.write_bytes(b"".join(g723_slot_stream(talk.speech)))
            written.append(path)
        path = out / "speech.wav"
        save_wav(path, decode_speech(talk.speech), talk.speech.sample_rate)
        written.append(path)
    if talk.head is not None:
        for name, data in (("head.bin", talk.head.model), ("texture.jpg", talk.head.texture),
                           ("background.jpg", talk.head.background),
                           ("alpha.png", talk.head.alpha)):
            if data:
                (out / name).write_bytes(data)
                written.append(out / name)
        path = out / "head.ply"
        save_head(head_from_assets(talk.head, args.input), path)
        written.append(path)
    for path in written:
        print(path)
    return 0
