"""FapFrame/FapSequence records and their range validation."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.sequence import (
    CODABLE_MAX,
    VE_CODABLE_MAX,
    ExpressionParams,
    FapFrame,
    FapSequence,
    VisemeParams,
)


def _seq() -> FapSequence:
    frames = [FapFrame.from_dict({3: 100 * i, 19: -50}, viseme=VisemeParams(1, 10, 40),
                                 frame_number=i) for i in range(4)]
    return FapSequence.from_frames(frames, 30.0, name="t")


def test_frames_stack_into_arrays():
    seq = _seq()
    assert seq.values.shape == (4, 68) and seq.values.dtype == np.int32
    assert seq.values[:, 2].tolist() == [0, 100, 200, 300]
    assert seq.faps_used() == [1, 3, 19]
    assert seq.viseme[2].tolist() == [1, 10, 40, 0]
    assert seq.timestamps.tolist() == pytest.approx([0, 1 / 30, 2 / 30, 3 / 30])
    assert seq.duration == pytest.approx(4 / 30)
    frame = seq[3]
    assert frame.viseme == VisemeParams(1, 10, 40, 0) and frame.expression is None
    assert seq.slice(1, 3).equals(FapSequence.from_frames(list(seq)[1:3], 30.0))


def test_validate_accepts_the_codable_range():
    seq = _seq()
    seq.values[0, 2] = CODABLE_MAX[2]
    assert seq.validate() is seq


@pytest.mark.parametrize("setup,fap,field", [
    (lambda s: s.viseme.__setitem__((2, 0), 15), 1, "viseme_select1"),
    (lambda s: s.viseme.__setitem__((1, 2), VE_CODABLE_MAX + 1), 1, "viseme_blend"),
    (lambda s: s.values.__setitem__((3, 2), int(CODABLE_MAX[2]) + 1), 3, None),
    (lambda s: s.values.__setitem__((1, 18), -1860 * 1 - 1), 19, None),
])
def test_validate_names_frame_and_fap(setup, fap, field):
    seq = _seq()
    setup(seq)
    with pytest.raises(FapRangeError) as err:
        seq.validate()
    assert err.value.fap == fap and err.value.field == field
    assert f"FAP {fap}" in str(err.value) and "frame" in str(err.value)


def test_expression_range_and_frame_order():
    seq = _seq()
    seq.mask[:, 1] = True
    seq.expression[2] = ExpressionParams(7, 10).as_tuple()
    with pytest.raises(FapRangeError, match="frame 2, FAP 2, expression_select1"):
        seq.validate()
    seq = _seq()
    seq.frame_numbers[2] = 0
    with pytest.raises(FapRangeError, match="frame numbers must increase"):
        seq.validate()


def test_unmasked_values_are_not_validated():
    seq = _seq()
    seq.values[0, 40] = 10**9  # FAP 41 is not masked
    seq.validate()


def test_decimal_values_make_a_float_sequence():
    f = FapFrame.from_dict({3: 1.5})
    seq = FapSequence.from_frames([f, FapFrame.from_dict({3: 2}, frame_number=1)])
    assert seq.is_decimal and seq.values[0, 2] == 1.5


def test_files_accept_values_beyond_the_codable_range():
    from mpeg4fa.fap.fapfile import dumps_fap, loads_fap

    seq = _seq()
    seq.values[1, 2] = int(CODABLE_MAX[2]) + 8  # as a drifting P-frame decode can give
    with pytest.raises(FapRangeError):
        seq.validate()
    assert loads_fap(dumps_fap(seq)).equals(seq)
