"""Conformance: the manifest runner behind ``mpeg4fa conformance [DIR]`` and its checkers
(:mod:`~mpeg4fa.conformance.fba`, :mod:`~mpeg4fa.conformance.dct`,
:mod:`~mpeg4fa.conformance.render`)."""

from mpeg4fa.conformance import fba as _fba  # noqa: F401  (registers the codec's kinds)
from mpeg4fa.conformance.runner import (
    CHECKER_MODULES,
    DEFAULT_DIR,
    Check,
    EntryResult,
    Summary,
    load_manifest,
    register_checker,
    resolve,
    run_conformance,
    run_entry,
)

__all__ = ["CHECKER_MODULES", "DEFAULT_DIR", "Check", "EntryResult", "Summary",
           "load_manifest", "register_checker", "resolve", "run_conformance", "run_entry"]
