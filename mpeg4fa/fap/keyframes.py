"""High-level FAPs as low-level key frames: the 14 visemes and 6 expressions (our tables).

The standard defines what FAP 1 and FAP 2 select (facts §9) but the low-level shape of each
viseme and expression is left to the decoder; these key frames are our choice
(docs/conformance.md). Values are FAPU at full strength (expression intensity 63).

* Visemes, and the mouth part of each expression, are built from mouth parameters by
  :func:`mouth_shape`, so that inner and outer lip contours always move consistently (no
  crossing contours).
* Expressions follow Ekman's action units (brows, lids, cheeks, nose on top of the mouth
  shape); their sizes are the largest that leave every triangle of the default head unfolded.
* ``low_level_from_high`` folds FAP 1 and FAP 2 into a 68-vector: the viseme blend
  ``b/63·V1 + (1 − b/63)·V2`` (§9.3) plus ``Σ intensity_k/63 · E_k`` (expression offsets).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.keyframe_file import KeyFrameFile
from mpeg4fa.fap.sequence import ExpressionParams, VisemeParams
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, NUM_EXPRESSIONS, NUM_FAPS, NUM_VISEMES

__all__ = ["EXPRESSION_KEYFRAMES", "VISEME_KEYFRAMES", "expression_vector", "low_level_from_high",
           "mouth_shape", "viseme_vector"]


def _vector(values: dict[int, float]) -> np.ndarray:
    v = np.zeros(NUM_FAPS)
    for fap, x in values.items():
        v[fap - 1] = x
    return v


def mouth_shape(jaw: float = 0, upper: float = 0, lower: float = 0, width: float = 0,
                protrude: float = 0, corners_up: float = 0, lower_back: float = 0,
                rounding: float = 0, tongue_up: float = 0, tongue_out: float = 0
                ) -> np.ndarray:
    """A 68-vector of lip and jaw FAPs from mouth parameters (FAPU).

    ``jaw`` opens the jaw (FAP 3; the lower lip rides with it), ``upper`` lifts the upper lip,
    ``lower`` lowers the lower lip further than the jaw (negative presses it up), ``width``
    stretches the corners outwards (negative rounds the mouth), ``protrude`` pushes both lips
    forward, ``corners_up`` raises the corners, ``lower_back`` pulls the lower lip back (FF).
    ``rounding`` (0..1) opens the midway points nearly as far as the middle, so that the
    opening is an oval rather than a slit (rounded vowels; a circle is 0.87 high at half
    its half-width). ``tongue_up`` raises the tongue tip (FAP 44, MNS: the jaw value brings
    it back to the upper teeth), ``tongue_out`` pushes it forward (FAP 45, MW).
    """
    inner = 0.7 + 0.2 * rounding
    outer = 0.75 + 0.15 * rounding
    return _vector({
        3: jaw,
        4: -upper, 8: -inner * upper, 9: -inner * upper,
        51: -0.9 * upper, 55: -outer * upper, 56: -outer * upper,
        5: -lower, 10: -inner * lower, 11: -inner * lower,
        52: -0.9 * lower, 57: -outer * lower, 58: -outer * lower,
        6: width, 7: width, 53: width, 54: width,
        12: corners_up, 13: corners_up, 59: corners_up, 60: corners_up,
        16: protrude - lower_back, 17: protrude,
        44: tongue_up, 45: tongue_out,
    })


#: (number, name) → mouth parameters; numbering as tables.VISEMES.
_VISEME_PARAMS: dict[int, dict[str, float]] = {
    0: {},
    1: dict(width=-30, protrude=80),                                         # PP: lips pressed
    2: dict(jaw=120, upper=210, lower=-90, width=-20, lower_back=220),      # FF: lip to teeth
    3: dict(jaw=170, upper=50, lower=30, width=15, tongue_up=170,            # TH: tip
            tongue_out=110),                                                 # between teeth
    4: dict(jaw=200, upper=45, lower=35, width=35, tongue_up=200),           # DD: tip up
    5: dict(jaw=270, upper=55, lower=35, width=25),                          # kk
    6: dict(jaw=100, upper=160, lower=130, width=-120, protrude=280,        # CH: protruded,
            rounding=0.6),                                                   # teeth close
    7: dict(jaw=50, upper=110, lower=90, width=100, corners_up=20),          # SS: spread
    8: dict(jaw=210, upper=35, lower=25, width=25, tongue_up=210),           # nn: tip up
    9: dict(jaw=180, upper=70, lower=45, width=-90, protrude=160, rounding=0.5),  # RR
    10: dict(jaw=680, upper=90, lower=70, width=30),                         # aa: wide open
    11: dict(jaw=400, upper=90, lower=55, width=100),                        # E: spread
    12: dict(jaw=260, upper=80, lower=45, width=120, corners_up=40),        # ih: spread, small
    13: dict(jaw=520, upper=110, lower=70, width=-180, protrude=220,        # oh: round, open
             rounding=1),
    14: dict(jaw=220, upper=120, lower=90, width=-190, protrude=320,        # ou: round, small
             rounding=1),
}

#: (15, 68) viseme key frames; row 0 is silence (all zero).
VISEME_KEYFRAMES: np.ndarray = np.stack([mouth_shape(**_VISEME_PARAMS[n])
                                         for n in range(NUM_VISEMES)])
VISEME_KEYFRAMES.setflags(write=False)


def _sym(left: int, value: float) -> dict[int, float]:
    """A left FAP and its right partner (the next number) with the same value."""
    return {left: value, left + 1: value}


#: Mouth part of each expression, as :func:`mouth_shape` parameters (consistent contours).
_EXPRESSION_MOUTHS: dict[int, dict[str, float]] = {
    0: {},
    1: dict(jaw=100, upper=80, lower=40, width=80, corners_up=330),          # joy
    2: dict(lower=-60, corners_up=-180),                                     # sadness
    3: dict(upper=-60, lower=-60, corners_up=-160),                          # anger: pressed
    4: dict(jaw=150, upper=40, lower=120, width=60, corners_up=-60),         # fear: stretched
    5: dict(jaw=60, lower=-40, corners_up=-120),                             # disgust
    6: dict(jaw=300, upper=100, lower=200, protrude=60),                     # surprise
}

#: The rest of each expression: brows, lids, cheeks, nose, outer corners (FAP → FAPU).
_EXPRESSIONS: dict[int, dict[int, float]] = {
    0: {},
    1: {  # joy: corners up and back, cheeks raised, lower lids pushed up
        **_sym(59, 360), **_sym(41, 300), **_sym(21, 250), **_sym(31, 30),
        **_sym(33, 30), **_sym(35, 20)},
    2: {  # sadness: inner brows up and together, lids drooping, corners down, chin raised
        **_sym(31, 170), **_sym(33, 45), **_sym(35, -70), **_sym(37, 25), **_sym(19, 300),
        **_sym(59, -200), 18: 150, 16: 60},
    3: {  # anger: brows down and together, lids narrowed, lips pressed, nostrils flared
        **_sym(31, -150), **_sym(33, -100), **_sym(35, -25), **_sym(37, 30), **_sym(19, 120),
        **_sym(21, 250), **_sym(61, 150), **_sym(59, -180), 18: 120},
    4: {  # fear: brows up and together, upper lids raised
        **_sym(31, 140), **_sym(33, 90), **_sym(35, 40), **_sym(37, 25), **_sym(19, -600),
        **_sym(21, 80)},
    5: {  # disgust: upper lip raised (more on the face's left), nose wrinkled, brows lowered
        4: -200, 51: -240, 8: -220, 9: -150, 55: -260, 56: -180, 63: 200, 61: 120, 62: 90,
        41: 250, 42: 180, **_sym(31, -140), **_sym(33, -105), **_sym(35, -40), **_sym(37, 20),
        **_sym(21, 220), **_sym(59, -150), 52: 60, 16: 80},
    6: {  # surprise: brows high, lids wide open, lips pushed out
        **_sym(31, 115), **_sym(33, 130), **_sym(35, 100), **_sym(19, -650), **_sym(21, -60)},
}


def _expression(n: int) -> np.ndarray:
    """Expression ``n`` at full intensity: the mouth shape, then the other FAPs, which replace
    the mouth shape's value where both set one (the outer corners, the asymmetric lip)."""
    v = mouth_shape(**_EXPRESSION_MOUTHS[n])
    for fap, x in _EXPRESSIONS[n].items():
        v[fap - 1] = x
    return v


