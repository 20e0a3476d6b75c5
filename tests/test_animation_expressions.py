"""The expression and viseme key frames move the face the way each one is known to look
(Ekman-style action units; FAP signs from the table's positive directions)."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.fap.keyframes import EXPRESSION_KEYFRAMES, VISEME_KEYFRAMES
from mpeg4fa.fap.tables import expression_number, viseme_number


def fap(row: np.ndarray, number: int) -> float:
    return float(row[number - 1])


@pytest.mark.parametrize("name,checks", [
    # raise_l/r_cornerlip (12, 13) > 0: lip corners up; lift_l_cheek (41) > 0.
    ("joy", [(12, ">"), (13, ">"), (41, ">")]),
    # inner brows (31, 32) up, corners (12, 13) down, upper lids (19) drooping (closing).
    ("sadness", [(31, ">"), (32, ">"), (12, "<"), (19, ">")]),
    # inner brows down, squeezed together (37 > 0 moves the left brow towards the middle).
    ("anger", [(31, "<"), (32, "<"), (37, ">"), (12, "<")]),
    # brows up, upper lids raised (close_t_l_eyelid < 0), jaw dropped.
    ("fear", [(31, ">"), (19, "<"), (3, ">")]),
    # upper lip raised (lower_t_midlip_o < 0), nose raised, brows lowered.
    ("disgust", [(51, "<"), (63, ">"), (31, "<")]),
    # brows up, lids wide open, jaw dropped.
    ("surprise", [(33, ">"), (19, "<"), (3, ">")]),
])
def test_expressions_move_the_right_way(name, checks):
    row = EXPRESSION_KEYFRAMES[expression_number(name)]
    for number, sign in checks:
        value = fap(row, number)
        assert (value > 0) if sign == ">" else (value < 0), (name, number, value)


def test_neutral_is_zero_and_expressions_differ():
    assert not EXPRESSION_KEYFRAMES[0].any()
    rows = EXPRESSION_KEYFRAMES[1:]
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            assert np.abs(rows[i] - rows[j]).max() >= 100, (i + 1, j + 1)


def test_rounded_visemes_are_narrow_and_protruded_and_aa_opens_widest():
    aa, oh, ou, pp = (VISEME_KEYFRAMES[viseme_number(v)] for v in ("aa", "oh", "ou", "PP"))
    for rounded in (oh, ou):
        assert fap(rounded, 6) < 0 and fap(rounded, 53) < 0  # corners drawn in
        assert fap(rounded, 16) > 0 and fap(rounded, 17) > 0  # lips pushed forward
    assert fap(aa, 3) == max(fap(VISEME_KEYFRAMES[v], 3) for v in range(15))
    assert fap(pp, 3) <= 0  # lips closed for p, b, m
