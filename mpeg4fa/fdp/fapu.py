"""Face animation parameter units (FAPU, facts §7) and FAP value ↔ displacement.

A FAPU is 1/1024 of a distance measured on the neutral face (AU, the angle unit, is
1e-5 rad). A low-level translational FAP moves its feature point by
``value × unit size`` along its positive direction (tables.FapInfo.axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import ParameterError, UnknownNameError
from mpeg4fa.fap.tables import FAPS, NUM_FAPS
from mpeg4fa.fdp.points import FeaturePoints

__all__ = ["ANGLE_UNIT", "FAPU_DIVISOR", "Fapu"]

#: One angle unit in radians (§7).
ANGLE_UNIT = 1e-5
#: A distance FAPU is the neutral-face distance divided by this (§7).
FAPU_DIVISOR = 1024.0


@dataclass(frozen=True)
class Fapu:
    """The five neutral-face distances (model units, e.g. mm); unit sizes are these / 1024.

    ``irisd0`` iris diameter (3.1.y − 3.3.y), ``es0`` eye separation (3.5.x − 3.6.x),
    ``ens0`` eye–nose separation (3.5.y − 9.15.y), ``mns0`` mouth–nose separation
    (9.15.y − 2.2.y), ``mw0`` mouth width (8.3.x − 8.4.x) — the definitions of §7.
    """

    irisd0: float
    es0: float
    ens0: float
    mns0: float
    mw0: float

    @classmethod
    def from_feature_points(cls, fp: FeaturePoints) -> Fapu:
        """Measure the FAPU on a neutral face; raises ValueError naming a missing point or a
        non-positive distance."""
        need = ("3.1", "3.3", "3.5", "3.6", "9.15", "2.2", "8.3", "8.4")
        missing = [p for p in need if p not in fp]
        if missing:
            raise ParameterError(f"FAPU need feature points {', '.join(missing)}")
        d = {
            "irisd0": fp["3.1"][1] - fp["3.3"][1],
            "es0": fp["3.5"][0] - fp["3.6"][0],
            "ens0": fp["3.5"][1] - fp["9.15"][1],
            "mns0": fp["9.15"][1] - fp["2.2"][1],
            "mw0": fp["8.3"][0] - fp["8.4"][0],
        }
        bad = [k for k, v in d.items() if not v > 0]
        if bad:
            raise ParameterError(f"non-positive neutral-face distance(s) {', '.join(bad)}: "
                             "check the axes (+x = face's left, +y = up) and the points")
        return cls(**{k: float(v) for k, v in d.items()})

    def unit(self, name: str) -> float:
        """Size of one unit ``name`` ("IRISD", "ES", "ENS", "MNS", "MW" in model units;
        "AU" in radians)."""
        if name == "AU":
            return ANGLE_UNIT
        try:
            return getattr(self, name.lower() + "0") / FAPU_DIVISOR
        except AttributeError:
            raise UnknownNameError(f"unknown FAPU {name!r}") from None

    def as_dict(self) -> dict[str, float]:
        """Distances and unit sizes, JSON-ready."""
        out = {k: getattr(self, k) for k in ("irisd0", "es0", "ens0", "mns0", "mw0")}
        out.update({n: self.unit(n) for n in ("IRISD", "ES", "ENS", "MNS", "MW", "AU")})
        return out

    def unit_sizes(self) -> np.ndarray:
        """``(68,)`` size of one unit of each FAP (model units, radians for AU, 0 for FAP 1/2)."""
        return np.array([self.unit(f.unit) if f.unit else 0.0 for f in FAPS])

    def displacement_matrix(self) -> np.ndarray:
        """``(68, 3)``: the feature-point displacement (model units) of one unit of each FAP.

        Rows are zero for FAPs that are not translations (FAP 1/2, rotations in AU, pupil
        dilation): those act through rotations or scaling, not a displacement vector.
        """
        m = np.zeros((NUM_FAPS, 3))
        for k, f in enumerate(FAPS):
            if f.axis is not None and f.unit is not None:
                m[k] = np.asarray(f.axis) * self.unit(f.unit)
        return m

    def displacement(self, fap: int, value: float) -> np.ndarray:
        """Displacement (3,) in model units of FAP number ``fap`` at ``value`` FAPU."""
        return self.displacement_matrix()[fap - 1] * value

    def fap_value(self, fap: int, displacement: np.ndarray) -> float:
        """The FAP value (FAPU) whose displacement best matches ``displacement``: its
        projection on the FAP's axis, divided by the unit size."""
        info = FAPS[fap - 1]
        if info.axis is None or info.unit is None:
            raise ParameterError(f"FAP {fap} ({info.name}) is not a translation")
        return float(np.dot(np.asarray(info.axis), displacement) / self.unit(info.unit))