#: (7, 68) expression offsets at full intensity; row 0 (neutral) is zero.
EXPRESSION_KEYFRAMES: np.ndarray = np.stack([_expression(n) for n in range(NUM_EXPRESSIONS)])
EXPRESSION_KEYFRAMES.setflags(write=False)


#: The built-in (viseme, expression) tables.
KeyTables = tuple[np.ndarray, np.ndarray]


def key_tables(keys: KeyFrameFile | None = None) -> KeyTables:
    """The viseme (15, 68) and expression (7, 68) key frames: the built-in tables with the
    rows a key-frame file gives replaced (rows it lacks stay built-in)."""
    if keys is None:
        return VISEME_KEYFRAMES, EXPRESSION_KEYFRAMES
    vis, expr = VISEME_KEYFRAMES.copy(), EXPRESSION_KEYFRAMES.copy()
    for n, row in keys.rows("viseme").items():
        vis[n] = row
    for n, row in keys.rows("expression").items():
        expr[n] = row
    vis.setflags(write=False)
    expr.setflags(write=False)
    return vis, expr


def _check(value: int, top: int, fap: int, name: str) -> None:
    if not 0 <= value <= top:
        raise FapRangeError(f"value {value} outside 0..{top}", fap=fap, field=name,
                            value=float(value))


