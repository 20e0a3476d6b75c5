"""The FAP tables: all 68 face animation parameters, the visemes and the expressions.

Every value is taken from ``shared/spec/mpeg4-fba-facts.md``: the FAP rows from §6.1 (unit,
direction, group and feature point from the CAL descriptor table; QP from §4.8; the default I/P
ranges from §4.9, i.e. the VisageSDK decoder's ``Idefault``/``default`` arrays), visemes from
§9.1 and expressions from §9.2. Choices where the notes mark a CONFLICT are recorded in
``docs/conformance.md``.

Axis convention (§6.2, Xface): +x towards the face's own left, +y up, +z forward (out of the
face, towards a viewer in front of it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import UnknownNameError

__all__ = ["DIRECTION_VECTORS", "EXPRESSIONS", "FAPS", "FAPU_NAMES", "GROUP_BOUNDS",
           "I_DEFAULT_MAX", "MAX_BLEND", "MAX_INTENSITY", "NUM_EXPRESSIONS", "NUM_FAPS",
           "NUM_GROUPS", "NUM_VISEMES", "P_DEFAULT_MAX", "QP", "VISEMES", "ExpressionInfo",
           "FapInfo", "VisemeInfo", "expression_number", "fap_group", "fap_info", "group_faps",
           "viseme_number"]

NUM_FAPS = 68
#: 0-based boundaries of the 10 FAP groups (§3.1 ``mask_index``): group g holds FAP indices
#: GROUP_BOUNDS[g-1] .. GROUP_BOUNDS[g]-1.
GROUP_BOUNDS: tuple[int, ...] = (0, 2, 18, 30, 38, 42, 47, 50, 60, 64, 68)
NUM_GROUPS = 10

#: Unit vectors of the translational positive directions (§6.2 axis convention).
DIRECTION_VECTORS: dict[str, tuple[float, float, float]] = {
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "forward": (0.0, 0.0, 1.0),
}

#: FAPU names (§7). ``AU`` is an angle unit (1e-5 rad); the others are 1/1024 of a
#: neutral-face distance.
FAPU_NAMES: tuple[str, ...] = ("IRISD", "ES", "ENS", "MNS", "MW", "AU")


@dataclass(frozen=True)
class FapInfo:
    """One row of the FAP table (§6.1).

    ``unit`` is a FAPU name (None for the high-level FAPs 1 and 2); ``i_max``/``p_max`` are the
    default I-/P-frame range magnitudes in quantised units (the decoder's default tables,
    ranges are symmetric: min = -max); ``quant_step`` is QP (= IQP) of §4.8.
    """

    number: int
    name: str
    description: str
    unit: str | None
    bidirectional: bool | None
    direction: str | None
    group: int
    feature_point: str | None
    quant_step: int
    i_max: int
    p_max: int

    @property
    def high_level(self) -> bool:
        """True for FAP 1 (viseme) and FAP 2 (expression)."""
        return self.number <= 2

    @property
    def is_rotation(self) -> bool:
        """True for the FAPs measured in angle units (eyeballs, tongue roll, head)."""
        return self.unit == "AU"

    @property
    def axis(self) -> tuple[float, float, float] | None:
        """Unit vector of the positive displacement, or None (rotations, pupil size, FAP 1/2)."""
        if self.unit == "AU" or self.direction is None:
            return None
        return DIRECTION_VECTORS.get(self.direction)


# number|name|description|unit|U/B|+direction|group|FDP|QP|I default|P default  (§6.1 rows)
_LOW_LEVEL_ROWS = """
3|open_jaw|jaw opens downward (lip FAPs not implied)|MNS|U|down|2|2.1|4|1080|360
4|lower_t_midlip|inner upper-lip midpoint, vertical|MNS|B|down|2|2.2|2|600|180
5|raise_b_midlip|inner lower-lip midpoint, vertical|MNS|B|up|2|2.3|2|1860|600
6|stretch_l_cornerlip|inner left lip corner, horizontal|MW|B|left|2|2.4|2|600|180
7|stretch_r_cornerlip|inner right lip corner, horizontal|MW|B|right|2|2.5|2|600|180
8|lower_t_lip_lm|inner upper lip, left midway point, vertical|MNS|B|down|2|2.6|2|600|180
9|lower_t_lip_rm|inner upper lip, right midway point, vertical|MNS|B|down|2|2.7|2|600|180
10|raise_b_lip_lm|inner lower lip, left midway point, vertical|MNS|B|up|2|2.8|2|1860|600
11|raise_b_lip_rm|inner lower lip, right midway point, vertical|MNS|B|up|2|2.9|2|1860|600
12|raise_l_cornerlip|inner left lip corner, vertical|MNS|B|up|2|2.4|2|600|180
13|raise_r_cornerlip|inner right lip corner, vertical|MNS|B|up|2|2.5|2|600|180
14|thrust_jaw|jaw, forward/backward (depth)|MNS|U|forward|2|2.1|1|600|180
15|shift_jaw|jaw, sideways|MW|B|right|2|2.1|1|1080|360
16|push_b_lip|lower-lip middle, depth|MNS|B|forward|2|2.3|1|1080|360
17|push_t_lip|upper-lip middle, depth|MNS|B|forward|2|2.2|1|1080|360
18|depress_chin|chin pushed up and compressed (sad look)|MNS|B|up|2|2.10|1|420|180
19|close_t_l_eyelid|left upper eyelid, vertical|IRISD|B|down|3|3.1|1|1080|600
20|close_t_r_eyelid|right upper eyelid, vertical|IRISD|B|down|3|3.2|1|1080|600
21|close_b_l_eyelid|left lower eyelid, vertical|IRISD|B|up|3|3.3|1|600|240
22|close_b_r_eyelid|right lower eyelid, vertical|IRISD|B|up|3|3.4|1|600|240
23|yaw_l_eyeball|left eyeball, horizontal rotation|AU|B|left|3|3.5|128|1200|420
24|yaw_r_eyeball|right eyeball, horizontal rotation|AU|B|left|3|3.6|128|1200|420
25|pitch_l_eyeball|left eyeball, vertical rotation|AU|B|down|3|3.5|128|900|300
26|pitch_r_eyeball|right eyeball, vertical rotation|AU|B|down|3|3.6|128|900|300
27|thrust_l_eyeball|left eyeball, depth|ES|B|forward|3|3.5|1|600|180
28|thrust_r_eyeball|right eyeball, depth|ES|B|forward|3|3.6|1|600|180
29|dilate_l_pupil|left pupil size|IRISD|B|growing|3|3.5|1|420|120
30|dilate_r_pupil|right pupil size|IRISD|B|growing|3|3.6|1|420|120
31|raise_l_i_eyebrow|left inner eyebrow, vertical|ENS|B|up|4|4.1|2|900|360
32|raise_r_i_eyebrow|right inner eyebrow, vertical|ENS|B|up|4|4.2|2|900|360
33|raise_l_m_eyebrow|left mid eyebrow, vertical|ENS|B|up|4|4.3|2|900|360
34|raise_r_m_eyebrow|right mid eyebrow, vertical|ENS|B|up|4|4.4|2|900|360
35|raise_l_o_eyebrow|left outer eyebrow, vertical|ENS|B|up|4|4.5|2|900|360
36|raise_r_o_eyebrow|right outer eyebrow, vertical|ENS|B|up|4|4.6|2|900|360
37|squeeze_l_eyebrow|left eyebrow, horizontal|ES|B|right|4|4.1|1|900|300
38|squeeze_r_eyebrow|right eyebrow, horizontal|ES|B|left|4|4.2|1|900|300
39|puff_l_cheek|left cheek, outward (horizontal)|ES|B|left|5|5.1|2|900|300
40|puff_r_cheek|right cheek, outward (horizontal)|ES|B|right|5|5.2|2|900|300
41|lift_l_cheek|left cheek, upward|ENS|U|up|5|5.3|2|600|180
42|lift_r_cheek|right cheek, upward|ENS|U|up|5|5.4|2|600|180
43|shift_tongue_tip|tongue tip, sideways|MW|B|right|6|6.1|1|1080|420
44|raise_tongue_tip|tongue tip, vertical|MNS|B|up|6|6.1|1|1080|420
45|thrust_tongue_tip|tongue tip, depth|MW|B|forward|6|6.1|1|1080|420
46|raise_tongue|tongue body, vertical|MNS|B|up|6|6.2|1|1080|420
47|tongue_roll|tongue sides curl up (U shape), rotation|AU|U|concave-upward|6|6.3|512|1080|420
48|head_pitch|head nod angle (about top of spine)|AU|B|down|7|7.1|170|1860|600
49|head_yaw|head turn angle|AU|B|left|7|7.1|170|1860|600
50|head_roll|head tilt angle|AU|B|right|7|7.1|170|1860|600
51|lower_t_midlip_o|outer upper-lip midpoint, vertical|MNS|B|down|8|8.1|2|600|180
52|raise_b_midlip_o|outer lower-lip midpoint, vertical|MNS|B|up|8|8.2|2|1860|600
53|stretch_l_cornerlip_o|outer left lip corner, horizontal|MW|B|left|8|8.3|2|600|180
54|stretch_r_cornerlip_o|outer right lip corner, horizontal|MW|B|right|8|8.4|2|600|180
55|lower_t_lip_lm_o|outer upper lip, left midway point, vertical|MNS|B|down|8|8.5|2|600|180
56|lower_t_lip_rm_o|outer upper lip, right midway point, vertical|MNS|B|down|8|8.6|2|600|180
57|raise_b_lip_lm_o|outer lower lip, left midway point, vertical|MNS|B|up|8|8.7|2|1860|600
58|raise_b_lip_rm_o|outer lower lip, right midway point, vertical|MNS|B|up|8|8.8|2|1860|600
59|raise_l_cornerlip_o|outer left lip corner, vertical|MNS|B|up|8|8.3|2|600|180
60|raise_r_cornerlip_o|outer right lip corner, vertical|MNS|B|up|8|8.4|2|600|180
61|stretch_l_nose|left side of nose, horizontal|ENS|B|left|9|9.1|1|540|120
62|stretch_r_nose|right side of nose, horizontal|ENS|B|right|9|9.2|1|540|120
63|raise_nose|nose tip, vertical|ENS|B|up|9|9.3|1|680|180
64|bend_nose|nose tip, horizontal (bend)|ENS|B|right|9|9.3|1|900|180
65|raise_l_ear|left ear, vertical|ENS|B|up|10|10.1|1|900|240
66|raise_r_ear|right ear, vertical|ENS|B|up|10|10.2|1|900|240
67|pull_l_ear|left ear, horizontal|ENS|B|left|10|10.3|1|900|300
68|pull_r_ear|right ear, horizontal|ENS|B|right|10|10.4|1|900|300
"""


def _build() -> tuple[FapInfo, ...]:
    faps = [
        FapInfo(1, "viseme", "high-level: pair of visemes and their blend", None, None, None, 1,
                None, 1, 0, 0),
        FapInfo(2, "expression", "high-level: pair of expressions and their intensities", None,
                None, None, 1, None, 1, 0, 0),
    ]
    for line in _LOW_LEVEL_ROWS.strip().splitlines():
        num, name, desc, unit, ub, direction, grp, fdp, qp, imax, pmax = line.split("|")
        faps.append(FapInfo(int(num), name, desc, unit, ub == "B", direction, int(grp), fdp,
                            int(qp), int(imax), int(pmax)))
    return tuple(faps)


#: The 68 FAPs; ``FAPS[n - 1]`` is FAP number n.
FAPS: tuple[FapInfo, ...] = _build()
_BY_NAME = {f.name: f for f in FAPS}

#: QP per FAP, index = FAP number - 1 (§4.8; QP = IQP).
QP: np.ndarray = np.array([f.quant_step for f in FAPS], dtype=np.int32)
QP.setflags(write=False)
#: Default I- and P-frame range magnitudes in quantised units (§4.9), 0 for FAPs 1-2.
I_DEFAULT_MAX: np.ndarray = np.array([f.i_max for f in FAPS], dtype=np.int32)
P_DEFAULT_MAX: np.ndarray = np.array([f.p_max for f in FAPS], dtype=np.int32)
I_DEFAULT_MAX.setflags(write=False)
P_DEFAULT_MAX.setflags(write=False)


def fap_info(key: int | str) -> FapInfo:
    """The table row of a FAP given its number (1..68) or its name."""
    if isinstance(key, str):
        if key.isdigit():
            key = int(key)
        else:
            try:
                return _BY_NAME[key]
            except KeyError:
                raise UnknownNameError(f"unknown FAP name {key!r}") from None
    if not 1 <= key <= NUM_FAPS:
        raise UnknownNameError(f"FAP number {key} outside 1..{NUM_FAPS}")
    return FAPS[key - 1]


def fap_group(number: int) -> int:
    """The FAP group (1..10) of FAP ``number``."""
    return fap_info(number).group


def group_faps(group: int) -> range:
    """The FAP numbers of group ``group`` (1..10)."""
    if not 1 <= group <= NUM_GROUPS:
        raise UnknownNameError(f"FAP group {group} outside 1..{NUM_GROUPS}")
    return range(GROUP_BOUNDS[group - 1] + 1, GROUP_BOUNDS[group] + 1)


@dataclass(frozen=True)
class VisemeInfo:
    """One of the 15 viseme_select values (§9.1): 0 is silence, 1..14 the MPEG-4 visemes."""

    number: int
    name: str
    phonemes: tuple[str, ...]
    examples: tuple[str, ...]


@dataclass(frozen=True)
class ExpressionInfo:
    """One of the 7 expression_select values (§9.2): 0 neutral, 1..6 the basic emotions."""

    number: int
    name: str
    description: str


# §9.1; phoneme notation as in the table (SAMPA-like). Viseme 13: we write "Q" (V-FBAPS);
# V-FAP1 writes "O" (CONFLICT, docs/conformance.md).
VISEMES: tuple[VisemeInfo, ...] = tuple(
    VisemeInfo(n, name, tuple(ph.split()), tuple(ex.split()))
    for n, name, ph, ex in (
        (0, "sil", "", ""),
        (1, "PP", "p b m", "put bed mill"),
        (2, "FF", "f v", "far voice"),
        (3, "TH", "T D", "think that"),
        (4, "DD", "t d", "tip doll"),
        (5, "kk", "k g", "call gas"),
        (6, "CH", "tS dZ S", "chair join she"),
        (7, "SS", "s z", "sir zeal"),
        (8, "nn", "n l", "lot not"),
        (9, "RR", "r", "red"),
        (10, "aa", "A:", "car"),
        (11, "E", "e", "bed"),
        (12, "ih", "I", "tip"),
        (13, "oh", "Q", "top"),
        (14, "ou", "U", "book"),
    )
)

EXPRESSIONS: tuple[ExpressionInfo, ...] = (
    ExpressionInfo(0, "neutral", "no expression"),
    ExpressionInfo(1, "joy", "relaxed brows, open mouth, lip corners drawn back towards the ears"),
    ExpressionInfo(2, "sadness", "inner brows bent up, eyes slightly closed, relaxed mouth"),
    ExpressionInfo(3, "anger", "inner brows pulled down and together, eyes wide, lips pressed"),
    ExpressionInfo(4, "fear", "brows raised and drawn together, inner brows bent up, tense eyes"),
    ExpressionInfo(5, "disgust", "relaxed brows and lids, upper lip raised and curled"),
    ExpressionInfo(6, "surprise", "raised brows, upper lids wide open, open jaw"),
)

NUM_VISEMES = len(VISEMES)  # 15 (NVISEME, V-COM)
NUM_EXPRESSIONS = len(EXPRESSIONS)  # 7 (NEXP, V-COM)
#: Largest viseme_blend and expression_intensity value (6 bits, §9.3).
MAX_BLEND = 63
MAX_INTENSITY = 63


def viseme_number(key: int | str) -> int:
    """A viseme number from its number or name (case-insensitive; "sil", "aa", ...)."""
    if isinstance(key, int) or (isinstance(key, str) and key.isdigit()):
        n = int(key)
        if not 0 <= n < NUM_VISEMES:
            raise UnknownNameError(f"viseme {n} outside 0..{NUM_VISEMES - 1}")
        return n
    for v in VISEMES:
        if v.name.lower() == key.lower():
            return v.number
    raise UnknownNameError(f"unknown viseme {key!r}")


def expression_number(key: int | str) -> int:
    """An expression number from its number or name ("joy", "sadness", ...)."""
    if isinstance(key, int) or (isinstance(key, str) and key.isdigit()):
        n = int(key)
        if not 0 <= n < NUM_EXPRESSIONS:
            raise UnknownNameError(f"expression {n} outside 0..{NUM_EXPRESSIONS - 1}")
        return n
    aliases = {"sad": "sadness", "happy": "joy", "surprised": "surprise", "angry": "anger"}
    name = aliases.get(key.lower(), key.lower())
    for e in EXPRESSIONS:
        if e.name == name:
            return e.number
    raise UnknownNameError(f"unknown expression {key!r}")
