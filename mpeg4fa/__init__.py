"""mpeg4fa — MPEG-4 facial animation: FDP/FAP model, FBA bitstreams, containers,
capture, lip sync and a reference decoder.

The public entry points live in the subpackages (``mpeg4fa.fap``, ``mpeg4fa.fdp``, ...);
this module re-exports the records most users need.
"""

from mpeg4fa.errors import FapFileError, FapRangeError, FileFormatError, Mpeg4faError
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams


def __getattr__(name: str):
    # ``mpeg4fa.talk`` (the main job, mpeg4fa.pipeline.talk) is imported on first use so that
    # ``import mpeg4fa`` stays light (PEP 562).
    if name == "talk":
        from mpeg4fa.pipeline import talk

        return talk
    raise AttributeError(f"module 'mpeg4fa' has no attribute {name!r}")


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
    "talk",
]
