"""The FAP codec table, and decoding a FAP stream whatever it is.

Each codec module declares its entry, a :class:`FapCodec` named ``CODEC`` (the FBA
predictive/arithmetic mode in :mod:`mpeg4fa.fap.fba.decoder`, the DCT mode in
:mod:`mpeg4fa.fap.dct.codec`, the raw stream in :mod:`mpeg4fa.fap.raw`), and is listed in
:data:`CODEC_MODULES`; containers (their 1-byte codec ids), the muxers' packetisers, the CLI
and :func:`decode_any` all go through :func:`fap_codecs`. The entry modules are light
(no numba): an entry's encoders import the encoder modules when called.

Streams are told apart by their first bytes, never by file name: ``"arith"`` and ``"dct"``
are FBA face bitstreams (``fba_object_start_code``; the ``coding_type`` bit of the first
intra frame decides), ``"raw"`` the raw FAP stream (``FAPR``), ``"fap"`` an ASCII FAP file
(a file format, not a codec).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass

from mpeg4fa.errors import FapCodecError, FileFormatError, naming_file
from mpeg4fa.fap.sequence import FapSequence

__all__ = ["CODEC_MODULES", "DEFAULT_CODEC", "FAP_TEXT", "STREAM_DESCRIPTIONS", "FapCodec",
           "FapCodecError", "decode_any", "detect_fap_stream", "fap_codec", "fap_codec_by_id",
           "fap_codecs"]

#: Modules that declare a ``CODEC``, in detection order.
CODEC_MODULES: tuple[str, ...] = ("mpeg4fa.fap.fba.decoder", "mpeg4fa.fap.dct.codec",
                                  "mpeg4fa.fap.raw")
#: The codec a stream is coded with when nobody says otherwise (the paper's).
DEFAULT_CODEC = "arith"
#: The ASCII ``.fap`` file, the one FAP format that is not a codec.
FAP_TEXT = "fap"
#: How messages name each kind :func:`detect_fap_stream` returns.
STREAM_DESCRIPTIONS: dict[str, str] = {
    "arith": "an FBA stream (arithmetic coding)", "dct": "an FBA stream (DCT)",
    "raw": "a raw FAP stream", FAP_TEXT: "an ASCII .fap file"}


@dataclass(frozen=True)
class FapCodec:
    """One FAP codec: ``name`` (CLI, containers' stream info), ``id`` (the 1-byte codec id
    of VRT and ASF), ``suffix`` of a stand-alone stream file, ``detect(head)`` from a
    stream's first bytes, ``decode(data, errors)`` of a whole stream (``errors``:
    ``"strict"`` or ``"resync"``), ``encode(seq)`` to a whole stream,
    ``encode_packets(seq, drop_other)`` to ``(config, access units)`` one per frame
    (``drop_other``: drop the FAPs the codec cannot carry instead of failing; the FBA modes
    carry all), ``end_code``: the bytes that follow the access units in a stand-alone
    stream, and ``unit_start_code``: the start code an access
    unit begins with when the encoder writes one (containers may leave it out)."""

    name: str
    id: int
    suffix: str
    detect: Callable[[bytes], bool]
    decode: Callable[[bytes, str], FapSequence]
    encode: Callable[[FapSequence], bytes]
    encode_packets: Callable[[FapSequence, bool], tuple[bytes, list[bytes]]]
    end_code: bytes = b""
    unit_start_code: bytes = b""

    def stream_bytes(self, config: bytes, units: list[bytes]) -> bytes:
        """The stand-alone stream of a configuration and its access units."""
        return config + b"".join(units) + self.end_code


@functools.cache
def fap_codecs() -> dict[str, FapCodec]:
    """Every codec by name, in detection order."""
    entries = [importlib.import_module(m).CODEC for m in CODEC_MODULES]
    return {c.name: c for c in entries}


def fap_codec(name: str) -> FapCodec:
    """The codec called ``name``; :class:`FapCodecError` if there is none."""
    try:
        return fap_codecs()[name]
    except KeyError:
        raise FapCodecError(f"unknown FAP codec {name!r}; use one of "
                            f"{', '.join(fap_codecs())}") from None


def fap_codec_by_id(codec_id: int) -> FapCodec | None:
    """The codec with container id ``codec_id``, None if there is none."""
    return next((c for c in fap_codecs().values() if c.id == codec_id), None)


def _looks_like_fap_text(data: bytes) -> bool:
    try:
        text = data[:4096].decode("ascii")
    except UnicodeDecodeError:
        return False
    for line in text.splitlines():
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            return stripped.startswith("2.")
    return False


def detect_fap_stream(data: bytes, name: str | None = None) -> str:
    """The codec name of ``data``, or ``"fap"`` for ASCII FAP text; :class:`FileFormatError`
    (naming ``name``) if it is none of them."""
    for codec in fap_codecs().values():
        if codec.detect(data):
            return codec.name
    if _looks_like_fap_text(data):
        return FAP_TEXT
    raise FileFormatError("not a FAP stream (FBA, raw FAP or ASCII FAP)", path=name, offset=0)


def decode_any(data: bytes, errors: str = "strict", *, name: str | None = None) -> FapSequence:
    """Decode ``data`` of any kind :func:`detect_fap_stream` knows; ``name`` (the file the
    bytes came from) labels errors."""
    with naming_file(name):
        kind = detect_fap_stream(data)
        if kind != FAP_TEXT:
            return fap_codec(kind).decode(data, errors)
        from mpeg4fa.fap.fapfile import loads_fap

        # latin-1 as read_fap: comments may hold any byte
        return loads_fap(data.decode("latin-1"), name or "<input>")
