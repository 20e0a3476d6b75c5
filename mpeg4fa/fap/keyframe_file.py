"""Key-frame files: viseme and expression key frames as low-level FAP offsets (FAPU), e.g.
measured from a motion capture by ``mpeg4fa capture keyframes`` (paper §4.2: "key frames of
facial expressions are calculated from motion-captured data"). Format:
``docs/formats/keyframes.md``.

A viseme key frame is the low-level shape of FAP 1's viseme at full blend, an expression key
frame the offset of FAP 2's expression at intensity 63; both replace the animation's
built-in tables (:func:`mpeg4fa.fap.keyframes.key_tables`) where given.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mpeg4fa.errors import KeyFrameFileError
from mpeg4fa.fap.tables import NUM_EXPRESSIONS, NUM_FAPS, NUM_VISEMES

__all__ = ["FORMAT", "KINDS", "MAX_VALUE", "VERSION", "KeyFrame", "KeyFrameFile",
           "parse_keyframes", "read_keyframes", "write_keyframes"]

FORMAT = "mpeg4fa-keyframes"
VERSION = 1
#: Largest |value| a key frame may hold (FAPU): far beyond any face, so only garbage fails.
MAX_VALUE = 4096
KINDS = {"viseme": NUM_VISEMES, "expression": NUM_EXPRESSIONS}


@dataclass
class KeyFrame:
    """One key frame: ``kind`` ``"viseme"`` or ``"expression"``, its MPEG-4 ``number`` and
    ``name``, the capture time range (s) and ``frame`` it came from, and ``faps``
    ``{fap number: value in FAPU}`` (low-level FAPs 3–68)."""

    kind: str
    number: int
    name: str
    start: float
    end: float
    frame: int
    faps: dict[int, int]

    def as_dict(self) -> dict:
        return {"kind": self.kind, "number": self.number, "name": self.name,
                "start": self.start, "end": self.end, "frame": self.frame,
                "faps": {str(k): int(v) for k, v in sorted(self.faps.items())}}

    def vector(self) -> np.ndarray:
        """The 68-vector of this key frame (FAPU; FAPs not given are 0)."""
        v = np.zeros(NUM_FAPS)
        for fap, x in self.faps.items():
            v[fap - 1] = x
        return v


@dataclass
class KeyFrameFile:
    """The key frames of one file, and where they were measured (``source``)."""

    keyframes: list[KeyFrame] = field(default_factory=list)
    source: str = ""

    def rows(self, kind: str) -> dict[int, np.ndarray]:
        """``{number: 68-vector}`` of the key frames of ``kind`` (the last one wins)."""
        return {k.number: k.vector() for k in self.keyframes if k.kind == kind}

    def to_json(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "units": "FAPU", "source": self.source,
                "keyframes": [k.as_dict() for k in self.keyframes]}


def parse_keyframes(obj: object, path: str = "<keyframes>") -> KeyFrameFile:
    """Validate a decoded key-frame JSON object."""
    def fail(msg: str) -> KeyFrameFileError:
        return KeyFrameFileError(msg, path=path)

    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise fail(f"not a key-frame file (needs \"format\": \"{FORMAT}\")")
    if obj.get("version") != VERSION:
        raise fail(f"version {obj.get('version')!r} is not {VERSION}")
    if obj.get("units", "FAPU") != "FAPU":
        raise fail(f"units {obj.get('units')!r} are not FAPU")
    items = obj.get("keyframes")
    if not isinstance(items, list):
        raise fail("'keyframes' must be a list")
    out = []
    for i, item in enumerate(items):
        where = f"key frame {i}"
        if not isinstance(item, dict):
            raise fail(f"{where}: not an object")
        kind = item.get("kind")
        if kind not in KINDS:
            raise fail(f"{where}: kind {kind!r} is not viseme or expression")
        number = item.get("number")
        if not isinstance(number, int) or isinstance(number, bool) \
                or not 0 <= number < KINDS[kind]:
            raise fail(f"{where}: {kind} number {number!r} outside 0..{KINDS[kind] - 1}")
        faps = item.get("faps")
        if not isinstance(faps, dict):
            raise fail(f"{where}: 'faps' must map FAP numbers to values")
        values = {}
        for key, value in faps.items():
            if not (isinstance(key, str) and key.isdigit() and 3 <= int(key) <= NUM_FAPS):
                raise fail(f"{where}: FAP {key!r} is not a low-level FAP 3..{NUM_FAPS}")
            if not isinstance(value, int) or isinstance(value, bool) \
                    or abs(value) > MAX_VALUE:
                raise fail(f"{where}: FAP {key} value {value!r} is not an integer within "
                           f"±{MAX_VALUE}")
            values[int(key)] = value
        times = [item.get("start", 0.0), item.get("end", 0.0), item.get("frame", 0)]
        if not all(isinstance(t, int | float) and not isinstance(t, bool) for t in times):
            raise fail(f"{where}: start, end and frame must be numbers")
        out.append(KeyFrame(kind, number, str(item.get("name", number)), float(times[0]),
                            float(times[1]), int(times[2]), values))
    return KeyFrameFile(out, str(obj.get("source", "")))


def read_keyframes(path: str | Path) -> KeyFrameFile:
    """Read a key-frame JSON file."""
    path = str(path)
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise KeyFrameFileError(exc.msg, path=path, line=exc.lineno,
                                column=exc.colno) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFrameFileError(f"cannot read: {exc}", path=path) from exc
    return parse_keyframes(obj, path)


def write_keyframes(keys: KeyFrameFile, path: str | Path) -> None:
    """Write a key-frame JSON file."""
    Path(path).write_text(json.dumps(keys.to_json(), indent=1) + "\n", encoding="utf-8")
