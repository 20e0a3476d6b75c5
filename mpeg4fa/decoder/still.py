"""One FAP frame from textual assignments, for still pictures.

Accepted items (case-insensitive names):

* ``viseme=10`` or ``viseme=aa`` — FAP 1 with only that viseme (blend 63);
  ``viseme=10,2:20`` — viseme_select1 = 10, viseme_select2 = 2, viseme_blend = 20;
* ``expression=joy:40`` — FAP 2, expression_select1 with intensity 40 (default 63);
  ``expression=joy:40,surprise:20`` adds the second expression;
* ``3=200`` or ``open_jaw=200`` — a low-level FAP (number 3..68 or name) in FAPU.
"""

from __future__ import annotations

from collections.abc import Iterable

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, expression_number, fap_info, viseme_number

__all__ = ["frame_from_assignments"]


def _int(text: str, what: str, item: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise FapRangeError(f"{what} must be an integer in {item!r}") from None


def _viseme(spec: str, item: str) -> VisemeParams:
    first, _, rest = spec.partition(",")
    try:
        v1 = viseme_number(first.strip())
        if not rest:
            return VisemeParams(v1, v1, MAX_BLEND)
        second, _, blend = rest.partition(":")
        v2 = viseme_number(second.strip())
    except KeyError as exc:
        raise FapRangeError(f"{exc.args[0]} in {item!r}", fap=1) from None
    b = _int(blend, "viseme_blend", item) if blend else MAX_BLEND // 2
    if not 0 <= b <= MAX_BLEND:
        raise FapRangeError(f"viseme_blend {b} outside 0..{MAX_BLEND}", fap=1,
                            field="viseme_blend")
    return VisemeParams(v1, v2, b)


def _expression(spec: str, item: str) -> ExpressionParams:
    parts = [p.strip() for p in spec.split(",")]
    if len(parts) > 2:
        raise FapRangeError(f"at most two expressions in {item!r}", fap=2)
    pairs = []
    for part in parts:
        name, _, intensity = part.partition(":")
        try:
            number = expression_number(name.strip())
        except KeyError as exc:
            raise FapRangeError(f"{exc.args[0]} in {item!r}", fap=2) from None
        level = _int(intensity, "expression intensity", item) if intensity else MAX_INTENSITY
        if not 0 <= level <= MAX_INTENSITY:
            raise FapRangeError(f"intensity {level} outside 0..{MAX_INTENSITY}", fap=2,
                                field="expression_intensity")
        pairs.append((number, level))
    (e1, i1), (e2, i2) = pairs[0], pairs[1] if len(pairs) == 2 else (0, 0)
    return ExpressionParams(e1, i1, e2, i2)


def frame_from_assignments(items: Iterable[str]) -> FapFrame:
    """A :class:`FapFrame` from items like ``"viseme=10"``, ``"expression=joy:40"``,
    ``"3=200"``; :class:`FapRangeError` names the bad item."""
    low: dict[int, float] = {}
    viseme = expression = None
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip().lower()
        if not sep or not value.strip():
            raise FapRangeError(f"expected NAME=VALUE, got {item!r}")
        if key in ("viseme", "1"):
            viseme = _viseme(value, item)
        elif key in ("expression", "2"):
            expression = _expression(value, item)
        else:
            try:
                number = fap_info(key).number
            except KeyError as exc:
                raise FapRangeError(f"{exc.args[0]} in {item!r}") from None
            try:
                low[number] = float(value)
            except ValueError:
                raise FapRangeError(f"FAP value must be a number in {item!r}",
                                    fap=number) from None
    frame = FapFrame.from_dict(low, viseme=viseme, expression=expression)
    FapSequence.from_frames([frame]).validate()
    return frame
