"""The conformance runner behind ``mpeg4fa conformance [DIR]``.

A conformance directory holds a ``manifest.json`` with ``entries``; each entry has a
``kind`` naming the checker that verifies it against the installed library, plus the files
and expectations that checker needs (paths relative to the directory). The runner returns
one :class:`EntryResult` per entry with its :class:`Check` outcomes.

The checkers live in this package, one module per part of the library
(docs/conformance.md): :mod:`mpeg4fa.conformance.fba` (the FAP codec's kinds, always
loaded), :mod:`mpeg4fa.conformance.dct` (``dct-golden``, ``dct-resync``) and
:mod:`mpeg4fa.conformance.render` (``render-golden``), loaded on demand through the
entries' ``checker_module``. The codec's kinds:

* ``fba-golden`` — ``source`` (.fap), ``options`` (:class:`FbaEncoderOptions` fields),
  ``stream`` (.fba), ``expected`` (.fap), ``sha256``: encoding the source reproduces the
  stream's bytes, decoding the stream gives exactly the expected values/masks/frames;
* ``raw-golden`` — the same for the raw FAP stream (``options``: ``drop_other``);
* ``fba-epf`` — ``input``, ``epf``, ``fba``, ``decoded``, ``sha256`` (the layout of
  ``shared/data/fba/visage-ref``; entries without ``kind`` that have ``epf`` are this kind):
  the EPF-driven encoder reproduces the stream, the decoder its reference output;
* ``fba-resync`` — a damaged ``stream``: strict decoding fails with a typed error,
  ``errors="resync"`` gives ``expected`` and ``lost`` lost regions.

Adding a kind: write ``check(entry: dict, root: Path) -> list[Check]`` in your module and
call :func:`register_checker`; either list the module in :data:`CHECKER_MODULES` or give
the entries a ``"checker_module"`` field naming it (imported on demand).
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mpeg4fa._bytes import read_json
from mpeg4fa.errors import FileFormatError, Mpeg4faError

__all__ = ["CHECKER_MODULES", "DEFAULT_DIR", "Check", "Checker", "EntryResult", "entry_kind",
           "load_manifest", "register_checker", "resolve", "run_conformance", "run_entry",
           "sha256"]

#: Default suite: ``suite/`` next to this module, shipped as package data (so that
#: ``mpeg4fa conformance`` runs from an installed wheel).
DEFAULT_DIR = Path(__file__).resolve().parent / "suite"


@dataclass
class Check:
    """One verified property; ``passed`` is None when it could not be run (``detail``
    says why) — which fails its entry like a failed check: nothing unverified passes."""

    label: str
    passed: bool | None
    detail: str = ""


@dataclass
class EntryResult:
    name: str
    kind: str
    checks: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """Every check ran and passed (an entry without checks fails)."""
        return bool(self.checks) and all(c.passed is True for c in self.checks)


@dataclass(frozen=True)
class Summary:
    """Counts over a run: entries passed/failed, checks run/passed/failed/not run."""

    entries: int
    entries_passed: int
    checks: int
    checks_passed: int
    checks_failed: int
    checks_not_run: int

    @classmethod
    def of(cls, results: list[EntryResult]) -> Summary:
        checks = [c for r in results for c in r.checks]
        return cls(len(results), sum(r.passed for r in results), len(checks),
                   sum(c.passed is True for c in checks), sum(c.passed is False for c in checks),
                   sum(c.passed is None for c in checks))

    @property
    def checks_run(self) -> int:
        return self.checks - self.checks_not_run

    def line(self) -> str:
        return (f"{self.entries_passed}/{self.entries} entries passed; {self.checks_run} of "
                f"{self.checks} checks ran ({self.checks_passed} passed, {self.checks_failed} "
                f"failed, {self.checks_not_run} could not run and count as failures)")


Checker = Callable[[dict, Path], list[Check]]
_CHECKERS: dict[str, Checker] = {}
#: Modules imported before a run so that their checkers register themselves.
CHECKER_MODULES: list[str] = []


def register_checker(kind: str, checker: Checker) -> None:
    """Make ``checker`` verify manifest entries of ``kind``."""
    _CHECKERS[kind] = checker


def resolve(root: Path, rel: str) -> Path:
    """``rel`` relative to the suite directory, else to the data root two levels up
    (the visage-ref manifest's paths are relative to ``shared/data``)."""
    for base in (root, root.parent.parent):
        if (base / rel).exists():
            return base / rel
    return root / rel


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def entry_kind(entry: dict) -> str:
    return entry.get("kind") or ("fba-epf" if "epf" in entry else "unknown")


def load_manifest(root: Path) -> dict:
    path = root / "manifest.json"
    try:
        manifest = read_json(path)
    except FileNotFoundError:
        raise FileFormatError("no manifest.json in the conformance directory",
                              path=str(path)) from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("entries"), list):
        raise FileFormatError("manifest has no 'entries' list", path=str(path))
    for i, entry in enumerate(manifest["entries"]):
        problem = _entry_problem(entry)
        if problem:
            raise FileFormatError(f"entry {i}: {problem}", path=str(path))
    return manifest


