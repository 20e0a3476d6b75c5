"""The 84 MPEG-4 feature points (FDP groups 2–11; facts §8) and a container for their positions.

Group sizes are 14, 14, 6, 4, 4, 1, 10, 15, 10, 6 (Visage ``groupSizes``). Names come from
§8.1; 37 points have no name in any source we could reach (§8.2, ``named=False``): for them
``name`` is only the region they belong to, our choice.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import ParameterError, UnknownNameError

__all__ = ["FEATURE_POINTS", "GROUP_REGIONS", "GROUP_SIZES", "LABELS", "NUM_FEATURE_POINTS",
           "FeaturePointInfo", "FeaturePoints", "feature_point", "point_index"]

#: Number of points per group, groups 2..11 (§8).
GROUP_SIZES: dict[int, int] = {2: 14, 3: 14, 4: 6, 5: 4, 6: 4, 7: 1, 8: 10, 9: 15, 10: 10, 11: 6}

#: What each group covers (our short names, used as the ``region`` of its points).
GROUP_REGIONS: dict[int, str] = {
    2: "jaw and inner lips", 3: "eyes", 4: "eyebrows", 5: "cheeks", 6: "tongue",
    7: "head", 8: "outer lips", 9: "nose", 10: "ears", 11: "head outline",
}

# §8.1: label -> (name, FAPs that drive it).
_NAMED: dict[str, tuple[str, tuple[int, ...]]] = {
    "2.1": ("bottom of the chin (jaw)", (3, 14, 15)),
    "2.2": ("middle of the inner upper lip", (4, 17)),
    "2.3": ("middle of the inner lower lip", (5, 16)),
    "2.4": ("left corner of the inner lip", (6, 12)),
    "2.5": ("right corner of the inner lip", (7, 13)),
    "2.6": ("inner upper lip, left midway point", (8,)),
    "2.7": ("inner upper lip, right midway point", (9,)),
    "2.8": ("inner lower lip, left midway point", (10,)),
    "2.9": ("inner lower lip, right midway point", (11,)),
    "2.10": ("chin", (18,)),
    "3.1": ("left upper eyelid", (19,)),
    "3.2": ("right upper eyelid", (20,)),
    "3.3": ("left lower eyelid", (21,)),
    "3.4": ("right lower eyelid", (22,)),
    "3.5": ("left pupil centre", (23, 25, 27, 29)),
    "3.6": ("right pupil centre", (24, 26, 28, 30)),
    "4.1": ("inner end of the left eyebrow", (31, 37)),
    "4.2": ("inner end of the right eyebrow", (32, 38)),
    "4.3": ("middle of the left eyebrow", (33,)),
    "4.4": ("middle of the right eyebrow", (34,)),
    "4.5": ("outer end of the left eyebrow", (35,)),
    "4.6": ("outer end of the right eyebrow", (36,)),
    "5.1": ("left cheek", (39,)),
    "5.2": ("right cheek", (40,)),
    "5.3": ("left cheekbone", (41,)),
    "5.4": ("right cheekbone", (42,)),
    "6.1": ("tongue tip", (43, 44, 45)),
    "6.2": ("tongue centre", (46,)),
    "6.3": ("left side of the tongue", (47,)),
    "6.4": ("right side of the tongue", (47,)),
    "7.1": ("top of the spine (head rotation centre)", (48, 49, 50)),
    "8.1": ("middle of the outer upper lip", (51,)),
    "8.2": ("middle of the outer lower lip", (52,)),
    "8.3": ("left corner of the outer lip", (53, 59)),
    "8.4": ("right corner of the outer lip", (54, 60)),
    "8.5": ("outer upper lip, left midway point", (55,)),
    "8.6": ("outer upper lip, right midway point", (56,)),
    "8.7": ("outer lower lip, left midway point", (57,)),
    "8.8": ("outer lower lip, right midway point", (58,)),
    "9.1": ("left nostril", (61,)),
    "9.2": ("right nostril", (62,)),
    "9.3": ("nose tip", (63, 64)),
    "9.15": ("bottom of the nose (FAPU reference)", ()),
    "10.1": ("top of the left ear", (65,)),
    "10.2": ("top of the right ear", (66,)),
    "10.3": ("left ear", (67,)),
    "10.4": ("right ear", (68,)),
}


@dataclass(frozen=True)
class FeaturePointInfo:
    """One feature point: ``group.index`` label, name, region; ``named`` is False where no
    source gives its name (§8.2)."""

    group: int
    index: int
    name: str
    region: str
    named: bool
    faps: tuple[int, ...]

    @property
    def label(self) -> str:
        return f"{self.group}.{self.index}"


def _build() -> tuple[FeaturePointInfo, ...]:
    points = []
    for group, size in GROUP_SIZES.items():
        for index in range(1, size + 1):
            label = f"{group}.{index}"
            name, faps = _NAMED.get(label, (None, ()))
            points.append(FeaturePointInfo(group, index, name or f"({GROUP_REGIONS[group]})",
                                           GROUP_REGIONS[group], name is not None, faps))
    return tuple(points)


#: The 84 feature points in group/index order.
FEATURE_POINTS: tuple[FeaturePointInfo, ...] = _build()
LABELS: tuple[str, ...] = tuple(p.label for p in FEATURE_POINTS)
_INDEX = {label: i for i, label in enumerate(LABELS)}
NUM_FEATURE_POINTS = len(FEATURE_POINTS)  # 84


def point_index(label: str) -> int:
    """Row of feature point ``label`` ("group.index") in :data:`FEATURE_POINTS`."""
    try:
        return _INDEX[label]
    except KeyError:
        raise UnknownNameError(f"unknown feature point {label!r}") from None


def feature_point(label: str) -> FeaturePointInfo:
    """The table entry of feature point ``label``."""
    return FEATURE_POINTS[point_index(label)]


class FeaturePoints:
    """Positions of (some of) the 84 feature points, in model units (mm for our heads).

    ``positions`` is ``(84, 3)`` float64; ``defined`` marks the points that have a position.
    """

    def __init__(self, positions: np.ndarray | None = None,
                 defined: np.ndarray | None = None) -> None:
        self.positions = (np.zeros((NUM_FEATURE_POINTS, 3)) if positions is None
                          else np.array(positions, dtype=np.float64).reshape(-1, 3))
        if self.positions.shape != (NUM_FEATURE_POINTS, 3):
            raise ParameterError(f"positions must be ({NUM_FEATURE_POINTS}, 3)")
        self.defined = (np.zeros(NUM_FEATURE_POINTS, dtype=bool) if defined is None
                        else np.asarray(defined, dtype=bool).copy())

    @classmethod
    def from_mapping(cls, points: Mapping[str, Iterable[float]]) -> FeaturePoints:
        """From ``{"g.i": (x, y, z)}``; 2-D points get z = 0."""
        fp = cls()
        for label, xyz in points.items():
            fp[label] = xyz
        return fp

    def __setitem__(self, label: str, xyz: Iterable[float]) -> None:
        v = np.asarray(list(xyz), dtype=np.float64)
        if v.shape not in ((2,), (3,)):
            raise ParameterError(f"feature point {label}: need 2 or 3 coordinates")
        i = point_index(label)
        self.positions[i] = 0.0
        self.positions[i, :v.size] = v
        self.defined[i] = True

    def __getitem__(self, label: str) -> np.ndarray:
        i = point_index(label)
        if not self.defined[i]:
            raise UnknownNameError(f"feature point {label} has no position")
        return self.positions[i]

    def __contains__(self, label: object) -> bool:
        return isinstance(label, str) and label in _INDEX and bool(self.defined[_INDEX[label]])

    def __iter__(self) -> Iterator[str]:
        return (LABELS[i] for i in np.flatnonzero(self.defined))

    def __len__(self) -> int:
        return int(self.defined.sum())

    def as_dict(self) -> dict[str, list[float]]:
        """``{"g.i": [x, y, z]}`` for the defined points."""
        return {label: self.positions[_INDEX[label]].tolist() for label in self}
