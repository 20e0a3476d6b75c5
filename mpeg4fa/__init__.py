"""mpeg4fa — MPEG-4 facial animation: FDP/FAP model, FBA bitstreams, containers,
capture, lip sync and a reference decoder.

The public entry points live in the subpackages (``mpeg4fa.fap``, ``mpeg4fa.fdp``, ...);
this module re-exports the records most users need.
"""

from pathlib import Path

from mpeg4fa.errors import FapFileError, FapRangeError, FileFormatError, Mpeg4faError
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams


def open(path: str | Path) -> object:  # noqa: A001 - mpeg4fa.open, as av.open / mutagen.File
    """Read any file mpeg4fa knows, told apart by its first bytes (never its name): a
    ``.vrt``/``.asf`` talk → :class:`~mpeg4fa.container.talk.Talk`; a FAP stream (``.fap``,
    FBA, raw) → :class:`FapSequence`; a ``.c3d`` capture →
    :class:`~mpeg4fa.capture.c3d_io.C3DData`. :class:`FileFormatError` (or the format's
    subclass) for anything else or a damaged file."""
    from mpeg4fa.probe import open_file

    return open_file(path)


def __getattr__(name: str):
    # ``mpeg4fa.talk`` (the main job, mpeg4fa.pipeline.talk) is imported on first use so that
    # ``import mpeg4fa`` stays light (PEP 562).
    if name == "talk":
        from mpeg4fa.pipeline import talk

        return talk
    raise AttributeError(f"module 'mpeg4fa' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = ["ExpressionParams", "FapFileError", "FapFrame", "FapRangeError", "FapSequence",
           "FileFormatError", "Mpeg4faError", "VisemeParams", "__version__", "open", "talk"]
