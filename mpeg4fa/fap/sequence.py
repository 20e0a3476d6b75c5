"""FAP frames and sequences: the typed, numpy-backed currency of the whole package.

A :class:`FapSequence` holds ``n`` frames:

* ``values``  — ``(n, 68)`` low-level FAP values in FAPU (column ``k`` is FAP ``k + 1``);
  ``int32`` for integer data, ``float64`` when a source file carries decimal values
  (our choice, see ``docs/conformance.md``). Columns 0 and 1 (FAPs 1 and 2) stay 0: the
  high-level FAPs live in ``viseme`` and ``expression``.
* ``mask``    — ``(n, 68)`` bool, True where the FAP is transmitted in that frame.
* ``viseme``  — ``(n, 4)`` int32: viseme_select1, viseme_select2, viseme_blend, viseme_def.
* ``expression`` — ``(n, 6)`` int32: expression_select1, expression_intensity1,
  expression_select2, expression_intensity2, init_face, expression_def.
* ``frame_numbers`` — ``(n,)`` int64, the frame numbers as written in the source (0- or
  1-based, possibly with gaps); ``frame_rate`` in frames per second.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mpeg4fa.errors import FapRangeError, ParameterError, UnknownNameError
from mpeg4fa.fap.tables import (
    MAX_BLEND,
    MAX_INTENSITY,
    NUM_EXPRESSIONS,
    NUM_FAPS,
    NUM_VISEMES,
    QP,
)

__all__ = ["CODABLE_MAX", "EXPRESSION_FIELDS", "VE_CODABLE_MAX", "VISEME_FIELDS", "ClampReport",
           "ClampedValue", "ExpressionParams", "FapFrame", "FapSequence", "VisemeParams"]

VISEME_FIELDS: tuple[str, ...] = ("viseme_select1", "viseme_select2", "viseme_blend",
                                  "viseme_def")
EXPRESSION_FIELDS: tuple[str, ...] = ("expression_select1", "expression_intensity1",
                                      "expression_select2", "expression_intensity2",
                                      "init_face", "expression_def")

# Inclusive upper bound of every FAP 1/2 sub-field (§3.8, §9); lower bounds are 0.
_VISEME_MAX = (NUM_VISEMES - 1, NUM_VISEMES - 1, MAX_BLEND, 1)
_EXPRESSION_MAX = (NUM_EXPRESSIONS - 1, MAX_INTENSITY, NUM_EXPRESSIONS - 1, MAX_INTENSITY, 1, 1)
#: Sub-fields that are 1-bit flags (viseme_def; init_face, expression_def): a decoder reads
#: them as single bits, so even a file of decoded values holds only 0 or 1.
_VISEME_FLAGS = (False, False, False, True)
_EXPRESSION_FLAGS = (False, False, False, False, True, True)
#: Sub-fields scaled by fap_quant in the bitstream: viseme_blend, the two intensities.
_VISEME_SCALED = (False, False, True, False)
_EXPRESSION_SCALED = (False, True, False, True, False, False)

#: Largest magnitude of a low-level FAP the FBA bitstream can carry: the widest range a
#: 5-bit min/max code gives (31 · 60 quantised units, §3.4) times the FAP's QP (§4.6).
#: Our choice of "valid range" for low-level FAPs — the standard gives none.
CODABLE_MAX: np.ndarray = (31 * 60 * QP.astype(np.int64))
CODABLE_MAX.setflags(write=False)

#: Largest viseme_blend / expression intensity an FBA intra frame can carry: the symbol
#: range is 0..(63 + q/2)/q at fap_quant q and a symbol s reconstructs as s·q (§3.8, V-DEC
#: rule), so a decoder outputs up to q·((63 + q/2)/q) — 64 at q = 8, 75 at q = 25 — and
#: streams made from values 0..63 hold such reconstructions. Our encoder accepts this
#: range (and raises fap_quant for an intra period where it must); only P-frame drift of
#: a damaged or hand-made stream goes further, which files keep but no encoder input may.
VE_CODABLE_MAX: int = max(q * ((MAX_BLEND + q // 2) // q) for q in range(1, 32))


@dataclass(frozen=True)
class VisemeParams:
    """FAP 1 (§3.8): two visemes (0..14) and their blend (0..63, 63 = only ``select1``)."""

    select1: int = 0
    select2: int = 0
    blend: int = 0
    definition: int = 0

    def as_tuple(self) -> tuple[int, int, int, int]:
        return (self.select1, self.select2, self.blend, self.definition)


@dataclass(frozen=True)
class ExpressionParams:
    """FAP 2 (§3.8): two expressions (0..6) with intensities (0..63) and two flags."""

    select1: int = 0
    intensity1: int = 0
    select2: int = 0
    intensity2: int = 0
    init_face: int = 0
    definition: int = 0

    def as_tuple(self) -> tuple[int, int, int, int, int, int]:
        return (self.select1, self.intensity1, self.select2, self.intensity2, self.init_face,
                self.definition)


@dataclass
class FapFrame:
    """One frame: 68 values (FAPU) with their mask, and FAP 1/2 when masked."""

    values: np.ndarray
    mask: np.ndarray
    viseme: VisemeParams | None = None
    expression: ExpressionParams | None = None
    frame_number: int = 0

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values)
        self.mask = np.asarray(self.mask, dtype=bool)
        if self.values.shape != (NUM_FAPS,) or self.mask.shape != (NUM_FAPS,):
            raise ParameterError("FapFrame needs 68 values and a 68-entry mask")
        if self.mask[0] and self.viseme is None:
            self.viseme = VisemeParams()
        if self.mask[1] and self.expression is None:
            self.expression = ExpressionParams()

    @classmethod
    def from_dict(cls, faps: dict[int, float], *, viseme: VisemeParams | None = None,
                  expression: ExpressionParams | None = None,
                  frame_number: int = 0) -> FapFrame:
        """A frame from ``{fap_number: value}`` for low-level FAPs (3..68)."""
        values = np.zeros(NUM_FAPS, dtype=np.int32 if all(
            float(v).is_integer() for v in faps.values()) else np.float64)
        mask = np.zeros(NUM_FAPS, dtype=bool)
        for number, value in faps.items():
            if not 3 <= number <= NUM_FAPS:
                raise UnknownNameError(f"low-level FAP number {number} outside 3..68")
            values[number - 1] = value
            mask[number - 1] = True
        mask[0] = viseme is not None
        mask[1] = expression is not None
        return cls(values, mask, viseme, expression, frame_number)


@dataclass(init=False)
class FapSequence:
    """``n`` FAP frames at ``frame_rate`` fps, stored column-wise in numpy arrays:
    ``values`` (n, 68) int32 or float64 (FAPU), ``mask`` (n, 68) bool, ``viseme`` (n, 4)
    and ``expression`` (n, 6) int32 (the FAP 1 and 2 fields), ``frame_numbers`` (n,) int64
    (0, 1, … when not given)."""

    values: np.ndarray
    mask: np.ndarray
    viseme: np.ndarray
    expression: np.ndarray
    frame_rate: float
    frame_numbers: np.ndarray
    name: str
    meta: dict

    def __init__(self, values: ArrayLike, mask: ArrayLike, viseme: ArrayLike,
                 expression: ArrayLike, frame_rate: float = 25.0,
                 frame_numbers: ArrayLike | None = None, name: str = "",
                 meta: dict | None = None) -> None:
        # our own __init__ (not the dataclass's) so that the attribute is always an array
        # while the argument may be left out
        array = np.asarray(values)
        if array.dtype.kind in "iub":
            array = array.astype(np.int32, copy=False)
        else:
            array = array.astype(np.float64, copy=False)
        self.values = np.atleast_2d(array) if array.size else array.reshape(0, NUM_FAPS)
        n = self.values.shape[0]
        self.mask = np.asarray(mask, dtype=bool).reshape(n, NUM_FAPS)
        self.viseme = np.asarray(viseme, dtype=np.int32).reshape(n, 4)
        self.expression = np.asarray(expression, dtype=np.int32).reshape(n, 6)
        if self.values.shape != (n, NUM_FAPS):
            raise ParameterError(f"values must be (n, {NUM_FAPS}), got {self.values.shape}")
        self.frame_numbers = (np.arange(n, dtype=np.int64) if frame_numbers is None else
                              np.asarray(frame_numbers, dtype=np.int64).reshape(n))
        self.frame_rate = float(frame_rate)
        self.name = name
        self.meta = {} if meta is None else meta

    # -- construction -------------------------------------------------------------------
    @classmethod
    def empty(cls, n: int, frame_rate: float = 25.0, *, dtype: type = np.int32,
              name: str = "") -> FapSequence:
        """``n`` frames with every FAP unmasked and zero."""
        return cls(np.zeros((n, NUM_FAPS), dtype=dtype), np.zeros((n, NUM_FAPS), dtype=bool),
                   np.zeros((n, 4), dtype=np.int32), np.zeros((n, 6), dtype=np.int32),
                   frame_rate, np.arange(n, dtype=np.int64), name)

    @classmethod
    def from_frames(cls, frames: Iterable[FapFrame], frame_rate: float = 25.0, *,
                    name: str = "") -> FapSequence:
        """Stack frames into a sequence (decimal values anywhere make it float64)."""
        frames = list(frames)
        decimal = any(f.values.dtype.kind == "f" for f in frames)
        seq = cls.empty(len(frames), frame_rate, dtype=np.float64 if decimal else np.int32,
                        name=name)
        for i, f in enumerate(frames):
            seq.values[i] = f.values
            seq.mask[i] = f.mask
            if f.viseme is not None:
                seq.viseme[i] = f.viseme.as_tuple()
            if f.expression is not None:
                seq.expression[i] = f.expression.as_tuple()
            seq.frame_numbers[i] = f.frame_number
        return seq

    # -- access ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.values.shape[0]

    def __getitem__(self, i: int) -> FapFrame:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} outside 0..{len(self) - 1}")
        return FapFrame(
            self.values[i].copy(), self.mask[i].copy(),
            VisemeParams(*map(int, self.viseme[i])) if self.mask[i, 0] else None,
            ExpressionParams(*map(int, self.expression[i])) if self.mask[i, 1] else None,
            int(self.frame_numbers[i]))

    def __iter__(self) -> Iterator[FapFrame]:
        for i in range(len(self)):
            yield self[i]

    def slice(self, start: int, stop: int) -> FapSequence:
        """Frames ``start:stop`` as a new sequence (arrays copied)."""
        return FapSequence(self.values[start:stop].copy(), self.mask[start:stop].copy(),
                           self.viseme[start:stop].copy(), self.expression[start:stop].copy(),
                           self.frame_rate, self.frame_numbers[start:stop].copy(), self.name,
                           dict(self.meta))

    def copy(self) -> FapSequence:
        return self.slice(0, len(self))

    @property
    def is_decimal(self) -> bool:
        """True when values are stored as float64 (a source with decimal values)."""
        return self.values.dtype.kind == "f"

    @property
    def timestamps(self) -> np.ndarray:
        """Presentation time of each frame in seconds, from its frame number."""
        first = self.frame_numbers[0] if len(self) else 0
        return (self.frame_numbers - first) / self.frame_rate

    @property
    def duration(self) -> float:
        """Duration in seconds: the span of the frame numbers plus one frame."""
        if not len(self):
            return 0.0
        return float(self.frame_numbers[-1] - self.frame_numbers[0] + 1) / self.frame_rate

    def faps_used(self) -> list[int]:
        """FAP numbers (1..68) masked in at least one frame."""
        return [int(k) + 1 for k in np.flatnonzero(self.mask.any(axis=0))]

    def masked_values(self) -> np.ndarray:
        """``values`` with unmasked entries set to 0 (a copy)."""
        return np.where(self.mask, self.values, 0)

    def equals(self, other: FapSequence, *, frame_numbers: bool = True) -> bool:
        """Value identity of the transmitted data (masked values, high-level fields, masks)."""
        if len(self) != len(other) or not np.array_equal(self.mask, other.mask):
            return False
        if not np.array_equal(self.masked_values(), other.masked_values()):
            return False
        vm, em = self.mask[:, :1], self.mask[:, 1:2]
        if not np.array_equal(np.where(vm, self.viseme, 0), np.where(vm, other.viseme, 0)):
            return False
        if not np.array_equal(np.where(em, self.expression, 0),
                              np.where(em, other.expression, 0)):
            return False
        return not frame_numbers or np.array_equal(self.frame_numbers, other.frame_numbers)

    # -- validation -----------------------------------------------------------------------
    def validate(self, *, codable: bool = True) -> FapSequence:
        """Check every masked value; raise :class:`FapRangeError` naming frame and FAP.

        Always: finite low-level values, 0/1 flags, increasing frame numbers, a positive
        frame rate. With ``codable`` (what an encoder takes): viseme and expression selects
        within their tables, blend/intensities within 0..:data:`VE_CODABLE_MAX` and low-level
        FAPs within :data:`CODABLE_MAX`. Without it (what ``.fap`` files take): any 32-bit
        integer for the other FAP 1/2 sub-fields and any finite low-level value, because a
        decoder outputs what the stream says (docs/formats/fba.md, "Decoded values").
        """
        for col, fields in ((0, VISEME_FIELDS), (1, EXPRESSION_FIELDS)):
            data = self.viseme if col == 0 else self.expression
            lo, hi = self.high_level_limits(col, codable=codable)
            bad = self.mask[:, col:col + 1] & ((data < lo) | (data > hi))
            if bad.any():
                frame, sub = map(int, np.argwhere(bad)[0])
                raise FapRangeError(f"value {int(data[frame, sub])} outside "
                                    f"{int(lo[sub])}..{int(hi[sub])}",
                                    frame=frame, fap=col + 1, field=fields[sub],
                                    value=float(data[frame, sub]))
        low = self.values[:, 2:]
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(low.astype(np.float64))
            if codable:
                bad |= np.abs(low) > CODABLE_MAX[2:]
            bad &= self.mask[:, 2:]
        if bad.any():
            frame, k = map(int, np.argwhere(bad)[0])
            v = self.values[frame, k + 2]
            raise FapRangeError(
                f"value {v} outside ±{int(CODABLE_MAX[k + 2])} (the codable range)",
                frame=frame, fap=k + 3, value=float(v))
        if len(self) > 1 and np.any(np.diff(self.frame_numbers) <= 0):
            frame = int(np.flatnonzero(np.diff(self.frame_numbers) <= 0)[0]) + 1
            raise FapRangeError("frame numbers must increase", frame=frame)
        if not self.frame_rate > 0:
            raise FapRangeError(f"frame rate {self.frame_rate} must be positive")
        return self

    @staticmethod
    def high_level_limits(col: int, *, codable: bool = True,
                          scaled_max: int = VE_CODABLE_MAX) -> tuple[np.ndarray, np.ndarray]:
        """Inclusive (lo, hi) of the sub-fields of FAP ``col + 1`` (0: viseme, 1: expression).

        ``codable``: selects within their tables, blend/intensities 0..``scaled_max``;
        else flags 0..1 and every other sub-field any 32-bit integer."""
        maxima, flags, scaled = ((_VISEME_MAX, _VISEME_FLAGS, _VISEME_SCALED) if col == 0 else
                                 (_EXPRESSION_MAX, _EXPRESSION_FLAGS, _EXPRESSION_SCALED))
        is_flag, is_scaled = np.array(flags), np.array(scaled)
        if codable:
            return (np.zeros(len(maxima), np.int64),
                    np.where(is_scaled, scaled_max, np.array(maxima, np.int64)))
        return (np.where(is_flag, 0, -2**31), np.where(is_flag, 1, 2**31 - 1))

    def clamped(self, *, scaled_max: int = VE_CODABLE_MAX) -> tuple[FapSequence, ClampReport]:
        """A copy with every masked value moved into the codable range (see :meth:`validate`;
        ``scaled_max`` bounds blend/intensities, e.g. 63 for the raw stream's 6 bits), and
        the report of what moved. Non-finite low-level values are not clamped (they stay
        an error)."""
        out = self.copy()
        changes: list[ClampedValue] = []
        for col, fields in ((0, VISEME_FIELDS), (1, EXPRESSION_FIELDS)):
            data = out.viseme if col == 0 else out.expression
            lo, hi = self.high_level_limits(col, scaled_max=scaled_max)
            new = np.clip(data, lo, hi)
            moved = out.mask[:, col:col + 1] & (new != data)
            for frame, sub in np.argwhere(moved):
                changes.append(ClampedValue(int(frame), col + 1, fields[sub],
                                            float(data[frame, sub]), float(new[frame, sub])))
            data[moved] = new[moved]
        low = out.values[:, 2:]
        limit = CODABLE_MAX[2:].astype(low.dtype)
        new = np.clip(low, -limit, limit)
        moved = out.mask[:, 2:] & (new != low) & np.isfinite(low)
        for frame, k in np.argwhere(moved):
            changes.append(ClampedValue(int(frame), int(k) + 3, None, float(low[frame, k]),
                                        float(new[frame, k])))
        low[moved] = new[moved]
        changes.sort(key=lambda c: (c.frame, c.fap, c.field or ""))
        return out, ClampReport(changes)


@dataclass(frozen=True)
class ClampedValue:
    """One value :meth:`FapSequence.clamped` moved: frame index, FAP number, FAP 1/2
    sub-field (None for low-level FAPs), the value given and the value coded (FAPU)."""

    frame: int
    fap: int
    field: str | None
    value: float
    clamped: float


@dataclass
class ClampReport:
    """What ``--clamp`` changed, in frame order."""

    values: list[ClampedValue] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.values)

    @property
    def frames(self) -> list[int]:
        return sorted({c.frame for c in self.values})

    @property
    def faps(self) -> list[int]:
        return sorted({c.fap for c in self.values})

    def summary(self, limit: int = 5) -> str:
        """One line: how many values in how many frames, which FAPs, the first few."""
        if not self.values:
            return "no value needed clamping"
        first = ", ".join(
            f"frame {c.frame} FAP {c.fap}{' ' + c.field if c.field else ''} "
            f"{c.value:g}->{c.clamped:g}" for c in self.values[:limit])
        more = f", ... ({len(self.values) - limit} more)" if len(self.values) > limit else ""
        return (f"clamped {len(self.values)} value(s) in {len(self.frames)} frame(s) "
                f"(frames {_ranges(self.frames)}; FAPs {', '.join(map(str, self.faps))}): "
                f"{first}{more}")


def _ranges(numbers: list[int]) -> str:
    """``[1, 2, 3, 7]`` → ``"1-3, 7"``."""
    parts: list[tuple[int, int]] = []
    for n in numbers:
        if parts and parts[-1][1] == n - 1:
            parts[-1] = (parts[-1][0], n)
        else:
            parts.append((n, n))
    return ", ".join(f"{a}-{b}" if a != b else str(a) for a, b in parts)
