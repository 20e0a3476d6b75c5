"""Bad input: typed errors naming bit offset and frame, resynchronisation, fuzzing, EPF
errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa.conformance import DEFAULT_DIR
from mpeg4fa.errors import BitReadError, EpfError, FapRangeError, FbaStreamError, Mpeg4faError
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoderOptions, encode_fba
from mpeg4fa.fap.fba.epf import encode_with_epf, parse_epf
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import talking_head

GOLDEN = (DEFAULT_DIR / "streams" / "time_codes.fba").read_bytes()
VIS = (DEFAULT_DIR / "streams" / "viseme_expression.fba").read_bytes()


def test_not_an_fba_stream():
    with pytest.raises(FbaStreamError, match="fba_object_start_code"):
        decode_fba(b"RIFF....")


@pytest.mark.parametrize("cut", [5, 40, 200, len(GOLDEN) - 5])
def test_truncated_stream_names_offset_and_frame(cut):
    with pytest.raises(FbaStreamError) as info:
        decode_fba(GOLDEN[:cut])
    exc = info.value
    assert exc.bit_offset is not None and exc.bit_offset <= 8 * cut + 16
    assert exc.frame is not None
    assert f"frame {exc.frame}" in str(exc)


def test_corrupted_marker_bit_is_reported():
    data = bytearray(GOLDEN)
    # the first intra frame's group-1 marker bit: start code + stuffing (40 bits), plane
    # start code (32), header 1+2+1+13+1+18+1 bits, fap_quant 5 bits
    pos = 72 + 37 + 5
    data[pos // 8] &= ~(0x80 >> (pos % 8))
    with pytest.raises(FbaStreamError, match="marker bit") as info:
        decode_fba(bytes(data))
    assert info.value.bit_offset == pos and info.value.frame == 0


def test_resync_skips_to_the_next_intra_frame():
    good = decode_fba(GOLDEN)
    data = bytearray(GOLDEN)
    at = int(good.bit_offset[60]) // 8
    data[at:at + 6] = bytes(6)
    with pytest.raises(FbaStreamError):
        decode_fba(bytes(data))
    result = decode_fba(bytes(data), errors="resync")
    [lost] = result.lost
    # resumes at the plane start code of the intra frame 100 (after its stuffing)
    assert lost.frame == 60 and abs(lost.bit_offset - good.bit_offset[60]) < 48
    assert lost.resume_bit == (good.bit_offset[100] | 7) + 1
    # frames before the damage (59 shares a byte with it) and from 100 on survive
    tail = len(good.sequence) - 100
    assert len(result.sequence) == 60 + tail
    assert np.array_equal(result.sequence.values[-tail:], good.sequence.values[100:])
    assert np.array_equal(result.sequence.values[:59], good.sequence.values[:59])


def test_p_frame_before_intra_is_an_error():
    data = bytes.fromhex("000001ba") + bytes([0b00100000, 0]) + bytes.fromhex("000001b1")
    with pytest.raises(FbaStreamError, match="before the first intra"):
        decode_fba(data)


def test_body_paramset_is_rejected_clearly():
    data = bytes.fromhex("000001ba") + bytes([0b11000000, 0]) + bytes.fromhex("000001b1")
    with pytest.raises(FbaStreamError, match="paramset 10"):
        decode_fba(data)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([GOLDEN, VIS]), st.lists(st.tuples(st.integers(0, 10**6),
                                                          st.integers(0, 255)), max_size=8),
       st.integers(0, 10**6), st.booleans())
def test_fuzzed_streams_fail_cleanly(base, edits, cut, resync):
    data = bytearray(base)
    for pos, value in edits:
        data[pos % len(data)] = value
    data = bytes(data[:max(4, cut % (len(data) + 1))])
    try:
        result = decode_fba(data, errors="resync" if resync else "strict")
    except FbaStreamError:
        return
    # whatever decodes is bounded by what the input can hold
    assert len(result.sequence) <= 8 * len(data)


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_after_start_code(tail):
    data = bytes.fromhex("000001ba") + tail
    try:
        result = decode_fba(data, errors="resync")
    except FbaStreamError as exc:
        assert exc.bit_offset is None or exc.bit_offset <= 8 * len(data) + 32
    else:
        assert len(result.sequence) <= 2 * len(data)


def test_stream_decoder_feed_waits_for_data_and_rejects_garbage():
    data = encode_fba(talking_head(30, seed=1), FbaEncoderOptions(quant=4))
    dec = FbaStreamDecoder()
    assert dec.feed(data[:3]) == []
    frames = dec.feed(data[3:len(data) // 2])
    frames += dec.feed(data[len(data) // 2:], final=True)
    assert len(frames) == 30
    with pytest.raises(FbaStreamError):
        FbaStreamDecoder().feed(b"\x00\x00\x01\xb6junk")
    with pytest.raises((FbaStreamError, BitReadError)):
        FbaStreamDecoder().feed(data[:len(data) // 2], final=True)


# -- EPF --------------------------------------------------------------------------------

def _jaw(values):
    seq = FapSequence.empty(len(values), 25.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = values
    return seq


EPF_HEAD = "FBM 1\nFFR 0\nISI 1\nFRR 25 0 0\nFQU 1\nFMT 0 1 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 " \
           "0 0 0 0 0 0 0 0\n"


def test_epf_unknown_and_body_tags(tmp_path):
    with pytest.raises(EpfError, match="unknown tag 'XYZ'") as info:
        parse_epf("FBM 1\nXYZ 3\n", "p.epf")
    assert info.value.line == 2
    with pytest.raises(EpfError, match="BAP"):
        parse_epf("FBM 1\nBQU 3\n")
    with pytest.raises(EpfError, match="integer"):
        parse_epf("FBM 1\nFQU x\n")
    with pytest.raises(EpfError, match="outside 0..31"):
        parse_epf("FBM 1\nFQU 40\n")


def test_epf_value_outside_fixed_range_names_frame_and_fap():
    tight = "FIX " + " ".join(["60"] * 66) + "\nFIN " + " ".join(["-60"] * 66) + \
            "\nFPX " + " ".join(["60"] * 66) + "\nFPN " + " ".join(["-60"] * 66) + "\n"
    epf = parse_epf(EPF_HEAD + tight + "FBM 1\nFFR 1\nISI 0\n")
    assert encode_with_epf(epf, _jaw([100, 120]))  # 25 then +5 levels: fits ±60
    with pytest.raises(FapRangeError) as info:
        encode_with_epf(epf, _jaw([100, 400]))  # +75 levels > 60
    assert info.value.frame == 1 and "FAP 3" in str(info.value)


def test_epf_needs_the_frames_it_names():
    epf = parse_epf(EPF_HEAD + "FBM 1\nFFR 9\nISI 0\n")
    with pytest.raises(EpfError, match="frame 9"):
        encode_with_epf(epf, _jaw([1, 2]))


def test_errors_are_mpeg4fa_errors():
    assert issubclass(FbaStreamError, Mpeg4faError) and issubclass(EpfError, Mpeg4faError)
