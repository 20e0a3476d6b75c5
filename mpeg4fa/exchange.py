"""The one loader table for the side files mpeg4fa reads by name beside its streams, after
trimesh's ``exchange`` loaders: a head model, key frames, a marker set, photo points and
labelled ranges.

:data:`LOADERS` maps each kind to its :class:`Loader`: what messages call it, the module
and function that read it (imported when first used, as :mod:`mpeg4fa.probe` reaches the
probers, so that a command loads only what it reads), and the built-in file a command
uses when none is named. :func:`load` is what the CLI and the pipeline call: a file's
problems are the kind's typed error (:mod:`mpeg4fa.errors`) naming the file, with the
line and column for bad JSON (every JSON side file is read by
:func:`mpeg4fa._bytes.read_json`, its ``format`` tag checked); a missing file is the
``FileNotFoundError`` of any input.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mpeg4fa.errors import ParameterError

__all__ = ["LOADERS", "Loader", "load"]


@dataclass(frozen=True)
class Loader:
    """How to read one kind of side file: ``description`` (for messages), ``module`` and
    ``function`` (``function(path)`` reads the file into its record), and ``builtin``
    (``(module, function)`` giving the built-in one when no file is named; None: the kind
    has none)."""

    description: str
    module: str
    function: str
    builtin: tuple[str, str] | None = None

    def read(self, path: str | Path | None = None) -> Any:
        """The record of ``path``, or the built-in one when ``path`` is None."""
        if path is not None:
            return getattr(importlib.import_module(self.module), self.function)(path)
        if self.builtin is None:
            raise ParameterError(f"{self.description}: no file named and none built in")
        module, function = self.builtin
        return getattr(importlib.import_module(module), function)()


#: The side files by kind (docs/formats/: head-model.md, keyframes.md, markerset.md).
LOADERS: dict[str, Loader] = {
    # a trimesh mesh (PLY, OBJ, GLB) and its label file; built in: the individualised
    # Grace Hopper head (default_head lives with the individualisation that builds it)
    "head": Loader("a head model", "mpeg4fa.fdp.head_model", "load_head",
                   ("mpeg4fa.animation.individualise", "default_head")),
    "keyframes": Loader("a key-frame file", "mpeg4fa.fap.keyframe_file", "read_keyframes"),
    # a marker-set file, or the name of a built-in set (paper23, facial-sing)
    "markerset": Loader("a marker set", "mpeg4fa.capture.markerset", "markerset"),
    "photo-points": Loader("a photo point file", "mpeg4fa.animation.individualise",
                           "load_photo_points"),
    "labels": Loader("a labelled-ranges file", "mpeg4fa.capture.adjust", "load_labels"),
}


def load(kind: str, path: str | Path | None = None) -> Any:
    """Read the side file ``path`` of ``kind`` (a key of :data:`LOADERS`); ``path`` None
    gives the built-in one (a head: the default head)."""
    if kind not in LOADERS:
        raise ParameterError(f"no loader for {kind!r}; kinds: {', '.join(LOADERS)}")
    return LOADERS[kind].read(path)
