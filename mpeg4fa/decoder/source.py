"""What to render: FAPs, and the head, speech and background a container may carry.

Inputs are told apart by their first bytes: a VRT stream (``VRTS``), an ASF file (the ASF
Header Object GUID), an MP4 file (``ftyp`` box; its FBA track and speech, no head), else
any FAP stream :func:`mpeg4fa.fap.codecs.decode_any` knows (FBA bitstream, raw FAP stream,
ASCII ``.fap``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpeg4fa.errors import FileFormatError, naming_file
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel

#: First bytes of an ASF file: the Header Object GUID 75B22630-668E-11CF-A6D9-00AA0062CE6C.
ASF_HEADER_GUID = bytes.fromhex("3026b2758e66cf11a6d900aa0062ce6c")
VRT_MAGIC = b"VRTS"


@dataclass
class RenderSource:
    """A decoded input: FAP frames, plus what its container carried (else ``None``).

    ``speech`` is ``(float32 mono samples, sample_rate)``; ``background`` an ``(H, W, 3)``
    uint8 picture at its own size.
    """

    faps: FapSequence
    kind: str
    head: HeadModel | None = None
    speech: tuple[np.ndarray, int] | None = None
    background: np.ndarray | None = None


def open_source(path: str | Path) -> RenderSource:
    """Read and decode ``path``; :class:`FileFormatError` (or a subclass) for bad input."""
    path = Path(path)
    with path.open("rb") as fh:
        first = fh.read(16)
    if first[:4] == VRT_MAGIC:
        from mpeg4fa.container.vrt import read_vrt

        return _from_talk(read_vrt(path).talk, "vrt", path)
    if first == ASF_HEADER_GUID:
        from mpeg4fa.container.asf.demux import read_asf

        return _from_talk(read_asf(path).talk, "asf", path)
    if first[4:8] == b"ftyp":
        from mpeg4fa.container.mp4.talk import read_talk_mp4

        talk = read_talk_mp4(path)
        return RenderSource(talk.fap_sequence(), "mp4", speech=talk.speech_samples())
    from mpeg4fa.fap.codecs import decode_any, detect_fap_stream
    from mpeg4fa.fap.fapfile import read_fap

    data = path.read_bytes()
    try:
        kind = detect_fap_stream(data)
    except FileFormatError:
        raise FileFormatError("not a FAP stream, VRT stream or ASF file",
                              path=str(path), offset=0) from None
    seq = read_fap(path) if kind == "fap" else decode_any(data, name=str(path))
    return RenderSource(seq, kind)


def _from_talk(talk, kind: str, path: Path) -> RenderSource:
    from mpeg4fa.container.payloads import fap_sequence, head_from_assets
    from mpeg4fa.speech.codecs import decode_speech

    if talk.faps is None or not talk.faps.units:
        raise FileFormatError(f"the {kind.upper()} file carries no FAP track", path=str(path))
    with naming_file(path):
        seq = fap_sequence(talk.faps)
    head = background = speech = None
    if talk.head is not None and talk.head.model:
        head = head_from_assets(talk.head, str(path))
        if talk.head.background:
            background = HeadModel.texture_from_jpeg(talk.head.background)
    if talk.speech is not None and talk.speech.frames:
        speech = (decode_speech(talk.speech), int(talk.speech.sample_rate))
    return RenderSource(seq, kind, head, speech, background)
