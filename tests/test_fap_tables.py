"""The FAP, viseme and expression tables against the spec notes (shared/spec, §4.8, §4.9,
§6.1, §9) — parsed from the notes themselves, plus literal known rows."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mpeg4fa.fap import tables
from mpeg4fa.fap.tables import (
    EXPRESSIONS,
    FAPS,
    GROUP_BOUNDS,
    I_DEFAULT_MAX,
    P_DEFAULT_MAX,
    QP,
    VISEMES,
    expression_number,
    fap_info,
    group_faps,
    viseme_number,
)


@pytest.fixture(scope="module")
def facts(project_root) -> str:
    return (project_root / "tests" / "data" / "spec" / "mpeg4-fba-facts.md").read_text()


def _rows(facts: str, first: str, last: str) -> list[list[str]]:
    start = facts.index(first)
    end = facts.index("\n", facts.index(last, start))
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in facts[start:end].splitlines()]


def test_68_faps_numbered_in_order():
    assert len(FAPS) == 68
    assert [f.number for f in FAPS] == list(range(1, 69))
    assert sum(not f.high_level for f in FAPS) == 66


def test_every_low_level_row_matches_the_notes(facts):
    rows = _rows(facts, "| 3 | open_jaw", "| 68 | pull_r_ear")
    assert len(rows) == 66
    for r in rows:
        f = fap_info(int(r[0]))
        assert (f.name, f.unit, f.bidirectional, f.direction, f.group, f.feature_point) == (
            r[1], r[3], r[4] == "B", r[5], int(r[6]), r[7])
        assert f.quant_step == int(r[8])
        assert (f.i_max, f.p_max) == (int(r[9]), int(r[10]))


@pytest.mark.parametrize("number,name,unit,bidir,group,fp,qp,imax,pmax", [
    (3, "open_jaw", "MNS", False, 2, "2.1", 4, 1080, 360),
    (4, "lower_t_midlip", "MNS", True, 2, "2.2", 2, 600, 180),
    (5, "raise_b_midlip", "MNS", True, 2, "2.3", 2, 1860, 600),
    (6, "stretch_l_cornerlip", "MW", True, 2, "2.4", 2, 600, 180),
    (14, "thrust_jaw", "MNS", False, 2, "2.1", 1, 600, 180),
    (15, "shift_jaw", "MW", True, 2, "2.1", 1, 1080, 360),
    (18, "depress_chin", "MNS", True, 2, "2.10", 1, 420, 180),
    (19, "close_t_l_eyelid", "IRISD", True, 3, "3.1", 1, 1080, 600),
    (21, "close_b_l_eyelid", "IRISD", True, 3, "3.3", 1, 600, 240),
    (23, "yaw_l_eyeball", "AU", True, 3, "3.5", 128, 1200, 420),
    (25, "pitch_l_eyeball", "AU", True, 3, "3.5", 128, 900, 300),
    (29, "dilate_l_pupil", "IRISD", True, 3, "3.5", 1, 420, 120),
    (31, "raise_l_i_eyebrow", "ENS", True, 4, "4.1", 2, 900, 360),
    (37, "squeeze_l_eyebrow", "ES", True, 4, "4.1", 1, 900, 300),
    (39, "puff_l_cheek", "ES", True, 5, "5.1", 2, 900, 300),
    (41, "lift_l_cheek", "ENS", False, 5, "5.3", 2, 600, 180),
    (43, "shift_tongue_tip", "MW", True, 6, "6.1", 1, 1080, 420),
    (47, "tongue_roll", "AU", False, 6, "6.3", 512, 1080, 420),
    (48, "head_pitch", "AU", True, 7, "7.1", 170, 1860, 600),
    (50, "head_roll", "AU", True, 7, "7.1", 170, 1860, 600),
    (52, "raise_b_midlip_o", "MNS", True, 8, "8.2", 2, 1860, 600),
    (61, "stretch_l_nose", "ENS", True, 9, "9.1", 1, 540, 120),
    (63, "raise_nose", "ENS", True, 9, "9.3", 1, 680, 180),
    (65, "raise_l_ear", "ENS", True, 10, "10.1", 1, 900, 240),
    (68, "pull_r_ear", "ENS", True, 10, "10.4", 1, 900, 300),
])
def test_known_rows(number, name, unit, bidir, group, fp, qp, imax, pmax):
    f = fap_info(number)
    assert f is fap_info(name)
    assert (f.name, f.unit, f.bidirectional, f.group, f.feature_point) == (
        name, unit, bidir, group, fp)
    assert (f.quant_step, f.i_max, f.p_max) == (qp, imax, pmax)


def test_qp_table_is_the_flat_list_of_the_notes(facts):
    m = re.search(r"As a flat list \(FAP 1\.\.68\): ([\d,\s]+)\.", facts)
    flat = [int(x) for x in m.group(1).replace("\n", "").split(",")]
    assert QP.tolist() == flat
    assert QP.dtype == np.int32 and not QP.flags.writeable


def test_default_range_table_of_4_9(facts):
    rows = _rows(facts, "| 3 | 1080 | 360 |", "| 67–68 | 900 | 300 |")
    for fap_range, imax, pmax in rows:
        lo, _, hi = fap_range.partition("–")
        for n in range(int(lo), int(hi or lo) + 1):
            assert I_DEFAULT_MAX[n - 1] == int(imax.split()[0]), n
            assert P_DEFAULT_MAX[n - 1] == int(pmax), n
    assert I_DEFAULT_MAX[:2].tolist() == [0, 0]


def test_groups_follow_mask_index():
    assert GROUP_BOUNDS == (0, 2, 18, 30, 38, 42, 47, 50, 60, 64, 68)
    for g in range(1, 11):
        assert all(fap_info(n).group == g for n in group_faps(g))
    assert list(group_faps(7)) == [48, 49, 50]


def test_visemes_match_9_1(facts):
    rows = _rows(facts, "| 0 | sil |", "| 14 | ou |")
    assert len(VISEMES) == 15 and len(rows) == 15
    for v, r in zip(VISEMES, rows, strict=True):
        assert (v.number, v.name) == (int(r[0]), r[1])
    assert VISEMES[1].phonemes == ("p", "b", "m")
    assert VISEMES[6].phonemes == ("tS", "dZ", "S")
    assert VISEMES[10].phonemes == ("A:",)
    assert viseme_number("aa") == 10 and viseme_number("PP") == 1 and viseme_number(0) == 0


def test_expressions_match_9_2(facts):
    rows = _rows(facts, "| 0 | neutral |", "| 6 | surprise |")
    assert [(e.number, e.name) for e in EXPRESSIONS] == [(int(r[0]), r[1]) for r in rows]
    assert expression_number("joy") == 1 and expression_number("sad") == 2
    assert expression_number("6") == 6


@pytest.mark.parametrize("bad", [0, 69, "no_such_fap"])
def test_unknown_fap_is_a_key_error(bad):
    with pytest.raises(KeyError):
        fap_info(bad)


def test_axes_follow_the_xface_convention():
    assert fap_info("open_jaw").axis == (0.0, -1.0, 0.0)
    assert fap_info("stretch_l_cornerlip").axis == (1.0, 0.0, 0.0)
    assert fap_info("shift_jaw").axis == (-1.0, 0.0, 0.0)
    assert fap_info("head_pitch").axis is None and fap_info("head_pitch").is_rotation
    assert tables.NUM_VISEMES == 15 and tables.NUM_EXPRESSIONS == 7
