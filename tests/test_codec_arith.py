"""The adaptive arithmetic coder (facts §4): round trips, model update, known bytes."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mpeg4fa.fap.fba.arithmetic import (
    ERR_STUFFING,
    LOOKAHEAD_BITS,
    MAX_FREQUENCY,
    OK,
    ZERO_RUN_LIMIT,
    ModelSet,
    _update,
    decode_segment,
    encode_segment,
    segment_capacity,
)
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import FbaWriter
from mpeg4fa.fap.fba.syntax import FaceFrame, IntraHeader, PlaneHeader, Ranges


def _round_trip(sizes, models, symbols, adapt, follow: int = 1):
    """Encode one segment, follow it with ``follow`` (1, or 0 for zero padding), decode."""
    enc = ModelSet(np.array(sizes))
    bits = np.zeros(segment_capacity(len(symbols)) + 64, dtype=np.uint8)
    pos = encode_segment(bits, 0, enc.cum, enc.off, enc.nsym, models, symbols, adapt)
    assert pos > 0
    trailing = pos - 1 - int(np.flatnonzero(bits[:pos])[-1]) if bits[:pos].any() else pos
    bits[pos] = follow
    buf = np.packbits(bits[:pos + LOOKAHEAD_BITS + 2])
    dec = ModelSet(np.array(sizes))
    out = np.zeros(len(symbols), dtype=np.int64)
    end, status = decode_segment(buf, pos + 16, 0, dec.cum, dec.off, dec.nsym, models, adapt,
                                 out)
    return pos, end, status, out, enc, dec, trailing


@settings(max_examples=150, deadline=None)
@given(st.lists(st.integers(1, 3721), min_size=1, max_size=6).flatmap(
    lambda sizes: st.tuples(st.just(sizes), st.lists(
        st.integers(0, len(sizes) - 1).flatmap(
            lambda m: st.tuples(st.just(m), st.integers(0, sizes[m] - 1))), max_size=300))),
    st.booleans())
@example(case=([1, 1, 1, 194, 2134], [(4, 3), (4, 4), (4, 0), (3, 159), (3, 168)]),
         adapt=False)  # ends in zeros: trips the look-ahead when zeros follow
def test_segment_round_trip(case, adapt):
    sizes, pairs = case
    models = np.array([m for m, _ in pairs], dtype=np.int64)
    symbols = np.array([s for _, s in pairs], dtype=np.int64)
    pos, end, status, out, enc, dec, trailing = _round_trip(sizes, models, symbols, adapt)
    assert status == OK
    assert end == pos  # the decoder is exactly 14 bits ahead at the end (§3.6)
    assert np.array_equal(out, symbols)
    assert np.array_equal(enc.cum, dec.cum)
    # followed by zeros instead, the decoder's look-ahead trips exactly when the segment
    # ends in ZERO_RUN_LIMIT − LOOKAHEAD_BITS + 1 or more zeros (the hazard that
    # FbaWriter.find_hazard steers the encoder around)
    _, _, zero_status, zero_out, _, _, _ = _round_trip(sizes, models, symbols, adapt, follow=0)
    if trailing >= ZERO_RUN_LIMIT - LOOKAHEAD_BITS + 1:
        assert zero_status == ERR_STUFFING
    else:
        assert zero_status == OK and np.array_equal(zero_out, symbols)


def test_long_skewed_segment_halves_models():
    rng = np.random.default_rng(0)
    symbols = np.clip(rng.normal(30, 1, 40000).astype(np.int64), 0, 60)
    models = np.zeros(symbols.shape[0], dtype=np.int64)
    pos, end, status, out, enc, _, _ = _round_trip([61], models, symbols, True)
    assert status == OK and end == pos and np.array_equal(out, symbols)
    assert enc.cum[0] <= MAX_FREQUENCY
    p = np.bincount(symbols) / symbols.shape[0]
    entropy = -(p[p > 0] * np.log2(p[p > 0])).sum()  # ≈ 2.1 bits, vs log2(61) ≈ 5.9
    assert entropy * symbols.shape[0] < pos < 1.02 * entropy * symbols.shape[0]


def test_update_halves_at_the_limit():
    ms = ModelSet(np.array([3]))
    ms.cum[:] = [MAX_FREQUENCY, 8000, 2, 0]  # freqs 8383, 7998, 2
    _update(ms.cum, 0, 3, 1)
    # halved (f + 1) / 2 -> 4192, 3999, 1; then symbol 1 counted
    assert list(ms.table(0)) == [4192 + 4000 + 1, 4000 + 1, 1, 0]


def test_out_of_range_symbol_is_reported():
    ms = ModelSet(np.array([5]))
    bits = np.zeros(256, dtype=np.uint8)
    pos = encode_segment(bits, 0, ms.cum, ms.off, ms.nsym, np.zeros(2, dtype=np.int64),
                         np.array([1, 5]), True)
    assert pos == -2


def test_worked_example_bytes():
    """§4.11: open_jaw only, fap_quant 1, 25 fps, default ranges, 100 then 108."""
    mask = np.zeros(68, dtype=bool)
    mask[2] = True
    ranges = Ranges()
    ranges.install_defaults_if_unset(1)
    ranges.set_ve_scaled(1)

    def frame(v):
        x = np.zeros(68, dtype=np.int64)
        x[2] = v
        return FaceFrame(x, np.zeros(4, dtype=np.int64), np.zeros(6, dtype=np.int64))

    w = FbaWriter()
    w.intra(PlaneHeader(True, 1, (25, 0, 0)), IntraHeader(1, (0, 1) + (0,) * 8, mask),
            frame(100), 0, ranges=ranges, flags=(False,) * 4,
            codes=np.zeros((4, 68), dtype=np.int64))
    w.predictive(PlaneHeader(False), frame(108), 1)
    data = w.finish()
    assert data.hex() == "000001bab190019600024924" "9007d027f2000001b1"
    assert list(decode_fba(data).sequence.values[:, 2]) == [100, 108]
