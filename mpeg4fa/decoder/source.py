"""What to render: FAPs, and the head, speech and background a container may carry.

Inputs are told apart by their first bytes (:func:`mpeg4fa.probe.sniff`): a VRT stream, an
ASF file, an MP4 file (its FBA track and speech, no head), or any FAP stream
:func:`mpeg4fa.fap.codecs.decode_any` knows (FBA bitstream, raw FAP stream, ASCII ``.fap``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpeg4fa.errors import FileFormatError, naming_file
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.probe import FAP_TEXT, HEAD_BYTES, describe, sniff

__all__ = ["RenderSource", "open_source"]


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
        kind = sniff(fh.read(HEAD_BYTES), str(path))
    if kind == "vrt":
        from mpeg4fa.container.vrt import read_vrt

        return _from_talk(read_vrt(path).talk, kind, path)
    if kind == "asf":
        from mpeg4fa.container.asf.demux import read_asf

        return _from_talk(read_asf(path).talk, kind, path)
    if kind == "mp4":
        from mpeg4fa.container.mp4.talk import read_talk_mp4

        talk = read_talk_mp4(path)
        return RenderSource(talk.fap_sequence(), kind, speech=talk.speech_samples())
    from mpeg4fa.fap.codecs import decode_any, fap_codecs
    from mpeg4fa.fap.fapfile import read_fap

    if kind == FAP_TEXT:
        return RenderSource(read_fap(path), kind)
    if kind not in fap_codecs():
        what = "" if kind is None else f"{describe(kind)}: "
        raise FileFormatError(f"{what}not a FAP stream, VRT stream or ASF file",
                              path=str(path), offset=0)
    return RenderSource(decode_any(path.read_bytes(), name=str(path)), kind)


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
