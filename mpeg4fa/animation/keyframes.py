"""High-level FAPs as low-level key frames: the 14 visemes and 6 expressions (our tables).

The standard defines what FAP 1 and FAP 2 select (facts §9) but the low-level shape of each
viseme and expression is left to the decoder; these key frames are our choice
(docs/conformance.md). Values are FAPU at full strength (expression intensity 63).

* Visemes are built from six mouth parameters by :func:`mouth_shape`, so that inner and outer
  lip contours always move consistently (no crossing contours).
* ``low_level_from_high`` folds FAP 1 and FAP 2 into a 68-vector: the viseme blend
  ``b/63·V1 + (1 − b/63)·V2`` (§9.3) plus ``Σ intensity_k/63 · E_k`` (expression offsets).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.sequence import ExpressionParams, VisemeParams
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, NUM_EXPRESSIONS, NUM_FAPS, NUM_VISEMES


def _vector(values: dict[int, float]) -> np.ndarray:
    v = np.zeros(NUM_FAPS)
    for fap, x in values.items():
        v[fap - 1] = x
    return v


def mouth_shape(jaw: float = 0, upper: float = 0, lower: float = 0, width: float = 0,
                protrude: float = 0, corners_up: float = 0, lower_back: float = 0
                ) -> np.ndarray:
    """A 68-vector of lip and jaw FAPs from mouth parameters (FAPU).

    ``jaw`` opens the jaw (FAP 3; the lower lip rides with it), ``upper`` lifts the upper lip,
    ``lower`` lowers the lower lip further than the jaw (negative presses it up), ``width``
    stretches the corners outwards (negative rounds the mouth), ``protrude`` pushes both lips
    forward, ``corners_up`` raises the corners, ``lower_back`` pulls the lower lip back (FF).
    """
    return _vector({
        3: jaw,
        4: -upper, 8: -0.7 * upper, 9: -0.7 * upper,
        51: -0.9 * upper, 55: -0.75 * upper, 56: -0.75 * upper,
        5: -lower, 10: -0.7 * lower, 11: -0.7 * lower,
        52: -0.9 * lower, 57: -0.75 * lower, 58: -0.75 * lower,
        6: width, 7: width, 53: width, 54: width,
        12: corners_up, 13: corners_up, 59: corners_up, 60: corners_up,
        16: protrude - lower_back, 17: protrude,
    })


#: (number, name) → mouth parameters; numbering as tables.VISEMES.
_VISEME_PARAMS: dict[int, dict[str, float]] = {
    0: {},
    1: dict(width=-30, protrude=80),                                         # PP: lips pressed
    2: dict(jaw=110, upper=90, lower=-70, lower_back=160),                  # FF: lip to teeth
    3: dict(jaw=170, upper=50, lower=30, width=15),                          # TH
    4: dict(jaw=200, upper=45, lower=35, width=35),                          # DD
    5: dict(jaw=270, upper=55, lower=35, width=25),                          # kk
    6: dict(jaw=150, upper=110, lower=80, width=-100, protrude=220),        # CH: rounded, out
    7: dict(jaw=80, upper=80, lower=70, width=70),                           # SS: teeth close
    8: dict(jaw=210, upper=35, lower=25, width=25),                          # nn
    9: dict(jaw=180, upper=70, lower=45, width=-70, protrude=140),          # RR
    10: dict(jaw=680, upper=90, lower=70, width=30),                         # aa: wide open
    11: dict(jaw=400, upper=90, lower=55, width=100),                        # E: spread
    12: dict(jaw=260, upper=80, lower=45, width=120, corners_up=40),        # ih: spread, small
    13: dict(jaw=520, upper=110, lower=70, width=-120, protrude=160),       # oh: round, open
    14: dict(jaw=260, upper=90, lower=55, width=-180, protrude=260),        # ou: round, small
}

#: (15, 68) viseme key frames; row 0 is silence (all zero).
VISEME_KEYFRAMES: np.ndarray = np.stack([mouth_shape(**_VISEME_PARAMS[n])
                                         for n in range(NUM_VISEMES)])
VISEME_KEYFRAMES.setflags(write=False)


def _sym(left: int, value: float) -> dict[int, float]:
    """A left FAP and its right partner (the next number) with the same value."""
    return {left: value, left + 1: value}


_EXPRESSIONS: dict[int, dict[int, float]] = {
    0: {},
    1: {  # joy
        **_sym(12, 190), **_sym(59, 210), **_sym(6, 90), **_sym(53, 100), **_sym(41, 160),
        **_sym(21, 160), **_sym(31, 20), **_sym(33, 20), **_sym(35, 10), 3: 90, 4: -60,
        51: -60, 5: -20, 52: -20},
    2: {  # sadness
        **_sym(31, 90), **_sym(33, 20), **_sym(35, -50), **_sym(37, 40), **_sym(19, 280),
        **_sym(12, -130), **_sym(59, -150), 18: 90, 5: 40, 52: 40},
    3: {  # anger
        **_sym(31, -110), **_sym(33, -60), **_sym(35, -10), **_sym(37, 80), **_sym(19, -160),
        **_sym(21, 120), **_sym(12, -70), **_sym(59, -80), **_sym(6, -30), **_sym(53, -30),
        4: 35, 5: 35, 51: 35, 52: 35},
    4: {  # fear
        **_sym(31, 110), **_sym(33, 80), **_sym(35, 45), **_sym(37, 60), **_sym(19, -260),
        **_sym(6, 90), **_sym(53, 90), **_sym(12, -50), **_sym(59, -50), 3: 160},
    5: {  # disgust (stronger on the face's left)
        4: -130, 51: -160, 8: -150, 9: -80, 55: -190, 56: -100, 63: 90, 61: 50, 62: 40,
        **_sym(31, -70), **_sym(33, -30), **_sym(21, 160), **_sym(12, -60), **_sym(59, -70),
        3: 70, 5: 40, 52: 40},
    6: {  # surprise
        **_sym(31, 120), **_sym(33, 100), **_sym(35, 80), **_sym(19, -320), 3: 300, 4: -40,
        51: -40, **_sym(6, -40), **_sym(53, -40)},
}

#: (7, 68) expression offsets at full intensity; row 0 (neutral) is zero.
EXPRESSION_KEYFRAMES: np.ndarray = np.stack([_vector(_EXPRESSIONS[n])
                                             for n in range(NUM_EXPRESSIONS)])
EXPRESSION_KEYFRAMES.setflags(write=False)


def _check(value: int, top: int, fap: int, name: str) -> None:
    if not 0 <= value <= top:
        raise FapRangeError(f"value {value} outside 0..{top}", fap=fap, field=name,
                            value=float(value))


def viseme_vector(params: VisemeParams) -> np.ndarray:
    """FAP 1 → 68 low-level values: blend/63 · V(select1) + (1 − blend/63) · V(select2)."""
    _check(params.select1, NUM_VISEMES - 1, 1, "viseme_select1")
    _check(params.select2, NUM_VISEMES - 1, 1, "viseme_select2")
    _check(params.blend, MAX_BLEND, 1, "viseme_blend")
    a = params.blend / MAX_BLEND
    return a * VISEME_KEYFRAMES[params.select1] + (1 - a) * VISEME_KEYFRAMES[params.select2]


def expression_vector(params: ExpressionParams) -> np.ndarray:
    """FAP 2 → 68 low-level values: Σ intensity_k/63 · E(select_k) (our rule, §9.3)."""
    _check(params.select1, NUM_EXPRESSIONS - 1, 2, "expression_select1")
    _check(params.intensity1, MAX_INTENSITY, 2, "expression_intensity1")
    _check(params.select2, NUM_EXPRESSIONS - 1, 2, "expression_select2")
    _check(params.intensity2, MAX_INTENSITY, 2, "expression_intensity2")
    return (params.intensity1 / MAX_INTENSITY * EXPRESSION_KEYFRAMES[params.select1]
            + params.intensity2 / MAX_INTENSITY * EXPRESSION_KEYFRAMES[params.select2])


def low_level_from_high(viseme: VisemeParams | None,
                        expression: ExpressionParams | None) -> np.ndarray:
    """The 68-vector contributed by FAP 1 and FAP 2 (zeros where absent)."""
    v = np.zeros(NUM_FAPS)
    if viseme is not None:
        v += viseme_vector(viseme)
    if expression is not None:
        v += expression_vector(expression)
    return v
