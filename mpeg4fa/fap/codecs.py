"""The FAP codec table, and decoding a FAP stream whatever it is.

Each codec module declares its entry, a :class:`FapCodec` named ``CODEC`` (the FBA
predictive/arithmetic mode in :mod:`mpeg4fa.fap.fba.decoder`, the DCT mode in
:mod:`mpeg4fa.fap.dct.codec`, the raw stream in :mod:`mpeg4fa.fap.raw`), and is listed in
:data:`CODEC_MODULES`; containers (their 1-byte codec ids), the muxers' packetisers, the CLI
and :func:`decode_any` all go through :func:`fap_codecs`. The entry modules are light
(no numba): an entry's encoders import the encoder modules when called.

Streams are told apart by their first bytes, never by file name, by the one format
detector :func:`mpeg4fa.probe.sniff`: :data:`ARITH` and :data:`DCT` are FBA face bitstreams
(``fba_object_start_code``; each entry's ``detect`` reads the ``coding_type`` bit of the
first intra frame), :data:`RAW` the raw FAP stream, :data:`FAP_TEXT` an ASCII FAP file (a
file format, not a codec). The codec names are written here once.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass

from mpeg4fa.errors import FapCodecError, FileFormatError, naming_file
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.probe import FAP_TEXT, RAW, sniff

__all__ = ["ARITH", "CODEC_MODULES", "DCT", "DEFAULT_CODEC", "FAP_TEXT", "RAW", "FapCodec",
           "FapCodecError", "decode_any", "detect_fap_stream", "fap_codec", "fap_codec_by_id",
           "fap_codecs"]

#: The codec names (CLI ``--mode``/``--fap-codec``, containers' stream info); :data:`RAW`
#: is also the raw stream's file kind in :mod:`mpeg4fa.probe`.
ARITH, DCT = "arith", "dct"

#: Modules that declare a ``CODEC``, in detection order.
CODEC_MODULES: tuple[str, ...] = ("mpeg4fa.fap.fba.decoder", "mpeg4fa.fap.dct.codec",
                                  "mpeg4fa.fap.raw")
#: The codec a stream is coded with when nobody says otherwise (the paper's).
DEFAULT_CODEC = ARITH


@dataclass(frozen=True)
class FapCodec:
    """One FAP codec: ``name`` (CLI, containers' stream info), ``id`` (the 1-byte codec id
    of VRT and ASF), ``suffix`` of a stand-alone stream file, ``description`` (what
    messages call a stream), ``prober`` (the module whose ``PROBER`` inspects a stream
    file), ``carries_all`` (every FAP, as the FBA modes; else only some, as the raw
    stream), ``detect(head)`` from a stream's first bytes, ``decode(data, errors)`` of a
    whole stream (``errors``: ``"strict"`` or ``"resync"``), ``encode(seq)`` to a whole
    stream, ``encode_packets(seq, drop_other)`` to ``(config, access units)`` one per
    frame (``drop_other``: drop the FAPs the codec cannot carry instead of failing),
    ``end_code``: the bytes that follow the access units in a stand-alone stream, and
    ``unit_start_code``: the start code an access unit begins with when the encoder writes
    one (containers may leave it out)."""

    name: str
    id: int
    suffix: str
    description: str
    prober: str
    carries_all: bool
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


def detect_fap_stream(data: bytes, name: str | None = None) -> str:
    """The codec name of ``data``, or :data:`FAP_TEXT` for ASCII FAP text (by
    :func:`mpeg4fa.probe.sniff`); :class:`FileFormatError` (naming ``name``) if it is none of
    them."""
    kind = sniff(data, name or "")
    if kind == FAP_TEXT or kind in fap_codecs():
        return str(kind)
    raise FileFormatError("not a FAP stream (FBA, raw FAP or ASCII FAP)", path=name, offset=0)


def decode_any(data: bytes, errors: str = "strict", *, name: str | None = None) -> FapSequence:
    """Decode ``data`` of any kind :func:`detect_fap_stream` knows; ``name`` (the file the
    bytes came from) labels errors."""
    with naming_file(name):
        kind = detect_fap_stream(data, name)
        if kind != FAP_TEXT:
            return fap_codec(kind).decode(data, errors)
        from mpeg4fa.fap.fapfile import loads_fap

        # latin-1 as read_fap: comments may hold any byte
        return loads_fap(data.decode("latin-1"), name or "<input>")
