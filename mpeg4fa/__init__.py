"""mpeg4fa — MPEG-4 facial animation: FDP/FAP model, FBA bitstreams, containers,
capture, lip sync and a reference decoder.

The public entry points live in the subpackages (``mpeg4fa.fap``, ``mpeg4fa.fdp``, ...);
this module re-exports the records most users need.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from mpeg4fa.errors import FapFileError, FapRangeError, FileFormatError, Mpeg4faError

if TYPE_CHECKING:
    from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
    from mpeg4fa.pipeline import talk


def open(path: str | Path) -> object:  # noqa: A001 - mpeg4fa.open, as av.open / mutagen.File
    """Read any file mpeg4fa knows, told apart by its first bytes (never its name): a
    ``.vrt``/``.asf`` talk → :class:`~mpeg4fa.container.talk.Talk`; a FAP stream (``.fap``,
    FBA, raw) → :class:`FapSequence`; a ``.c3d`` capture →
    :class:`~mpeg4fa.capture.c3d_io.C3DData`. :class:`FileFormatError` (or the format's
    subclass) for anything else or a damaged file."""
    from mpeg4fa.probe import open_file

    return open_file(path)


#: Re-exported names and their modules, imported on first use (PEP 562) so that
#: ``import mpeg4fa`` stays light: the FAP records need numpy (``mpeg4fa --help`` does not),
#: ``mpeg4fa.talk`` (the main job) the whole pipeline.
_LAZY = {
    "ExpressionParams": "mpeg4fa.fap.sequence",
    "FapFrame": "mpeg4fa.fap.sequence",
    "FapSequence": "mpeg4fa.fap.sequence",
    "VisemeParams": "mpeg4fa.fap.sequence",
    "talk": "mpeg4fa.pipeline",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mpeg4fa' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = ["ExpressionParams", "FapFileError", "FapFrame", "FapRangeError", "FapSequence",
           "FileFormatError", "Mpeg4faError", "VisemeParams", "__version__", "open", "talk"]