#: Entry fields that name files (relative to the manifest's directory) or are names.
_TEXT_FIELDS = ("kind", "name", "source", "stream", "expected", "fba", "decoded", "epf",
                "input", "sha256", "checker_module")


def _entry_problem(entry: object) -> str | None:
    """Why ``entry`` cannot be run, or None. Checkers then only meet fields of the right
    type; ``checker_module`` may only name a module of this package (a manifest must not
    make us import anything else)."""
    if not isinstance(entry, dict):
        return "not an object"
    for key in _TEXT_FIELDS:
        if key in entry and not isinstance(entry[key], str):
            return f"'{key}' must be a string"
    if "options" in entry and not isinstance(entry["options"], dict):
        return "'options' must be an object"
    module = entry.get("checker_module")
    if module is not None and not module.startswith("mpeg4fa."):
        return f"checker module {module!r} is not a module of mpeg4fa"
    return None


def run_conformance(root: str | Path | None = None,
                    progress: Callable[[str, int, int], None] | None = None
                    ) -> list[EntryResult]:
    """Run every entry of ``root``'s manifest (default :data:`DEFAULT_DIR`);
    ``progress(entry, done, total)`` is called before each entry."""
    root = Path(root) if root is not None else DEFAULT_DIR
    manifest = load_manifest(root)
    for module in CHECKER_MODULES:
        importlib.import_module(module)
    entries = manifest["entries"]
    results = []
    for i, entry in enumerate(entries):
        if progress is not None:
            progress(entry_name(entry, i), i, len(entries))
        results.append(run_entry(entry, root, i))
    return results


def entry_name(entry: dict, index: int) -> str:
    """What an entry is called in reports: its name, else its stream, else its index."""
    return str(entry.get("name") or entry.get("fba") or entry.get("stream") or f"entry {index}")


def run_entry(entry: dict, root: Path, index: int = 0) -> EntryResult:
    """Run one manifest entry (paths relative to ``root``)."""
    kind = entry_kind(entry)
    result = EntryResult(entry_name(entry, index), kind)
    if "checker_module" in entry and kind not in _CHECKERS:
        try:
            importlib.import_module(entry["checker_module"])
        except ImportError:
            result.checks.append(Check("kind", False, "no checker module "
                                       f"{entry['checker_module']!r}"))
            return result
    checker = _CHECKERS.get(kind)
    if checker is None:
        result.checks.append(Check("kind", False, f"no checker for kind {kind!r}"))
        return result
    try:
        result.checks.extend(checker(entry, root))
    except (Mpeg4faError, OSError, KeyError, ValueError) as exc:
        result.checks.append(Check("run", False, f"{type(exc).__name__}: {exc}"))
    return result
