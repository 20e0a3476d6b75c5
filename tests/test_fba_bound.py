"""The lower bounds of issue 19 item 3 (``mpeg4fa.fap.fba.bound``): a hand-worked stream,
and below what our encoders write on the talk and on third-party files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.bound import rate_bound
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.fba.rate_control import RateControlOptions, encode_rate_controlled
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import talking_head

EPS = 2.0 ** -14  # the coder's interval excess per symbol


def _jaw() -> FapSequence:
    seq = FapSequence.empty(3, 30.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = [0, 8, 8]
    return seq


def test_hand_worked_stream():
    # open_jaw (FAP 3, QP 4) 0, 8, 8 at fap_quant 2: step 8 and budget ±4, so the levels
    # are forced: 0 in the intra frame, +1 at frame 1; frame 2 holds (trailing: no skip
    # count). Frame 0 has the default ranges: I ±540 (1081 symbols), P ±180 (361); a table
    # (18 + 5 bits) saves less than it costs. Fixed: start and end codes 32 + 33 (one
    # stuffing bit at least), the intra header 47, group 2's mask (16 FAPs), a P header 4.
    b = rate_bound(_jaw())
    fixed = 32 + 33 + 47 + 16 + 4
    i_info = -math.log2(1 / 1081 + EPS)  # 9.99
    p_info = math.log2(361) - EPS * 362 / math.log(2)  # 8.46
    assert b.strict_bits == pytest.approx(fixed + i_info + p_info)
    assert b.rounded_bits == fixed + math.floor(i_info) + 1 + math.floor(p_info) + 1
    # the coder: symbol 540 of 1081 takes 10 renormalisations, 181 of 361 takes 7 (+2 each)
    assert b.coder_bits == fixed + 12 + 9
    assert b.strict_intra == b.rounded_intra == b.coder_intra == [0]
    # our encoder at fap_quant 2 writes exactly that, plus the 8 stuffing bits of an
    # aligned end code (0x7F)
    res = encode_rate_controlled(_jaw(), RateControlOptions(quants=(2,)))
    assert len(res.data) * 8 == b.coder_bits + 7


def _access_rows(data: bytes, intra: list[int]) -> list[int]:
    """Input rows of the intra frames of ``data`` that carry a plane start code."""
    d = decode_fba(data)
    frames = np.flatnonzero(d.is_intra)
    return [row for row, k in zip(intra, frames, strict=True) if d.start_code[k]]


@pytest.mark.parametrize("source", ["talk", "fap/vreng/anger.fap", "fap/vreng/eyes.fap",
                                    "fap/xface/beg.fap", "fap/crystal/basic_emotion.fap"])
def test_bounds_below_our_streams(source, shared_data):
    seq = talking_head(90, 30.0, seed=3) if source == "talk" else read_fap(shared_data / source)
    b = rate_bound(seq)
    res = encode_rate_controlled(seq, RateControlOptions(quants=(2,)))
    bits = len(res.data) * 8
    # each bound holds for a wider family of encoders than the next
    assert 0 < b.strict_bits <= b.rounded_bits <= b.coder_bits <= bits
    plain = FbaEncoder(FbaEncoderOptions(quant=2, intra_period=int(2 * seq.frame_rate)))
    assert b.strict_bits <= len(plain.encode(seq).data) * 8
    # the bound of the rate controller's own placement: above the searched one, below
    # what the encoder wrote
    mine = rate_bound(seq, intra=res.intra_frames, access=_access_rows(res.data,
                                                                        res.intra_frames))
    assert b.strict_bits <= mine.strict_bits and b.coder_bits <= mine.coder_bits <= bits
    assert mine.coder_intra == res.intra_frames


def test_lattice_that_cannot_hold_the_budget():
    seq = FapSequence.empty(2, 30.0)
    seq.mask[:, 18] = True  # FAP 19 (QP 1): at fap_quant 4 no level within 1 of 2
    seq.values[:, 18] = [2, 2]
    with pytest.raises(FapRangeError, match="frame 0"):
        rate_bound(seq, quant=4)
    assert rate_bound(seq, quant=2).strict_bits > 0
