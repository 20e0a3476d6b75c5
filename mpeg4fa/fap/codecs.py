"""Which FAP stream is this, and decode it whatever it is.

Formats, told apart by their first bytes (never by file name): ``"arith"`` and ``"dct"``
are FBA face bitstreams (``fba_object_start_code``; the ``coding_type`` bit of the first
intra frame decides), ``"raw"`` the raw FAP stream (``FAPR``), ``"fap"`` an ASCII FAP file.
"""

from __future__ import annotations

from mpeg4fa.errors import BitReadError, FbaStreamError, FileFormatError, naming_file
from mpeg4fa.fap.bitio import BitReader
from mpeg4fa.fap.fapfile import loads_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.syntax import (
    DCT_CODING,
    OBJECT_START_CODES,
    read_intra_header,
    read_plane_header,
)
from mpeg4fa.fap.raw import MAGIC, decode_raw
from mpeg4fa.fap.sequence import FapSequence

STREAM_KINDS = ("arith", "raw", "dct", "fap")
#: How messages name each kind.
STREAM_DESCRIPTIONS: dict[str, str] = {
    "arith": "an FBA stream (arithmetic coding)", "dct": "an FBA stream (DCT)",
    "raw": "a raw FAP stream", "fap": "an ASCII .fap file"}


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
    """One of :data:`STREAM_KINDS` for ``data``; :class:`FileFormatError` (naming ``name``)
    if none."""
    if len(data) >= 4 and int.from_bytes(data[:4], "big") in OBJECT_START_CODES:
        r = BitReader(data, 32)
        try:
            header = read_plane_header(r)
            if header.is_intra and read_intra_header(r).coding_type == DCT_CODING:
                return "dct"
        except (FbaStreamError, BitReadError):
            pass  # a damaged first frame: still an FBA stream, assume the common mode
        return "arith"
    if data[:4] == MAGIC:
        return "raw"
    if _looks_like_fap_text(data):
        return "fap"
    raise FileFormatError("not a FAP stream (FBA, raw FAP or ASCII FAP)", path=name, offset=0)


def decode_any(data: bytes, errors: str = "strict", *, name: str | None = None) -> FapSequence:
    """Decode ``data`` of any kind :func:`detect_fap_stream` knows; ``name`` (the file the
    bytes came from) labels errors."""
    with naming_file(name):
        kind = detect_fap_stream(data)
        if kind in ("arith", "dct"):
            return decode_fba(data, errors).sequence
        if kind == "raw":
            return decode_raw(data)
        # latin-1 as read_fap: comments may hold any byte
        return loads_fap(data.decode("latin-1"), name or "<input>")
