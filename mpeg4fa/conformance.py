"""The conformance runner behind ``mpeg4fa conformance [DIR]``.

A conformance directory holds a ``manifest.json`` with ``entries``; each entry has a
``kind`` naming the checker that verifies it against the installed library, plus the files
and expectations that checker needs (paths relative to the directory). The runner returns
one :class:`EntryResult` per entry with its :class:`Check` outcomes.

Kinds defined here (docs/conformance.md):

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

import mpeg4fa
from mpeg4fa._bytes import read_json
from mpeg4fa.errors import FileFormatError, Mpeg4faError

#: Default suite: the repository's ``conformance/`` directory.
DEFAULT_DIR = Path(mpeg4fa.__file__).resolve().parents[1] / "conformance"


@dataclass
class Check:
    """One verified property; ``passed`` is None when it could not be run (``detail``)."""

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
        return all(c.passed is not False for c in self.checks) and any(
            c.passed for c in self.checks)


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


# -- the codec's checkers ----------------------------------------------------------------

def _same(decoded, expected, frame_numbers: bool = True) -> Check:
    """Decoded and expected FapSequences agree in frame count, values, masks (and frame
    numbers)."""
    if len(decoded) != len(expected):
        return Check("decode", False, f"{len(decoded)} frames, expected {len(expected)}")
    if decoded.equals(expected, frame_numbers=frame_numbers):
        return Check("decode", True, f"{len(decoded)} frames")
    return Check("decode", False, "values, masks or frame numbers differ")


def _stream_checks(entry: dict, root: Path, encode, decode) -> list[Check]:
    from mpeg4fa.fap.fapfile import read_fap

    stream = resolve(root, entry["stream"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    checks.append(_same(decode(stream), read_fap(resolve(root, entry["expected"]))))
    source = resolve(root, entry["source"])
    if source.exists():
        data = encode(read_fap(source), entry.get("options", {}))
        checks.append(Check("encode", sha256(data) == entry["sha256"],
                            f"{len(data)} bytes" + ("" if data == stream else
                                                    f", stream has {len(stream)}")))
    else:
        checks.append(Check("encode", None, f"source {entry['source']} not available"))
    return checks


def _check_fba_golden(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.encoder import FbaEncoderOptions, encode_fba

    return _stream_checks(entry, root,
                          lambda seq, opt: encode_fba(seq, FbaEncoderOptions(**opt)),
                          lambda data: decode_fba(data).sequence)


def _check_raw_golden(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.raw import decode_raw, encode_raw

    return _stream_checks(entry, root, lambda seq, opt: encode_raw(seq, **opt), decode_raw)


def _check_fba_epf(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.fapfile import read_fap
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.epf import encode_with_epf, read_epf

    stream = resolve(root, entry["fba"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    expected = read_fap(resolve(root, entry["decoded"]))
    checks.append(_same(decode_fba(stream).sequence, expected, frame_numbers=False))
    data = encode_with_epf(read_epf(resolve(root, entry["epf"])),
                           read_fap(resolve(root, entry["input"])))
    checks.append(Check("encode", sha256(data) == entry["sha256"], f"{len(data)} bytes"))
    return checks


def _check_fba_resync(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.errors import FbaStreamError
    from mpeg4fa.fap.fapfile import read_fap
    from mpeg4fa.fap.fba.decoder import decode_fba

    stream = resolve(root, entry["stream"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    try:
        decode_fba(stream)
        checks.append(Check("strict", False, "damaged stream decoded without an error"))
    except FbaStreamError as exc:
        checks.append(Check("strict", True, str(exc)))
    result = decode_fba(stream, errors="resync")
    checks.append(_same(result.sequence, read_fap(resolve(root, entry["expected"]))))
    checks.append(Check("lost", len(result.lost) == entry["lost"],
                        f"{len(result.lost)} lost regions, expected {entry['lost']}"))
    return checks


register_checker("fba-golden", _check_fba_golden)
register_checker("raw-golden", _check_raw_golden)
register_checker("fba-epf", _check_fba_epf)
register_checker("fba-resync", _check_fba_resync)
