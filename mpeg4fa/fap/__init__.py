"""Face animation parameters: tables, frames and sequences, ``.fap`` files and codecs.

The codecs' entry points are re-exported here; those that need numba (the encoders) are
imported on first use (PEP 562), so that ``import mpeg4fa.fap`` stays light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from mpeg4fa.fap.codecs import decode_any
from mpeg4fa.fap.fapfile import read_fap, write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.raw import decode_raw, encode_raw
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.tables import EXPRESSIONS, FAPS, QP, VISEMES, FapInfo, fap_info

if TYPE_CHECKING:
    from mpeg4fa.fap.fba.encoder import encode_fba

#: Re-exported names whose modules are imported on first use.
_LAZY = {"encode_fba": "mpeg4fa.fap.fba.encoder"}

__all__ = [
    "EXPRESSIONS",
    "FAPS",
    "QP",
    "VISEMES",
    "ExpressionParams",
    "FapFrame",
    "FapInfo",
    "FapSequence",
    "VisemeParams",
    "decode_any",
    "decode_fba",
    "decode_raw",
    "encode_fba",
    "encode_raw",
    "fap_info",
    "read_fap",
    "write_fap",
]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mpeg4fa.fap' has no attribute {name!r}")
