"""DCT mode building blocks: canonical Huffman codes, the transform and its exact integer
inverse, quantisation, run-length form, segmentation and the segment bit syntax."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpeg4fa._tools.dct_train import speech_like
from mpeg4fa.errors import DctStreamError, FbaTruncatedError
from mpeg4fa.fap.bitio import BitReader, BitWriter
from mpeg4fa.fap.dct.codec import read_segment, write_segment
from mpeg4fa.fap.dct.huffman import HuffmanCode, limited_lengths
from mpeg4fa.fap.dct.model import (
    DctSegment,
    SegmentContext,
    ac_runs,
    decode_values,
    from_runs,
    plan_segments,
    segment_bounds,
    track_names,
)
from mpeg4fa.fap.dct.rdo import ac_bits
from mpeg4fa.fap.dct.tables import AC, DC_DIFF, END_OF_BLOCK, ESCAPE, INTRA_DC
from mpeg4fa.fap.dct.transform import (
    FLOAT_BASIS,
    INT_BASIS,
    SEGMENT_LENGTH,
    forward,
    pad_segment,
    quantise,
    reconstruct,
)
from mpeg4fa.fap.sequence import FapSequence


# -- Huffman ---------------------------------------------------------------------------------
def test_package_merge_respects_the_limit_and_is_optimal_without_it():
    weights = [2.0 ** k for k in range(12)]
    free = limited_lengths(weights, 32)
    assert free == [11, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1]  # the Huffman code of powers of 2
    capped = limited_lengths(weights, 5)
    assert max(capped) == 5
    assert sum(2.0 ** -n for n in capped) == 1.0
    with pytest.raises(ValueError):
        limited_lengths([1.0] * 9, 3)


def test_canonical_codes_and_decoding():
    code = HuffmanCode("t", ("a", "b", "c", "d"), (2, 1, 3, 3))
    assert [row[2] for row in code.table_rows()] == ["0", "10", "110", "111"]
    assert code.code("b") == (0, 1) and code.code("d") == (7, 3)
    bits = iter([1, 1, 1, 0, 1, 0])
    assert [code.decode(lambda: next(bits)) for _ in range(3)] == ["d", "b", "a"]
    with pytest.raises(ValueError):
        HuffmanCode("bad", ("a", "b", "c"), (1, 1, 1))


def test_published_tables_are_complete_prefix_codes():
    for table in (INTRA_DC, DC_DIFF, AC):
        assert sum(2.0 ** -n for n in table.lengths) == pytest.approx(1.0)
        assert table.max_length <= 16
    assert ESCAPE in DC_DIFF and ESCAPE in AC and END_OF_BLOCK in AC
    assert INTRA_DC.symbols == tuple(range(16))
    assert all((run, 1) in AC for run in range(15))


# -- transform -------------------------------------------------------------------------------
def test_basis_is_orthonormal_and_integer_basis_is_its_rounding():
    assert np.allclose(FLOAT_BASIS @ FLOAT_BASIS.T, np.eye(SEGMENT_LENGTH))
    assert INT_BASIS[0, 0] == 4096  # 2^14 / 4
    assert INT_BASIS[1, 0] == round(2 ** 14 * np.sqrt(2 / 16) * np.cos(np.pi / 32))
    assert np.abs(INT_BASIS - FLOAT_BASIS * 2 ** 14).max() <= 0.5


def test_reconstruction_of_a_constant_and_a_known_value():
    # DC level 10 with Q=4 means X0 = 40, i.e. a constant 10 (= 40 / 4).
    levels = np.zeros((1, 16), dtype=np.int64)
    levels[0, 0] = 10
    assert reconstruct(levels, np.array([4])).tolist() == [[10] * 16]
    levels[0, 1] = 3  # AC step 4/3: X1 = 4
    expected = np.round(10 + 4 * FLOAT_BASIS[1]).astype(int)
    assert reconstruct(levels, np.array([4]))[0].tolist() == expected.tolist()


@given(st.lists(st.integers(-3000, 3000), min_size=16, max_size=16), st.integers(1, 40))
@settings(max_examples=60, deadline=None)
def test_quantisation_error_is_bounded_by_the_steps(values, q):
    x = np.array([values], dtype=np.float64)
    levels = quantise(forward(x), np.array([q]))
    y = reconstruct(levels, np.array([q]))
    # orthonormal: error energy = coefficient error energy ≤ (Q/2)² + 15 (Q/6)², plus the
    # rounding of the output to integers (≤ 0.5 per frame) and the 14-bit basis.
    bound = np.sqrt((q / 2) ** 2 + 15 * (q / 6) ** 2) + np.sqrt(16 * 0.25) + 0.5
    assert np.sqrt(((y - x) ** 2).sum()) <= bound


def test_pad_holds_the_last_value():
    assert pad_segment(np.array([[1, 2, 3]]))[0].tolist() == [1, 2] + [3] * 14
    with pytest.raises(ValueError):
        pad_segment(np.zeros((1, 17)))


# -- run-length form -------------------------------------------------------------------------
@given(st.lists(st.integers(-5, 5), min_size=15, max_size=15))
def test_runs_round_trip(ac):
    ac = np.array(ac, dtype=np.int64)
    pairs = ac_runs(ac)
    assert all(level != 0 for _, level in pairs)
    assert from_runs(pairs).tolist() == ac.tolist()


def test_ac_bits_counts_eob_only_when_needed():
    ac = np.zeros(15, dtype=np.int64)
    assert ac_bits(ac) == AC.code(END_OF_BLOCK)[1]
    ac[14] = 1
    assert ac_bits(ac) == AC.code((14, 1))[1] + 1
    ac[14] = 5000  # out of the table: ESC + run + size-coded level, then nothing
    assert ac_bits(ac) == (AC.code(ESCAPE)[1] + 4 + INTRA_DC.code(13)[1] + 13)


# -- segmentation ----------------------------------------------------------------------------
def _talk(frames: int = 70) -> FapSequence:
    return speech_like(frames, 30.0, seed=3, lips=False)


def test_segments_split_at_16_frames_mask_changes_and_intra_period():
    seq = _talk(70)
    seq.mask[40:, 48] = False  # head yaw off from frame 40
    bounds = segment_bounds(seq, intra_frames=32)
    assert bounds == [(0, 16, True), (16, 16, False), (32, 8, True), (40, 16, True),
                      (56, 14, False)]
    assert segment_bounds(seq, forced_intra={20}) == [
        (0, 16, True), (16, 4, False), (20, 16, True), (36, 4, False), (40, 16, True),
        (56, 14, False)]


def test_high_level_fields_become_events():
    seq = _talk(40)
    segs = plan_segments(seq, 2)
    first = segs[0]
    assert first.tracks[:3] == ("viseme_blend", "expression_intensity1",
                                "expression_intensity2")
    assert first.viseme_events[0][0] == 0  # intra: the initial state
    ctx = SegmentContext.after(first, None)
    assert ctx.viseme == tuple(int(v) for v in seq.viseme[15, [0, 1, 3]])


# -- bit syntax ------------------------------------------------------------------------------
def _round_trip(seq: FapSequence, q: int, **kw) -> tuple[list[DctSegment], int]:
    segs = plan_segments(seq, q, **kw)
    w = BitWriter()
    ctx = None
    for seg in segs:
        write_segment(w, seg, ctx)
        ctx = SegmentContext.after(seg, ctx)
    r = BitReader(w.to_bytes())
    ctx = None
    for seg in segs:
        got, bits = read_segment(r, intra=seg.intra, mask=seg.mask, fap_quant=q,
                                 previous=ctx, start=seg.start)
        assert got.length == seg.length
        assert np.array_equal(got.levels, seg.levels)
        assert got.viseme_events == seg.viseme_events
        assert got.expression_events == seg.expression_events
        # copied tracks (same_as_previous) cost one bit and no AC bits
        assert sum(t.ac_bits for t in bits.tracks) == sum(
            ac_bits(lv[1:]) for lv, tb in zip(got.levels, bits.tracks, strict=True)
            if tb.ac_bits)
        ctx = SegmentContext.after(got, ctx)
    assert r.pos == w.pos
    return segs, w.pos


@pytest.mark.parametrize("q", [0, 1, 3, 31])
def test_segment_syntax_round_trips(q):
    _round_trip(_talk(90), q, intra_frames=48)


def test_categorical_fields_are_lossless_and_values_close():
    seq = _talk(64)
    segs = plan_segments(seq, 1)
    ctx = None
    for seg in segs:
        dec = decode_values(seg, ctx)
        frames = slice(seg.start, seg.start + seg.length)
        assert np.array_equal(dec.viseme[:, [0, 1, 3]], seq.viseme[frames][:, [0, 1, 3]])
        assert np.array_equal(dec.expression[:, [0, 2, 4, 5]],
                              seq.expression[frames][:, [0, 2, 4, 5]])
        err = np.abs(dec.values[:, 18] - seq.values[frames, 18])  # eyelid, QP 1
        assert err.max() <= 3
        ctx = SegmentContext.after(seg, ctx)


def test_escapes_and_large_levels_round_trip():
    seq = FapSequence.empty(20, 30.0)
    seq.mask[:, 47] = True
    seq.values[:, 47] = np.where(np.arange(20) % 2, 300000, -300000)  # head pitch, huge AC
    seq.mask[:, 2] = True
    seq.values[:10, 2] = 5000
    _round_trip(seq, 1)


def test_identical_tracks_are_sent_once():
    seq = _talk(16)
    seq.values[:, 19] = seq.values[:, 18]  # right upper eyelid = left
    seg = plan_segments(seq, 2)[0]
    w = BitWriter()
    bits = write_segment(w, seg, None)
    by_name = {t.name: t for t in bits.tracks}
    assert (by_name["fap20"].dc_bits, by_name["fap20"].ac_bits) == (1, 0)
    got, _ = read_segment(BitReader(w.to_bytes()), intra=True, mask=seg.mask, fap_quant=2,
                          previous=None)
    assert np.array_equal(got.levels, seg.levels)


@pytest.mark.parametrize("before", [0, 1, 4])
@pytest.mark.parametrize("zeros", range(16))
def test_long_zero_runs_are_stuffed_so_no_start_code_is_emulated(before, zeros):
    # DC 0 and AC levels +1 are all-zero codewords ("00", "00" + sign 0): segments ending
    # in zero runs of every length up to 22, after 0..4 zeros of a plane header
    levels = np.zeros((2, 16), dtype=np.int64)
    levels[0, 13:] = 1
    levels[1, 16 - zeros:] = 1
    mask = np.zeros(68, dtype=bool)
    mask[18:20] = True
    seg = DctSegment(True, 0, 16, mask, 1, levels)
    w = BitWriter()
    w.write(before + 1, 1 << before)  # a 1 then `before` zeros (the end of a plane header)
    write_segment(w, seg, None)
    end = w.pos
    w.write(4, 0b0010)  # the next P plane header: two more zeros
    bits = "".join(map(str, w.bits[:w.pos]))
    assert "0" * 23 not in bits
    r = BitReader(w.to_bytes(), before + 1)
    got, _ = read_segment(r, intra=True, mask=mask, fap_quant=1, previous=None)
    assert np.array_equal(got.levels, levels) and r.pos == end


def test_short_last_segment_and_zero_tracks():
    seq = FapSequence.empty(5, 25.0)
    seq.mask[:, 0] = True  # only FAP 1
    seq.viseme[:, 0] = [1, 1, 2, 2, 2]
    segs, _ = _round_trip(seq, 4)
    assert [s.length for s in segs] == [5]
    assert track_names(seq.mask[0]) == ("viseme_blend",)


def test_corrupt_segments_raise_typed_errors_with_bit_offsets():
    seq = _talk(32)
    segs = plan_segments(seq, 4)
    w = BitWriter()
    write_segment(w, segs[0], None)
    data = w.to_bytes()
    # truncated
    with pytest.raises(DctStreamError) as exc:
        read_segment(BitReader(data[: len(data) // 2]), intra=True, mask=segs[0].mask,
                     fap_quant=4, previous=None, start=7)
    assert isinstance(exc.value, FbaTruncatedError) and exc.value.frame == 7
    assert exc.value.bit_offset is not None and "bit" in str(exc.value)
    # a viseme number of 15 (4 bits, only 0..14 exist) in the initial state
    bad = BitWriter()
    bad.write(1, 1)
    bad.write(4, 15)
    bad.write(30, 0)
    with pytest.raises(DctStreamError, match="outside 0..14"):
        read_segment(BitReader(bad.to_bytes()), intra=True, mask=segs[0].mask, fap_quant=4,
                     previous=None)
    # an inter segment needs a context
    with pytest.raises(DctStreamError, match="intra"):
        read_segment(BitReader(data), intra=False, mask=segs[0].mask, fap_quant=4,
                     previous=None)


@given(st.binary(min_size=0, max_size=64), st.booleans(), st.integers(0, 31),
       st.lists(st.integers(0, 67), max_size=8))
@settings(max_examples=200, deadline=None)
def test_random_bytes_parse_or_fail_cleanly(data, intra, quant, faps):
    mask = np.zeros(68, dtype=bool)
    mask[faps] = True
    previous = None if intra else SegmentContext(
        np.zeros(len(track_names(mask)), dtype=np.int64), (0, 0, 0), (0, 0, 0, 0))
    r = BitReader(data)
    try:
        seg, bits = read_segment(r, intra=intra, mask=mask, fap_quant=quant,
                                 previous=previous)
    except DctStreamError:
        return
    assert 1 <= seg.length <= 16 and r.pos <= 8 * len(data)
    assert np.abs(seg.levels).max(initial=0) <= 32767
