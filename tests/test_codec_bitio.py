"""Bit I/O, start-code stuffing and the 22-zero marker-stuffing filter (facts §1.3, §3.7)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mpeg4fa.errors import BitReadError
from mpeg4fa.fap.bitio import BitReader, BitWriter, StuffingReader, StuffingWriter

fields = st.lists(st.integers(1, 32).flatmap(
    lambda n: st.tuples(st.just(n), st.integers(0, (1 << n) - 1))), max_size=60)


@given(fields)
def test_fields_round_trip(items):
    w = BitWriter(8)
    for n, v in items:
        w.write(n, v)
    r = BitReader(w.to_bytes())
    assert [r.read(n) for n, _ in items] == [v for _, v in items]
    assert r.pos == w.pos == sum(n for n, _ in items)


@pytest.mark.parametrize(("used", "pattern"), [(0, "01111111"), (7, "0"), (1, "0111111"),
                                               (5, "011")])
def test_next_start_code_stuffing(used, pattern):
    w = BitWriter()
    w.write(used, 0) if used else None
    w.next_start_code()
    assert "".join(map(str, w.bits[used:w.pos])) == pattern
    assert w.pos % 8 == 0


def test_nextbits_bytealigned_skips_a_whole_byte_when_aligned():
    r = BitReader(bytes([0x7F, 0x00, 0x00, 0x01, 0xBB]))
    assert r.nextbits_bytealigned() == 0x000001BB  # V-BUF: assumes the 0x7F byte
    r.pos = 3
    assert r.nextbits_bytealigned() == 0x000001BB
    assert BitReader(bytes([0, 0, 1, 0xBB])).nextbits_bytealigned() is None


def test_read_past_end_names_the_bit():
    r = BitReader(b"\xff")
    r.read(5)
    with pytest.raises(BitReadError, match="bit 5"):
        r.read(4)


def test_read_bits_matches_read():
    data = bytes(range(7, 40))
    a, b = BitReader(data, 3), BitReader(data, 3)
    bits = a.read_bits(77)
    assert int("".join(map(str, bits)), 2) == b.read(77)


def test_find_start_code():
    data = b"\x12\x00\x00\x01\xb1\x00\x00\x01\xbb\x00"
    assert BitReader(data).find_start_code((0x1BB,), 0) == 40
    assert BitReader(data).find_start_code((0x1BA,), 0) is None


@given(st.lists(st.integers(0, 1), max_size=400), st.integers(0, 30))
def test_stuffing_filter_round_trip(bits, leading_zeros):
    bits = [0] * leading_zeros + bits
    w = BitWriter()
    sw = StuffingWriter(w)
    for b in bits:
        sw.put(b)
    out = "".join(map(str, w.bits[:w.pos]))
    assert "0" * 23 not in out  # start-code emulation is impossible
    r = BitReader(w.to_bytes())
    sr = StuffingReader(r)
    assert [sr.get() for _ in bits] == bits


def test_stuffing_reader_rejects_missing_marker():
    w = BitWriter()
    w.write(24, 0)
    sr = StuffingReader(BitReader(w.to_bytes()))
    with pytest.raises(BitReadError, match="stuffing"):
        for _ in range(24):
            sr.get()


def test_write_rejects_oversized_value():
    with pytest.raises(ValueError):
        BitWriter().write(3, 8)
    assert np.array_equal(BitWriter().bits[:0], [])
