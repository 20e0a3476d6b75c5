"""Face animation parameters: tables, frames and sequences, ``.fap`` files and codecs."""

from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.tables import EXPRESSIONS, FAPS, QP, VISEMES, FapInfo, fap_info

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
    "fap_info",
]
