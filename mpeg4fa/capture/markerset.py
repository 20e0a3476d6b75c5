"""Marker sets: which markers are the rigid reference, which FDP feature point each face
marker sits on, the face regions of Section 4.2, and the landmarks its scaling measures.

Format: ``docs/formats/markerset.md``. Defaults: ``paper23`` (the paper's 23-marker layout)
and ``facial-sing`` (c3d.org's ``Facial-Sing.c3d``), in ``mpeg4fa/data/markersets/``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from mpeg4fa._bytes import read_json
from mpeg4fa.errors import MarkerSetError

__all__ = ["DEFAULTS", "LANDMARKS", "REGIONS", "MarkerSet", "default_markerset", "load_markerset",
           "parse_markerset", "recognise_markerset", "save_markerset"]

#: Regions of Section 4.2 (upper face; lips and chin form the lower face).
REGIONS = ("upper", "lips", "chin")
#: Landmarks the Section 4.2 scaling measures (each: one marker or the mean of several).
LANDMARKS = ("eyelid_l", "eyelid_r", "forehead", "nose_tip", "mouth_corner_l",
             "mouth_corner_r", "chin", "cheek", "lip")
_FP = re.compile(r"^(\d{1,2})\.(\d{1,2})$")


@dataclass
class MarkerSet:
    """A marker-set description (labels are the C3D marker labels).

    ``axes`` is a 3×3 matrix whose rows are the face's +x (own left), +y (up) and +z (out of
    the face) in the capture's coordinates; ``pivot_guess`` is in capture coordinates.
    """

    name: str
    reference: list[str]
    feature_points: dict[str, str] = field(default_factory=dict)
    regions: dict[str, list[str]] = field(default_factory=dict)
    landmarks: dict[str, list[str]] = field(default_factory=dict)
    pivot_guess: np.ndarray | None = None
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))
    description: str = ""

    def region_of(self, label: str) -> str | None:
        """The region (``upper``/``lips``/``chin``) a marker belongs to, or None."""
        for region, labels in self.regions.items():
            if label in labels:
                return region
        return None

    def labels(self) -> set[str]:
        """Every marker label the set names (reference, feature points, regions,
        landmarks)."""
        out = set(self.reference) | set(self.feature_points)
        for group in (*self.regions.values(), *self.landmarks.values()):
            out.update(group)
        return out

    def to_json(self) -> dict:
        out: dict = {"name": self.name, "description": self.description,
                     "reference": self.reference,
                     "pivot_guess": None if self.pivot_guess is None
                     else [float(v) for v in self.pivot_guess],
                     "feature_points": self.feature_points, "regions": self.regions,
                     "landmarks": self.landmarks}
        if not np.allclose(self.axes, np.eye(3)):
            out["axes"] = {k: [float(v) for v in row]
                           for k, row in zip("xyz", self.axes, strict=True)}
        return out


def parse_markerset(obj: dict, path: str = "<markerset>") -> MarkerSet:
    """Validate a decoded marker-set JSON object."""
    def fail(msg: str) -> MarkerSetError:
        return MarkerSetError(msg, path=path)

    if not isinstance(obj, dict):
        raise fail("top level must be a JSON object")
    ref = obj.get("reference")
    if not isinstance(ref, list) or len(ref) < 3 or not all(isinstance(r, str) for r in ref):
        raise fail("'reference' must list at least three marker labels")
    if len(set(ref)) != len(ref):
        raise fail("'reference' names a marker twice")
    fps = obj.get("feature_points", {})
    if not isinstance(fps, dict):
        raise fail("'feature_points' must map marker labels to 'group.index' ids")
    for label, fp in fps.items():
        if not isinstance(fp, str) or not _FP.match(fp):
            raise fail(f"feature point {fp!r} of marker {label!r} is not 'group.index'")
    regions = obj.get("regions", {})
    if not isinstance(regions, dict) or any(r not in REGIONS for r in regions):
        raise fail(f"'regions' keys must be among {', '.join(REGIONS)}")
    for r, labels in regions.items():
        if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels):
            raise fail(f"region {r!r} must list marker labels")
    landmarks = obj.get("landmarks", {})
    if not isinstance(landmarks, dict) or any(k not in LANDMARKS for k in landmarks):
        raise fail(f"'landmarks' keys must be among {', '.join(LANDMARKS)}")
    for k, labels in landmarks.items():
        if not isinstance(labels, list) or not labels:
            raise fail(f"landmark {k!r} must list one or more marker labels")
    pivot = obj.get("pivot_guess")
    if pivot is not None:
        if not (isinstance(pivot, list) and len(pivot) == 3
                and all(isinstance(v, int | float) for v in pivot)):
            raise fail("'pivot_guess' must be null or [x, y, z]")
        pivot = np.asarray(pivot, dtype=np.float64)
    axes = np.eye(3)
    if "axes" in obj:
        a = obj["axes"]
        try:
            axes = np.array([a["x"], a["y"], a["z"]], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise fail("'axes' must give 'x', 'y', 'z' as 3-vectors") from exc
        if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6) \
                or np.linalg.det(axes) < 0:
            raise fail("'axes' must be a right-handed orthonormal basis")
    return MarkerSet(str(obj.get("name", Path(path).stem)), list(ref), dict(fps),
                     {k: list(v) for k, v in regions.items()},
                     {k: list(v) for k, v in landmarks.items()}, pivot, axes,
                     str(obj.get("description", "")))


def load_markerset(path: str | Path) -> MarkerSet:
    """Read a marker-set JSON file."""
    path = str(path)
    return parse_markerset(read_json(path, MarkerSetError), path)


def default_markerset(name: str) -> MarkerSet:
    """A shipped marker set: ``paper23`` or ``facial-sing``."""
    res = resources.files("mpeg4fa") / "data" / "markersets" / f"{name}.json"
    if name not in DEFAULTS or not res.is_file():
        raise MarkerSetError(f"no such file, nor a built-in marker set "
                             f"({', '.join(DEFAULTS)})", path=name)
    return parse_markerset(json.loads(res.read_text(encoding="utf-8")), f"{name}.json")


def recognise_markerset(labels: list[str]) -> MarkerSet | None:
    """The built-in marker set whose every label is among a capture's ``labels`` (the one
    naming the most markers if several are), or None."""
    present = set(labels)
    matches = [ms for ms in map(default_markerset, DEFAULTS) if ms.labels() <= present]
    return max(matches, key=lambda ms: len(ms.labels()), default=None)


#: Names of the shipped marker sets.
DEFAULTS = ("paper23", "facial-sing")


def save_markerset(ms: MarkerSet, path: str | Path) -> None:
    """Write a marker set as JSON."""
    Path(path).write_text(json.dumps(ms.to_json(), indent=2) + "\n", encoding="utf-8")
