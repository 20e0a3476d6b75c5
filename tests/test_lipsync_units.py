"""Lip sync building blocks: viseme tables, coarticulation, emotion, scoring (no recogniser)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mpeg4fa.speech.boundaries as boundaries
from mpeg4fa.errors import ParameterError, VisemeMapError
from mpeg4fa.fap.keyframes import VISEME_KEYFRAMES
from mpeg4fa.fap.tables import expression_number
from mpeg4fa.speech.boundaries import (
    STEPS,
    enabled_steps,
    shift_boundaries,
    spectral_flux,
    timing_table,
)
from mpeg4fa.speech.boundary_model import AudioFeatures, correct_timing
from mpeg4fa.speech.coarticulation import (
    JAW_LOUD,
    JAW_QUIET,
    LIP_FAPS,
    RAMP,
    EmotionSpan,
    VisemeSegment,
    fap1_track,
    fap2_track,
    frame_times,
    lip_faps,
    remove_flicker,
    to_visemes,
)
from mpeg4fa.speech.phonemes import PhoneSegment, fill_inner_silence, quiet_to_silence, spell_out
from mpeg4fa.speech.viseme_map import phone_to_viseme, viseme_table
from mpeg4fa.speech.viseme_scoring import boundary_errors, frame_labels, score

# viseme-scoring.md, one row per viseme
SCORING_TABLE = {
    1: "P B M", 2: "F V", 3: "TH DH", 4: "T D DX", 5: "K G NG HH", 6: "CH JH SH ZH",
    7: "S Z", 8: "N L", 9: "R ER", 10: "AA AE AH AY AW", 11: "EH EY", 12: "IH IY Y",
    13: "AO OW OY", 14: "UH UW W",
}


def test_english_table_is_the_scoring_table():
    table = viseme_table("en")
    for viseme, phones in SCORING_TABLE.items():
        for p in phones.split():
            assert table.viseme(p) == viseme
    assert len(table.mapping) == sum(len(p.split()) for p in SCORING_TABLE.values())
    assert phone_to_viseme("SIL") == 0
    assert phone_to_viseme("+NSN+") == 0
    assert phone_to_viseme("ah1") == 10  # stress digit, lower case
    assert phone_to_viseme("the(2)".replace("the", "DH")) == 3


def test_unknown_phone_and_language_raise():
    with pytest.raises(VisemeMapError, match="XX"):
        phone_to_viseme("XX")
    with pytest.raises(VisemeMapError, match="zz"):
        viseme_table("zz")


def test_to_visemes_merges_same_class():
    phones = [PhoneSegment("P", 0.0, 0.1), PhoneSegment("M", 0.1, 0.2),
              PhoneSegment("AA", 0.2, 0.4), PhoneSegment("AH", 0.4, 0.5)]
    assert to_visemes(phones) == [VisemeSegment(1, 0.0, 0.2), VisemeSegment(10, 0.2, 0.5)]


def dominant(track: np.ndarray) -> np.ndarray:
    return np.where(track[:, 2] >= 32, track[:, 0], track[:, 1])


def test_fap1_steady_state_and_crossfade():
    segs = [VisemeSegment(2, 0.0, 0.3), VisemeSegment(10, 0.3, 0.6)]  # f → aa
    times = frame_times(70, 100)
    track = fap1_track(segs, times)
    # inside a long segment: only select1
    assert tuple(track[10]) == (2, 2, 63)
    assert tuple(track[45]) == (10, 10, 63)
    # the switch of the dominant viseme is at the boundary (frame centres at 0.295/0.305)
    assert dominant(track)[29] == 2 and dominant(track)[30] == 10
    # anticipation: before the boundary the next viseme is already blended in
    assert track[28, 1] == 10 and track[28, 2] < 63
    # select1 is always the dominant viseme; blend weights are valid
    assert np.all(track[:, 2] >= 32) and np.all(track[:, 2] <= 63)
    # after the last segment: silence
    assert tuple(track[65]) == (0, 0, 63) or track[65, 0] == 0
    # the cross-fade is monotone across the boundary
    w10 = np.where(track[:, 0] == 10, track[:, 2], 63 - track[:, 2]) / 63
    ramp = slice(int((0.3 - RAMP) * 100), int((0.3 + RAMP) * 100))
    assert np.all(np.diff(w10[ramp]) >= 0)
    # a bilabial keeps the lips shut on every frame of its segment: the fade starts after it
    closed = fap1_track([VisemeSegment(1, 0.0, 0.3), VisemeSegment(10, 0.3, 0.6)], times)
    assert np.all(closed[:30] == (1, 1, 63))
    assert tuple(closed[30]) == (10, 1, track[30, 2])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 14), st.floats(0.003, 0.12)), min_size=1,
                max_size=30), st.sampled_from([25.0, 30.0, 100.0]))
def test_no_single_frame_flicker(parts, fps):
    t, segs = 0.0, []
    for v, d in parts:
        segs.append(VisemeSegment(v, t, t + d))
        t += d
    n = int(np.ceil(t * fps)) + 3
    dom = dominant(fap1_track(segs, frame_times(n, fps)))
    for i in range(1, n - 1):
        # the one exception: a bilabial's closure frame (and a frame squeezed between two)
        if 1 not in dom[i - 1:i + 2]:
            assert not (dom[i] != dom[i - 1] and dom[i] != dom[i + 1])


def test_remove_flicker_copies_previous_frame():
    track = np.array([[1, 1, 63], [5, 1, 40], [1, 1, 63]])
    assert np.array_equal(remove_flicker(track)[1], [1, 1, 63])


def test_shift_boundaries_moves_and_clamps():
    segs = [VisemeSegment(10, 0.0, 0.2), VisemeSegment(5, 0.2, 0.25)]
    shift = np.zeros((15, 15))
    shift[10, 5] = 0.02
    shift[1, 5] = -0.05  # another pair: not used here
    assert shift_boundaries(segs, shift)[1] == VisemeSegment(5, 0.22, 0.25)
    shift[10, 5] = 0.2  # would swallow the segment: clamped to keep 10 ms
    out = shift_boundaries(segs, shift)
    assert out[1].start == pytest.approx(0.24) and out[0].end == pytest.approx(0.24)
    gap = [VisemeSegment(10, 0.0, 0.2), VisemeSegment(5, 0.3, 0.4)]
    assert shift_boundaries(gap, shift) == gap  # only touching segments share a boundary


def test_shipped_timing_tables():
    for kind in ("recognised", "aligned"):
        table = timing_table(kind)
        assert table.shape == (15, 15) and np.all(np.abs(table) < 0.05)
        assert not table.flags.writeable
    with pytest.raises(KeyError, match="nosuch"):
        timing_table("nosuch")


def test_enabled_steps_are_read_checked_and_applied(monkeypatch):
    for kind in ("recognised", "aligned"):
        assert set(enabled_steps(kind)) <= set(STEPS)
    with pytest.raises(KeyError, match="nosuch"):
        enabled_steps("nosuch")
    data = {"enabled": {"aligned": ["network", "shift"], "recognised": []},
            "shift_ms": {"recognised": np.full((15, 15), 20.0).tolist()}}
    monkeypatch.setattr(boundaries, "_timing_data", lambda: data)
    with pytest.raises(ParameterError, match="in that order"):
        enabled_steps("aligned")
    # nothing enabled: the segments come back as they were, whatever the shift table says
    segs = [VisemeSegment(10, 0.0, 0.2), VisemeSegment(1, 0.2, 0.4)]
    audio = AudioFeatures.of(np.zeros(8000, dtype=np.float32))
    assert correct_timing(segs, audio, "recognised") == segs
    data["enabled"]["recognised"] = ["shift"]
    timing_table.cache_clear()
    try:
        assert correct_timing(segs, audio, "recognised")[1] == VisemeSegment(1, 0.22, 0.4)
    finally:
        timing_table.cache_clear()


def test_post_vocalic_r_keeps_the_vowel():
    def seq(*phones: str) -> list[PhoneSegment]:
        return [PhoneSegment(p, 0.1 * k, 0.1 * (k + 1)) for k, p in enumerate(phones)]
    # "harbor": HH AA R B ER — the R after AA before B is the vowel's colouring
    assert [v.viseme for v in to_visemes(seq("HH", "AA", "R", "B", "ER"))] == [5, 10, 1, 9]
    assert to_visemes(seq("AO", "R", "SIL"))[0] == VisemeSegment(13, 0.0, 0.2)  # "floor."
    # "very": R before a vowel is a consonant; R first, or last with nothing known after it
    assert [v.viseme for v in to_visemes(seq("V", "EH", "R", "IY"))] == [2, 11, 9, 12]
    assert [v.viseme for v in to_visemes(seq("R", "AA"))] == [9, 10]
    assert [v.viseme for v in to_visemes(seq("AA", "R"))] == [10, 9]


def test_lip_faps_follow_viseme_and_envelope():
    track = np.array([[10, 10, 63], [10, 10, 63], [1, 1, 63], [0, 0, 63]])
    vals = lip_faps(track, np.array([0.0, 1.0, 1.0, 1.0]))
    jaw = LIP_FAPS.index(3)
    keys = VISEME_KEYFRAMES[:, [f - 1 for f in LIP_FAPS]]
    assert vals[1, jaw] == round(keys[10, jaw] * JAW_LOUD)  # louder → wider
    assert vals[0, jaw] == round(keys[10, jaw] * JAW_QUIET)
    others = [k for k in range(len(LIP_FAPS)) if k != jaw]
    assert np.array_equal(vals[2, others], np.rint(keys[1, others]))  # the p b m key frame
    assert np.all(vals[3] == 0)  # silence is neutral
    half = lip_faps(np.array([[10, 1, 32]]), np.array([1.0]))[0]
    mix = 32 / 63 * keys[10] + 31 / 63 * keys[1]
    assert np.array_equal(half[others], np.rint(mix[others]))


def test_emotion_parse_and_track():
    span = EmotionSpan.parse("joy:30")
    assert span == EmotionSpan(expression_number("joy"), 30)
    ranged = EmotionSpan.parse("anger:40@1-2")
    assert (ranged.start, ranged.end) == (1.0, 2.0)
    for bad in ("joy:99", "nosuch:3", "joy:3@2-1", "joy:x"):
        with pytest.raises(ValueError):
            EmotionSpan.parse(bad)
    times = frame_times(300, 100)
    fap2 = fap2_track([span, ranged], times)
    assert np.all(fap2[:95, 0] == 1) and np.all(fap2[:95, 1] == 30)
    assert fap2[150, 0] == 3 and fap2[150, 1] == 40 and fap2[150, 2] == 1
    assert fap2[101, 0] == 1  # anger still fading in


def test_frame_labels_use_frame_centres():
    labels = frame_labels([("P", 0.0, 0.014), ("AA", 0.014, 0.05)], 7)
    # centres 5, 15, 25 ... ms: frame 0 is P, frame 1 (15 ms) already AA, after 50 ms silence
    assert labels.tolist() == [1, 10, 10, 10, 10, 0, 0]


def test_score_and_boundaries():
    truth = np.array([0, 0, 1, 1, 1, 10, 10, 10, 0, 0])
    pred = np.array([0, 1, 1, 1, 10, 10, 10, 10, 0, 0])
    s = score(pred, truth)
    assert s.accuracy == pytest.approx(0.8)
    assert s.speech_silence_accuracy == pytest.approx(0.9)
    assert s.true_boundaries == 3 and s.matched_boundaries == 3
    assert s.boundary_error_ms == pytest.approx(20 / 3)
    assert s.boundary_bias_ms == pytest.approx(-20 / 3)
    table = boundary_errors(pred, truth, pairs=True)
    assert table[:, 0].tolist() == [0, 1, 10] and table[:, 1].tolist() == [1, 10, 0]
    assert score(pred[:5], truth).accuracy == pytest.approx(0.5)  # short prediction padded


def test_fill_inner_silence_and_quiet_to_silence():
    energy = np.full(40, -10.0)
    energy[30:] = -90.0
    segs = [PhoneSegment("AA", 0.0, 0.1), PhoneSegment("SIL", 0.1, 0.14),
            PhoneSegment("T", 0.14, 0.4)]
    filled = fill_inner_silence(segs, energy, -35.0)
    assert [s.phone for s in filled] == ["AA", "T"]
    assert fill_inner_silence(segs, energy - np.r_[np.zeros(10), 60, 60, 60, 60,
                                                   np.zeros(26)], -35.0) == segs  # quiet
    assert fill_inner_silence(segs, energy, float("-inf")) == filled
    assert filled[0].end == pytest.approx(0.12)
    quiet = quiet_to_silence(filled, energy, -40.0, time_offset=0.0)
    assert [s.phone for s in quiet] == ["AA", "T", "SIL"]
    assert quiet[-1].start == pytest.approx(0.3)


def test_spell_out():
    assert spell_out("shop") == "SH AA P"
    assert spell_out("kite") == "K IH T"
    assert spell_out("") == "AH"


def test_spectral_flux_peaks_at_the_change():
    sr = 16000
    t = np.arange(int(0.4 * sr)) / sr
    noise = 0.3 * np.random.default_rng(1).standard_normal(len(t))
    # a 300 Hz tone, then white noise from 0.213 s on
    x = np.where(t < 0.213, 0.5 * np.sin(2 * np.pi * 300 * t), noise)
    flux = spectral_flux(x.astype(np.float32))
    assert len(flux) == 80
    assert abs((np.argmax(flux[2:-2]) + 2) * 0.005 - 0.213) <= 0.01
    assert spectral_flux(np.zeros(100)).size == 1
