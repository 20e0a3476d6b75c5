"""The DCT mode inside the fba_object stream: encode/decode, packets, seeking from intra
planes, mask changes, skipped frames, resync and fuzzing of corrupted streams."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa._tools.dct_train import speech_like
from mpeg4fa.errors import FbaStreamError, Mpeg4faError, ParameterError
from mpeg4fa.fap.dct.coder import (
    DctDecoder,
    DctEncoderOptions,
    DctFbaEncoder,
    encode_dct_fba,
    encode_dct_fba_packets,
)
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.fba.rate_control import shown
from mpeg4fa.fap.fba.syntax import DCT_CODING, FBA_OBJECT_PLANE_START_CODE, FBA_OBJECT_START_CODE
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import talking_head
from mpeg4fa.fap.tables import QP


def _talk(frames: int = 120, seed: int = 5) -> FapSequence:
    return speech_like(frames, 30.0, seed=seed, lips=False)


def _encode(seq: FapSequence, **options):
    return DctFbaEncoder(DctEncoderOptions(**options)).encode(seq)


@pytest.mark.parametrize("quant", [1, 4, 17])
def test_decoder_reproduces_the_encoder_reconstruction(quant):
    seq = _talk(150)
    res = _encode(seq, quant=quant, intra_period=64)
    dec = decode_fba(res.data)
    assert dec.sequence.equals(res.reconstruction)
    assert [info.coding_type for info in dec.frames[:1]] == [DCT_CODING]
    assert list(np.flatnonzero(dec.is_intra)) == res.intra_frames == [0, 64, 128]
    # categorical FAP 1/2 fields are lossless, blend and intensities within a few steps
    assert np.array_equal(dec.sequence.viseme[:, [0, 1, 3]], seq.viseme[:, [0, 1, 3]])
    assert np.abs(dec.sequence.viseme[:, 2] - seq.viseme[:, 2]).max() <= 3 * quant + 2


def test_third_party_sequences_round_trip(shared_data):
    for path in sorted((shared_data / "fap").rglob("*.fap")):
        seq = read_fap(path)
        # max_error 4 QP steps = 2 DC steps Q = QP·fap_quant (AC step Q/3)
        res = _encode(seq, quant=2, max_error=4, masks=False)
        dec = decode_fba(res.data).sequence
        assert dec.equals(res.reconstruction), path.name
        assert np.array_equal(dec.mask, seq.mask), path.name
        low = seq.mask.copy()
        low[:, :2] = False
        err = (np.abs(dec.values - seq.values) / (QP * 2))[low]
        assert err.size == 0 or err.max() <= 2.0, path.name


def test_masks_changing_mid_segment_start_an_intra_segment():
    seq = _talk(60)
    seq.mask[23:, 18:22] = False  # eyelids stop being sent at frame 23
    seq.mask[41:, 19] = True
    res = _encode(seq, quant=3, masks=False)
    dec = decode_fba(res.data)
    assert list(np.flatnonzero(dec.is_intra)) == [0, 23, 41]
    assert np.array_equal(dec.sequence.mask, seq.mask)
    assert dec.sequence.equals(res.reconstruction)


def test_skipped_frames_and_time_codes_survive():
    seq = _talk(40)
    seq.frame_numbers[20:] += 5
    res = _encode(seq, quant=4, time_codes=True)
    dec = decode_fba(res.data)
    assert dec.sequence.frame_numbers.tolist() == seq.frame_numbers.tolist()
    assert dec.sequence.equals(res.reconstruction)


def test_planes_before_start_codes_are_padded_so_no_frame_is_lost():
    # every length gives a different position of the last plane inside its byte
    for n in range(17, 33):
        seq = _talk(n)
        for opts in ({"intra_period": 16}, {"intra_period": 0, "start_codes": False}):
            res = _encode(seq, quant=5, **opts)
            assert len(decode_fba(res.data)) == n


@pytest.mark.parametrize("per_frame", [False, True])
def test_packets_decode_one_by_one(per_frame):
    # 40 frames, intra every 32: segments at 0, 16 and 32 (8 frames)
    seq = _talk(40)
    options = DctEncoderOptions(quant=4, intra_period=32, plane_per_frame=per_frame)
    res = DctFbaEncoder(options).encode(seq, packetised=True)
    starts = list(range(40)) if per_frame else [0, 16, 32]
    assert len(res.packets) == len(starts)
    dec = FbaStreamDecoder()
    frames = [f for p in res.packets for f in dec.decode_packet_frames(p)]
    assert [f.frame_number for f in frames] == list(range(40))
    got = FapSequence.from_frames(frames, 30.0)
    assert got.equals(res.reconstruction)
    assert len(decode_fba(res.data)) == 40
    config, units = encode_dct_fba_packets(seq, options)
    assert dec.decode_packet_frames(config) == [] and [u.data for u in units] == res.packets
    assert [u.index for u in units] == starts
    assert decode_fba(config + b"".join(res.packets) + b"\x00\x00\x01\xb1").sequence.equals(
        res.reconstruction)
    if not per_frame:  # a unit of 16 frames is never cut down to one
        with pytest.raises(ParameterError, match="decode_packet_frames"):
            FbaStreamDecoder().decode_packet(res.packets[0])


def test_streaming_feed_byte_by_byte():
    seq = _talk(50)
    data = encode_dct_fba(seq, DctEncoderOptions(quant=6, intra_period=32))
    dec = FbaStreamDecoder()
    frames = []
    for k in range(len(data)):
        frames += dec.feed(data[k:k + 1], final=k == len(data) - 1)
    assert dec.finished
    assert FapSequence.from_frames(frames, 30.0).equals(decode_fba(data).sequence)


def test_streaming_feed_of_segments_longer_than_two_kilobytes():
    # white noise in all 66 low-level FAPs at the finest step: each 16-frame segment plane
    # is about 20,000 bits, more than a chunk-fed decoder has when it starts on it
    seq = _talk(64, seed=9)
    rng = np.random.default_rng(0)
    values = seq.values.copy()
    values[:, 2:] = rng.integers(-400, 400, (len(values), 66))
    mask = np.ones_like(seq.mask)
    noisy = FapSequence(values, mask, seq.viseme, seq.expression, frame_rate=30.0)
    data = encode_dct_fba(noisy, DctEncoderOptions(quant=1, rd_lambda=0))
    assert len(data) * 8 / 4 > 16384
    dec = FbaStreamDecoder()
    frames = []
    for k in range(0, len(data), 97):
        frames += dec.feed(data[k:k + 97])
    frames += dec.feed(b"", final=True)
    assert FapSequence.from_frames(frames, 30.0).equals(decode_fba(data).sequence)


def _intra_plane_offsets(data: bytes) -> list[int]:
    code = FBA_OBJECT_PLANE_START_CODE.to_bytes(4, "big")
    out, at = [], data.find(code)
    while at >= 0:
        out.append(at)
        at = data.find(code, at + 1)
    return out


def test_decoding_starts_at_any_intra_segment():
    seq = _talk(130)
    res = _encode(seq, quant=4, intra_period=32)
    full = decode_fba(res.data).sequence
    offsets = _intra_plane_offsets(res.data)
    assert len(offsets) == len(res.intra_frames) == 5
    for at, first in zip(offsets, res.intra_frames, strict=True):
        tail = FBA_OBJECT_START_CODE.to_bytes(4, "big") + b"\x7f" + res.data[at:]
        part = decode_fba(tail).sequence
        assert len(part) == len(seq) - first
        assert np.array_equal(part.values, full.values[first:])
        assert np.array_equal(part.viseme, full.viseme[first:])
        assert np.array_equal(part.expression, full.expression[first:])


def test_corruption_is_reported_with_bit_offset_and_resync_recovers():
    seq = _talk(130)
    res = _encode(seq, quant=4, intra_period=32)
    full = decode_fba(res.data).sequence
    offsets = _intra_plane_offsets(res.data)
    bad = bytearray(res.data)
    for k in range(offsets[1] + 12, offsets[1] + 40):
        bad[k] = 0x00  # wipe part of the second intra segment
    with pytest.raises(FbaStreamError) as exc:
        decode_fba(bytes(bad))
    assert exc.value.bit_offset is not None and exc.value.frame is not None
    got = decode_fba(bytes(bad), errors="resync")
    assert got.lost and got.lost[0].resume_bit == 8 * offsets[2]
    tail = len(seq) - res.intra_frames[2]
    assert np.array_equal(got.sequence.values[-tail:], full.values[-tail:])


def test_truncated_stream_raises_a_typed_error():
    data = encode_dct_fba(_talk(40), DctEncoderOptions(quant=4))
    for cut in (10, len(data) // 3, len(data) - 6):
        with pytest.raises(FbaStreamError):
            decode_fba(data[:cut])


def test_decoder_logs_segments_for_inspection():
    seq = _talk(40)
    data = encode_dct_fba(seq, DctEncoderOptions(quant=4))
    from mpeg4fa.fap.bitio import BitReader
    from mpeg4fa.fap.fba.syntax import read_intra_header, read_plane_header

    r = BitReader(data, 32)
    read_plane_header(r)
    dec = DctDecoder()
    dec.decode_intra(r, read_intra_header(r), 0)
    record = dec.segments[0].as_dict()
    assert record["frame"] == 0 and record["length"] == 16 and record["type"] == "I"
    assert record["viseme_events"].startswith("0:(")
    rows = dec.segments[0].track_rows()
    assert [t["track"] for t in rows] == [
        "viseme_blend", "expression_intensity1", "expression_intensity2", "fap19", "fap20",
        "fap21", "fap22", "fap48", "fap49", "fap50"]
    assert record["bits"] == record["header_bits"] + sum(
        t["dc_bits"] + t["ac_bits"] for t in rows)
    levels = dec.segments[0].segment.levels
    assert rows[3]["dc"] == levels[3, 0]
    assert rows[3]["ac"].split() == [str(v) for v in levels[3, 1:len(rows[3]["ac"].split()) + 1]]


def test_inspect_shows_segments(tmp_path):
    from mpeg4fa.probe import probe

    path = tmp_path / "talk.fba"
    path.write_bytes(encode_dct_fba(_talk(40), DctEncoderOptions(quant=4)))
    info = probe(path, show_frames=True)
    assert info["coding"] == "dct" and info["frame_count"] == 40
    assert [s["frame"] for s in info["segments"]] == [0, 16, 32]
    assert [s["type"] for s in info["segments"]] == ["I", "P", "P"]
    assert len(info["segment_tracks"]) == 3 * 10
    # one plane per segment: it holds the segment's bits and skips the segment's other
    # frames (15 = 1111 0000), which its data fills: they have no bits of their own
    frames = info["frames"]
    assert [f["index"] for f in frames if f["bits"]] == [0, 16, 32]
    assert [f["skip"] for f in frames if f["bits"]] == [0, 0, 0]
    assert [f["pts"] for f in frames] == [k / 30 for k in range(40)]
    assert frames[16]["bits"] == 12 + info["segments"][1]["bits"]  # 4 + 8 skip bits
    assert info["planes"] == 3


def test_inspect_of_the_per_frame_layout(tmp_path):
    from mpeg4fa.probe import probe

    path = tmp_path / "talk.fba"
    path.write_bytes(encode_dct_fba(_talk(40), DctEncoderOptions(quant=4,
                                                                 plane_per_frame=True)))
    info = probe(path, show_frames=True)
    assert info["frame_count"] == info["planes"] == 40
    frame_bits = {f["index"]: f["bits"] for f in info["frames"]}
    assert frame_bits[17] in (4, 8) and frame_bits[16] == 4 + info["segments"][1]["bits"]


_GOLDEN = encode_dct_fba(_talk(48, seed=9), DctEncoderOptions(quant=3, intra_period=16))


@given(st.lists(st.tuples(st.integers(5, len(_GOLDEN) - 1), st.integers(0, 255)),
                min_size=1, max_size=6),
       st.sampled_from(["strict", "resync"]))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzzed_streams_fail_cleanly(mutations, mode):
    data = bytearray(_GOLDEN)
    for at, value in mutations:
        data[at] = value
    try:
        res = decode_fba(bytes(data), errors=mode)
    except Mpeg4faError:
        return
    # whatever decodes is bounded by what the bytes can hold: a plane (at least 4 bits)
    # stands for at most one segment (16 frames)
    assert len(res) <= 16 * 2 * len(data)


@st.composite
def _sequences(draw):
    n = draw(st.integers(1, 40))
    seq = FapSequence.empty(n, 25.0)
    faps = draw(st.lists(st.integers(1, 68), min_size=0, max_size=6, unique=True))
    change = draw(st.integers(0, n))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
    for f in faps:
        seq.mask[:, f - 1] = True
        if f > 2:
            limit = int(1860 * QP[f - 1])
            seq.values[:, f - 1] = rng.integers(-limit, limit + 1, n)
    if faps:
        seq.mask[change:, faps[0] - 1] = False
    seq.viseme[:] = np.stack([rng.integers(0, 15, n), rng.integers(0, 15, n),
                              rng.integers(0, 64, n), rng.integers(0, 2, n)], axis=1)
    seq.expression[:] = np.stack([rng.integers(0, 7, n), rng.integers(0, 64, n),
                                  rng.integers(0, 7, n), rng.integers(0, 64, n),
                                  rng.integers(0, 2, n), rng.integers(0, 2, n)], axis=1)
    return seq


@given(_sequences(), st.integers(0, 31), st.sampled_from([0, 7, 16]))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_any_valid_sequence_encodes_and_decodes(seq, quant, period):
    res = _encode(seq, quant=quant, intra_period=period, masks=False)
    dec = decode_fba(res.data).sequence
    assert dec.equals(res.reconstruction)
    assert np.array_equal(dec.mask, seq.mask)
    vm, em = seq.mask[:, 0], seq.mask[:, 1]
    assert np.array_equal(dec.viseme[vm][:, [0, 1, 3]], seq.viseme[vm][:, [0, 1, 3]])
    assert np.array_equal(dec.expression[em][:, [0, 2, 4, 5]],
                          seq.expression[em][:, [0, 2, 4, 5]])


def test_frame_rate_only_in_the_first_intra_plane_at_30_fps():
    """repeat_frame_rate=False: the later intra planes of a 30 fps stream leave the rate
    out (13 bits each, less what the stuffing before their start codes takes back), the
    decoded frames and their rate are the same."""
    seq = _talk(150)
    every = _encode(seq, quant=4, intra_period=48, repeat_frame_rate=True)
    once = _encode(seq, quant=4, intra_period=48, repeat_frame_rate=False)
    a, b = decode_fba(every.data), decode_fba(once.data)
    assert b.sequence.equals(a.sequence) and b.sequence.equals(once.reconstruction)
    assert set(b.frame_rates.tolist()) == {30.0}
    assert int(a.is_intra.sum()) == 4 and len(once.data) < len(every.data)


def _rms(decoded: FapSequence, source: FapSequence) -> float:
    low = source.mask.copy()
    low[:, :2] = False
    diff = (decoded.values.astype(np.float64) - source.values)[low]
    return float(np.sqrt(np.mean(diff ** 2)))


def test_rms_budget_holds_and_every_intra_segment_decodes(shared_data):
    """Rate control (max_rms) on the synthetic talk and two third-party files: the stream
    decodes to the encoder's reconstruction, its RMS error is within the budget and close
    to it (the λ search spends what it may), intra segments are at most 2 s apart (the
    default), selects and flags are exact, and decoding can start at every intra plane."""
    talk = talking_head(300, 30.0, seed=2)
    seqs = [(talk, 65.0), (read_fap(shared_data / "fap" / "xface" / "anger.fap"), 20.0),
            (read_fap(shared_data / "fap" / "vreng" / "eyes.fap"), 10.0)]
    for seq, budget in seqs:
        res = _encode(seq, max_rms=budget)
        dec = decode_fba(res.data)
        assert dec.sequence.equals(res.reconstruction)
        assert 0.8 * budget <= _rms(dec.sequence, seq) <= budget
        vm = seq.mask[:, 0]
        assert np.array_equal(dec.sequence.viseme[vm][:, [0, 1, 3]],
                              seq.viseme[vm][:, [0, 1, 3]])
        starts = list(np.flatnonzero(dec.is_intra))
        assert starts == res.intra_frames
        assert max(np.diff([*starts, len(seq)])) <= 2 * seq.frame_rate
        for at, first in zip(_intra_plane_offsets(res.data), starts, strict=True):
            tail = FBA_OBJECT_START_CODE.to_bytes(4, "big") + b"\x7f" + res.data[at:]
            assert np.array_equal(decode_fba(tail).sequence.values,
                                  dec.sequence.values[first:])


def test_rate_control_spends_fewer_bits_than_rounding_at_the_same_rms():
    """At the RMS plain rounding gives at fap_quant 8, the rate–distortion choice (finer
    steps, fap_quant ≤ 5; its λ moves error to where it saves the most bits) needs at least
    10 % fewer bits; blend stays within max_error_high units."""
    seq = talking_head(300, 30.0, seed=2)
    plain = _encode(seq, quant=8, rd_lambda=0, rd_lambda_high=0)
    budget = _rms(decode_fba(plain.data).sequence, seq)
    rd = _encode(seq, max_rms=budget)
    assert rd.quants[0] <= 5
    assert _rms(decode_fba(rd.data).sequence, seq) <= budget
    assert len(rd.data) < 0.9 * len(plain.data)
    blend = np.abs(rd.reconstruction.viseme[:, 2] - seq.viseme[:, 2])
    assert blend.max() <= 3


def test_unreachable_rms_budget_is_a_parameter_error():
    seq = talking_head(60, 30.0, seed=2)
    with pytest.raises(Mpeg4faError, match="even at fap_quant 1"):
        _encode(seq, max_rms=0.01)
    res = _encode(seq, quant=0, max_rms=100.0)  # fap_quant 0 (acts as 1) is the only one
    assert res.quants == [0, 0]
    assert _rms(decode_fba(res.data).sequence, seq) <= 100.0


def test_intra_seconds_cut_segments_short_when_needed():
    seq = _talk(130)
    assert _encode(seq).intra_frames == [0, 48, 96]  # 2 s at 30 fps: 48 = 3 segments
    res = _encode(seq, intra_period=40, intra_seconds=None)
    assert res.intra_frames == [0, 40, 80, 120]
    assert decode_fba(res.data).sequence.equals(res.reconstruction)


def test_still_faps_are_left_out_of_a_periods_mask_and_held():
    """The eyelids between blinks (0 for whole 1.6 s periods) are left out of those intra
    periods' masks: the stream is smaller than with the source's mask, what the face shows
    (a FAP not sent keeps its value) is within half a DC step of the source, and a decoder
    starting at such an intra plane (which shows 0 for what it never got) agrees."""
    seq = talking_head(600, 30.0, seed=0)
    res, full = _encode(seq), _encode(seq, masks=False)
    assert len(res.data) < len(full.data)
    dec = decode_fba(res.data)
    held = seq.mask & ~dec.sequence.mask
    assert held[:, 18:22].sum() >= 3 * 48 * 4 and not held[:, :2].any()
    face = shown(dec.sequence)
    half = QP * 6 / 2
    assert np.all(np.abs(face.values - seq.values)[held]
                  <= np.broadcast_to(half, held.shape)[held])
    for at, first in zip(_intra_plane_offsets(res.data), res.intra_frames, strict=True):
        tail = FBA_OBJECT_START_CODE.to_bytes(4, "big") + b"\x7f" + res.data[at:]
        part = shown(decode_fba(tail).sequence)
        assert np.array_equal(part.values[held[first:]], np.zeros(held[first:].sum()))
        sent = dec.sequence.mask[first:]
        assert np.array_equal(part.values[sent], dec.sequence.values[first:][sent])
