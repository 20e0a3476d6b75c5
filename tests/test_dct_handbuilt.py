"""A DCT-profile stream written bit by bit from docs/formats/fap-dct.md (§2 planes and
segments, §4 segment syntax, §7 tables) and mpeg4-fba-facts.md §1–§3 (start codes, plane
header, intra header): nothing here comes from mpeg4fa's encoder.

The source: FAP 3 (open_jaw, QP 4) only, 30 fps, fap_quant 1 (DC step Q = 4), frames
0–15 at 12 FAPU, frames 16–17 at 20, then a gap of three frames, frame 21 at 20. So
(§2) three segments, each carried by one plane that skips the segment's other frames:

* A, intra, frames 0–15: the plane skips 15 (``1111 0000``). X[0] = ¼·16·12 = 48, DC
  level 48/4 = 12, AC all 0; decoded x = ⌊(3·12·4·4096 + 3·2¹³) / (3·2¹⁴)⌋ = ⌊12.5⌋ = 12.
* B, inter, frames 16–17 (the gap ends it): L = 2, padded to 16 with the last value, so
  DC level 80/4 = 20, difference 8 to A's; the plane skips L − 1 + 3 = 4 (``0100``):
  the segment's second frame, then the gap.
* C, inter, frame 21: L = 1, DC difference 0, no skip.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.errors import DctTruncatedError, FbaStreamError
from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.sequence import FapSequence

FIELDS: list[tuple[str, str]] = [
    ("fba_object_start_code 0x000001BA", "00000000 00000000 00000001 10111010"),
    ("next_start_code stuffing (already aligned: a whole byte)", "01111111"),
    ("fba_object_plane_start_code 0x000001BB", "00000000 00000000 00000001 10111011"),
    # plane A: intra plane header (facts §2)
    ("is_intra", "1"), ("paramset: face", "01"),
    ("is_frame_rate", "1"), ("frame_rate 30", "00011110"), ("seconds", "0000"),
    ("frequency_offset", "0"), ("is_time_code", "0"),
    ("skip_frames", "1"), ("number_of_frames_to_skip 15 = 15 + 0", "1111 0000"),
    # intra header (facts §3.2, §3.3)
    ("fap_quant 1", "00001"),
    ("group 1: marker, mask type 00", "1 00"),
    ("group 2: marker, mask type 01, FAP 3 only", "1 01 1000000000000000"),
    *[(f"group {g}: marker, mask type 00", "1 00") for g in range(3, 11)],
    ("suggested_gender", "0"), ("coding_type 1 (DCT)", "1"),
    # segment A (fap-dct.md §4): intra
    ("full_segment", "1"),
    ("fap3 DC: INTRA_DC size category 4", "011"), ("fap3 DC mantissa 12", "1100"),
    ("fap3 AC: EOB", "0110"),
    # plane B: P plane header
    ("is_intra", "0"), ("paramset: face", "01"),
    ("skip_frames", "1"), ("number_of_frames_to_skip 4", "0100"),
    # segment B: inter, 2 frames
    ("full_segment", "0"), ("segment_length_minus1 1", "0001"),
    ("fap3 DC_DIFF |8|", "110010"), ("sign +", "0"), ("fap3 AC: EOB", "0110"),
    # plane C: P plane header, no skip
    ("is_intra", "0"), ("paramset: face", "01"), ("skip_frames", "0"),
    # segment C: inter, 1 frame
    ("full_segment", "0"), ("segment_length_minus1 0", "0000"),
    ("fap3 DC_DIFF 0 (no sign)", "00"), ("fap3 AC: EOB", "0110"),
]


def _bytes(fields: list[tuple[str, str]]) -> bytes:
    bits = "".join(b for _, b in fields).replace(" ", "")
    bits += "0" + "1" * (-(len(bits) + 1) % 8)  # next_start_code: 0, then 1s (facts §1.3)
    bits += "00000000000000000000000110110001"  # fba_object_end_code 0x000001B1
    return int(bits, 2).to_bytes(len(bits) // 8, "big")


STREAM = _bytes(FIELDS)
NUMBERS = [*range(18), 21]
VALUES = [12] * 16 + [20, 20, 20]


def _source() -> FapSequence:
    seq = FapSequence.empty(len(NUMBERS), 30.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = VALUES
    seq.frame_numbers[:] = NUMBERS
    return seq


def test_hand_built_stream_decodes_to_the_worked_out_frames():
    result = decode_fba(STREAM)
    seq = result.sequence
    assert seq.frame_numbers.tolist() == NUMBERS
    assert seq.values[:, 2].tolist() == VALUES
    assert (seq.mask[:, 2]).all() and seq.mask.sum() == len(NUMBERS)
    assert result.pts.tolist() == [n / 30 for n in NUMBERS]
    # three planes carry the frames; the frames they fill have no bits of their own
    planes = np.flatnonzero(result.bits).tolist()
    assert planes == [0, 16, 18]
    assert result.skip.tolist() == [0] * 17 + [3, 0]  # the gap follows frame 17
    assert result.duration == pytest.approx(22 / 30)


def test_our_encoder_writes_the_hand_built_stream():
    options = DctEncoderOptions(quant=1, rd_lambda=0, rd_lambda_high=0)
    assert encode_dct_fba(_source(), options) == STREAM


def test_streaming_decoders_hand_out_the_frames_of_each_plane():
    dec = FbaStreamDecoder()
    frames = []
    for k in range(len(STREAM)):
        frames += dec.feed(STREAM[k:k + 1], final=k + 1 == len(STREAM))
    assert [f.frame_number for f in frames] == NUMBERS
    assert [int(f.values[2]) for f in frames] == VALUES


def test_hand_built_stream_through_the_cli(tmp_path, capsys):
    path = tmp_path / "hand.fba"
    path.write_bytes(STREAM)
    out = tmp_path / "hand.fap"
    assert main(["decode", str(path), "-o", str(out)]) == 0
    back = read_fap(out)
    assert back.frame_numbers.tolist() == NUMBERS and back.values[:, 2].tolist() == VALUES
    capsys.readouterr()
    assert main(["inspect", str(path), "--show-frames", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["frame_count"], info["planes"], info["coding"]) == (19, 3, "dct")
    assert [(s["frame"], s["type"], s["length"]) for s in info["segments"]] == [
        (0, "I", 16), (16, "P", 2), (18, "P", 1)]
    # segment bits as worked out above: 12, 16 and 11
    assert [s["bits"] for s in info["segments"]] == [12, 16, 11]


@pytest.mark.parametrize("cut_bits, frame", [(150, 0), (160, 0), (170, 16), (180, 16)])
def test_a_cut_hand_built_stream_names_its_bit_and_frame(cut_bits, frame, tmp_path, capsys):
    """Cut inside the intra header (bit 150), inside segment A (bits 152–163), inside
    plane B's header (164–171) and inside segment B (172–187): a typed error naming the bit
    offset and the frame of the plane; the CLI prints one line, exit 2."""
    bits = "".join(b for _, b in FIELDS).replace(" ", "")[:cut_bits]
    data = int(bits, 2).to_bytes(-(-len(bits) // 8), "big") if len(bits) % 8 == 0 else \
        int(bits + "0" * (-len(bits) % 8), 2).to_bytes(-(-len(bits) // 8), "big")
    with pytest.raises(FbaStreamError) as exc:
        decode_fba(data)
    assert exc.value.frame == frame and exc.value.bit_offset is not None
    assert exc.value.bit_offset <= 8 * len(data)
    path = tmp_path / "cut.fba"
    path.write_bytes(data)
    capsys.readouterr()
    assert main(["decode", str(path), "-o", str(tmp_path / "x.fap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mpeg4fa decode: error:")
    assert f"frame {frame}" in err[0] and "bit" in err[0]


def test_a_streaming_decoder_waits_inside_a_cut_segment():
    dec = FbaStreamDecoder()
    bits = "".join(b for _, b in FIELDS).replace(" ", "")
    head = int(bits[:160], 2).to_bytes(20, "big")  # inside segment A
    assert dec.feed(head) == []
    with pytest.raises(DctTruncatedError) as exc:
        dec.feed(b"", final=True)
    assert exc.value.frame == 0 and exc.value.bit_offset is not None