def _weight(value: int, top: int) -> float:
    """``value / top`` clamped to 0..1 (blend and intensities, §9.3)."""
    return min(max(value / top, 0.0), 1.0)


def viseme_vector(params: VisemeParams, table: np.ndarray = VISEME_KEYFRAMES) -> np.ndarray:
    """FAP 1 → 68 low-level values: blend/63 · V(select1) + (1 − blend/63) · V(select2)."""
    _check(params.select1, NUM_VISEMES - 1, 1, "viseme_select1")
    _check(params.select2, NUM_VISEMES - 1, 1, "viseme_select2")
    # a decoded blend may pass 63 (64 at fap_quant 8, §3.8): the face takes the weight
    # clamped to 0..1, the only place the value is limited (docs/formats/fba.md)
    a = _weight(params.blend, MAX_BLEND)
    return a * table[params.select1] + (1 - a) * table[params.select2]


def expression_vector(params: ExpressionParams,
                      table: np.ndarray = EXPRESSION_KEYFRAMES) -> np.ndarray:
    """FAP 2 → 68 low-level values: Σ intensity_k/63 · E(select_k) (our rule, §9.3)."""
    _check(params.select1, NUM_EXPRESSIONS - 1, 2, "expression_select1")
    _check(params.select2, NUM_EXPRESSIONS - 1, 2, "expression_select2")
    return (_weight(params.intensity1, MAX_INTENSITY) * table[params.select1]
            + _weight(params.intensity2, MAX_INTENSITY) * table[params.select2])


def low_level_from_high(viseme: VisemeParams | None,
                        expression: ExpressionParams | None,
                        tables: KeyTables | None = None) -> np.ndarray:
    """The 68-vector contributed by FAP 1 and FAP 2 (zeros where absent); ``tables`` from
    :func:`key_tables` (default: the built-in ones)."""
    vis, expr = tables or (VISEME_KEYFRAMES, EXPRESSION_KEYFRAMES)
    v = np.zeros(NUM_FAPS)
    if viseme is not None:
        v += viseme_vector(viseme, vis)
    if expression is not None:
        v += expression_vector(expression, expr)
    return v
