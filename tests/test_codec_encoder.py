"""Our encoder's options and guarantees, and frame-at-a-time decoding."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.errors import FapRangeError, FbaStreamError
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.fba.encoder import (
    FbaEncoder,
    FbaEncoderOptions,
    encode_fba,
    encode_fba_packets,
    frame_rate_fields,
)
from mpeg4fa.fap.fba.predictive import quantize
from mpeg4fa.fap.fba.syntax import frame_rate_value
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import full_face, talking_head
from mpeg4fa.fap.tables import QP


def _encode(seq, **options):
    result = FbaEncoder(FbaEncoderOptions(**options)).encode(seq)
    decoded = decode_fba(result.data)
    assert decoded.sequence.equals(result.reconstruction)
    return result, decoded


def _max_error(seq, recon):
    return np.abs(np.where(seq.mask, recon.values.astype(np.int64) - seq.values, 0))


def test_quantiser_matches_reference_rule():
    # 0 when |x| <= step/2, else sign * ((|x| + step/2) / step)
    assert list(quantize(np.array([-7, -5, -4, -3, 0, 2, 3, 4, 5, 6]), 4)) == \
        [-2, -1, -1, -1, 0, 0, 1, 1, 1, 2]
    assert list(quantize(np.array([-3, 3]), 0)) == [-3, 3]


@pytest.mark.parametrize("quant", [1, 4, 31])
def test_error_within_half_a_step(quant):
    seq = full_face(60, seed=3, amplitude=30)
    result, _ = _encode(seq, quant=quant, intra_period=20)
    err = _max_error(seq, result.reconstruction)[:, 2:]
    assert np.all(err <= QP[2:] * quant // 2 + QP[2:] * quant % 2)


def test_quant_zero_is_lossless():
    seq = full_face(40, seed=4, amplitude=2)
    result, decoded = _encode(seq, quant=0)
    assert decoded.sequence.equals(seq)


def test_intra_period_and_mask_changes():
    seq = talking_head(100, seed=1)
    seq.mask[50:, 47:50] = False  # head rotation stops being sent at frame 50
    seq.values[50:, 47:50] = 0
    result, decoded = _encode(seq, intra_period=30)
    assert result.intra_frames == [0, 30, 50, 80]
    assert list(np.flatnonzero(decoded.is_intra)) == [0, 30, 50, 80]
    assert all(decoded.start_code[[0, 30, 50, 80]]) and not decoded.start_code[1:30].any()
    assert decoded.frame_info(60).mask == (1, 2, 19, 20, 21, 22)


def test_p_range_overflow_starts_an_intra_frame():
    seq = FapSequence.empty(10, 25.0)
    seq.mask[:, 2] = True
    seq.values[:5, 2] = -7000
    seq.values[5:, 2] = 7000  # a change of 14000 MNS exceeds the widest P range
    result, decoded = _encode(seq, quant=2, intra_period=0)
    assert result.intra_frames == [0, 5]
    assert np.all(_max_error(seq, result.reconstruction) <= 4)


def test_large_values_raise_fap_quant_instead_of_failing():
    seq = FapSequence.empty(5, 25.0)
    seq.mask[:, 48] = True
    seq.values[:, 48] = 300000  # head_yaw: codable at fap_quant >= 1 only
    result, decoded = _encode(seq, quant=0)
    assert set(result.quants) == {1}
    assert decoded.frame_info(0).quant == 1


def test_minmax_auto_uses_decoder_defaults_until_the_data_outgrows_them():
    seq = FapSequence.empty(60, 25.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = np.arange(60) * 4
    seq.values[40:, 2] += 5000  # beyond the default I range of open_jaw (±1080 steps of 4)
    result, decoded = _encode(seq, quant=1, minmax="auto", intra_period=20)
    assert result.intra_frames == [0, 20, 40]
    assert [any(f) for f in decoded.minmax_sent] == [False, False, True]
    always, decoded = _encode(seq, quant=1, intra_period=20)
    assert [all(f) for f in decoded.minmax_sent] == [True, True, True]


def test_time_codes_and_skip_frames():
    seq = talking_head(80, 25.0, seed=2)
    seq.frame_numbers[:] = np.r_[np.arange(40), np.arange(40) + 100]  # a 60-frame gap
    result, decoded = _encode(seq, intra_period=25, time_codes=True)
    assert decoded.skip[39] == 60
    assert list(decoded.sequence.frame_numbers) == list(seq.frame_numbers)
    assert decoded.pts[40] == pytest.approx(100 / 25.0)
    assert decoded.time_codes[50] == (0, 0, 1, int(110 / 25.0))


def test_frame_rate_fields():
    assert frame_rate_fields(25.0) == (25, 0, 0)
    assert frame_rate_fields(12.5) == (12, 8, 0)
    assert frame_rate_fields(30000 / 1001) == (30, 0, 1)
    assert frame_rate_value((30, 0, 1)) == pytest.approx(29.97, abs=1e-3)
    with pytest.raises(FapRangeError):
        frame_rate_fields(300.0)


def test_lookahead_hazard_is_avoided(monkeypatch):
    """In this sequence a segment of frame 115 ends in a long zero run that the next bits
    extend to 22 inside the decoder's 14-bit look-ahead (§3.6): written as is, the stream
    desynchronises the (reference and our) decoder; the encoder moves one level instead."""
    seq = talking_head(300, seed=4)
    result, decoded = _encode(seq, quant=4, intra_period=100)
    assert result.adjusted == [(115, 2)]
    assert np.all(_max_error(seq, result.reconstruction)[:, 2:] <= 1.5 * 4 * QP[2:])

    from mpeg4fa.fap.fba.encoder import FbaWriter

    monkeypatch.setattr(FbaWriter, "find_hazard", lambda *args, **kwargs: None)
    raw = FbaEncoder(FbaEncoderOptions(quant=4, intra_period=100)).encode(seq)
    assert not raw.adjusted
    try:
        broken = decode_fba(raw.data).sequence
    except FbaStreamError:
        return
    assert not broken.equals(raw.reconstruction)


def test_reconstruction_stays_valid():
    seq = talking_head(60, seed=3)
    seq.viseme[:, 2] = 63
    result, decoded = _encode(seq, quant=8)
    assert decoded.sequence.viseme[:, 2].max() <= 63
    decoded.sequence.validate()


def test_packets_decode_one_by_one_and_concatenate_to_a_stream():
    seq = talking_head(60, seed=4)
    config, packets = encode_fba_packets(seq, FbaEncoderOptions(quant=4, intra_period=20))
    assert config == b"\x00\x00\x01\xba\x7f" and len(packets) == 60
    assert all(p[:4] == b"\x00\x00\x01\xbb" for p in packets)
    dec = FbaStreamDecoder()
    frames = [dec.decode_packet(p) for p in packets]
    stream = decode_fba(config + b"".join(packets) + b"\x00\x00\x01\xb1").sequence
    assert np.array_equal(np.array([f.values for f in frames]), stream.values)
    assert [f.frame_number for f in frames] == list(range(60))


@pytest.mark.parametrize("chunk", [1, 7, 1000])
def test_feed_in_chunks(chunk):
    seq = talking_head(120, seed=5)
    data = encode_fba(seq, FbaEncoderOptions(quant=2))
    dec = FbaStreamDecoder()
    frames = []
    for i in range(0, len(data), chunk):
        frames += dec.feed(data[i:i + chunk])
    frames += dec.feed(b"", final=True)
    assert dec.finished and len(frames) == 120
    whole = decode_fba(data).sequence
    assert np.array_equal(np.array([f.values for f in frames]), whole.values)
    assert np.array_equal(np.array([f.viseme.as_tuple() for f in frames]), whole.viseme)
