"""mpeg4fa — MPEG-4 facial animation: FDP/FAP model, FBA bitstreams, containers,
capture, lip sync and a reference decoder.

The public entry points live in the subpackages (``mpeg4fa.fap``, ``mpeg4fa.fdp``, ...);
this module re-exports the records most users need.
"""

from mpeg4fa.errors import FapFileError, FapRangeError, FileFormatError, Mpeg4faError
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams

__version__ = "0.1.0"

__all__ = [
    "ExpressionParams",
    "FapFileError",
    "FapFrame",
    "FapRangeError",
    "FapSequence",
    "FileFormatError",
    "Mpeg4faError",
    "VisemeParams",
    "__version__",
]
