"""Face animation parameters: tables, frames and sequences, ``.fap`` files and codecs.

The files' and codecs' entry points are re-exported here and imported on first use
(PEP 562), so that importing any ``mpeg4fa.fap`` module (and ``mpeg4fa`` itself) stays
light: a command loads only the coder it uses.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.tables import EXPRESSIONS, FAPS, QP, VISEMES, FapInfo, fap_info

if TYPE_CHECKING:
    from mpeg4fa.fap.codecs import decode_any
    from mpeg4fa.fap.fapfile import read_fap, write_fap
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.encoder import encode_fba
    from mpeg4fa.fap.raw import decode_raw, encode_raw

#: Re-exported names and their modules, imported on first use.
_LAZY = {
    "decode_any": "mpeg4fa.fap.codecs",
    "read_fap": "mpeg4fa.fap.fapfile",
    "write_fap": "mpeg4fa.fap.fapfile",
    "decode_fba": "mpeg4fa.fap.fba.decoder",
    "encode_fba": "mpeg4fa.fap.fba.encoder",
    "decode_raw": "mpeg4fa.fap.raw",
    "encode_raw": "mpeg4fa.fap.raw",
}

__all__ = ["EXPRESSIONS", "FAPS", "QP", "VISEMES", "ExpressionParams", "FapFrame", "FapInfo",
           "FapSequence", "VisemeParams", "decode_any", "decode_fba", "decode_raw", "encode_fba",
           "encode_raw", "fap_info", "read_fap", "write_fap"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mpeg4fa.fap' has no attribute {name!r}")
