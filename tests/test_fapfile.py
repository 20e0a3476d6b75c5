"""ASCII .fap files: third-party files round-trip, our files byte-identical, hypothesis
round trips, and clear errors for malformed input."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpeg4fa.errors import FapFileError, ParameterError
from mpeg4fa.fap.fapfile import (
    FapFileReader,
    dumps_fap,
    iter_fap,
    loads_fap,
    read_fap,
    write_fap,
)
from mpeg4fa.fap.sequence import FapSequence

ZEROS = " ".join(["0"] * 68)


def _mask_line(*faps: int) -> str:
    m = ["0"] * 68
    for n in faps:
        m[n - 1] = "1"
    return " ".join(m)


def third_party_faps(shared_data):
    return sorted((shared_data / "fap").glob("*/*.fap"))


def test_every_third_party_file_round_trips(shared_data, tmp_path):
    files = third_party_faps(shared_data)
    assert len(files) == 16
    for path in files:
        seq = read_fap(path)
        out = tmp_path / path.name
        write_fap(seq, out)
        again = read_fap(out)
        assert again.equals(seq), path
        assert again.frame_rate == seq.frame_rate
        # A file we wrote is written again byte for byte.
        out2 = tmp_path / ("2" + path.name)
        write_fap(again, out2)
        assert out2.read_bytes() == out.read_bytes()


def test_known_values_of_third_party_files(shared_data):
    joy = read_fap(shared_data / "fap/xface/joy.fap")  # CRLF, 108 frames at 25 fps
    assert (len(joy), joy.frame_rate, joy.values.dtype) == (108, 25.0, np.int32)
    eyes = read_fap(shared_data / "fap/vreng/eyes.fap")  # version 2.0, 1-based
    assert eyes.meta["fap_version"] == "2.0"
    assert eyes.frame_numbers[0] == 1 and eyes.frame_numbers[-1] == 52
    assert eyes.faps_used() == list(range(19, 27))
    crystal = read_fap(shared_data / "fap/crystal/7_basic_emotion.fap")  # decimals, comments
    assert crystal.is_decimal
    assert crystal.values[0, 3] == pytest.approx(-154.8)


def test_high_level_faps_read_as_4_and_6_numbers(shared_data):
    talk = read_fap(shared_data / "fba/visage-ref/inputs/synth_talk.fap")
    assert talk.mask[:, 0].any() and talk.mask[:, 1].any()
    text = dumps_fap(talk)
    assert loads_fap(text).equals(talk)
    frame = loads_fap(f"2.1 t 25 1\n{_mask_line(1, 2, 3)}\n0 1 10 40 0 1 50 0 0 0 0 200\n")[0]
    assert frame.viseme.as_tuple() == (1, 10, 40, 0)
    assert frame.expression.as_tuple() == (1, 50, 0, 0, 0, 0)
    assert frame.values[2] == 200


def test_streaming_reader_yields_frames_one_by_one(shared_data):
    path = shared_data / "fap/xface/anger.fap"
    reader = FapFileReader(path)
    assert reader.header.frame_count == 108
    first = next(iter(reader))
    assert first.frame_number == 0
    reader.close()
    assert sum(1 for _ in iter_fap(path)) == 108


def test_tabs_crlf_comments_and_one_based_frames():
    text = ("# comment\r\n2.1\tname with spaces\t30\t2\r\n# between\r\n"
            f"{_mask_line(3)}\r\n1\t10\r\n{_mask_line(3)}\r\n2\t-20\r\n")
    seq = loads_fap(text)
    assert seq.name == "name with spaces"
    assert seq.frame_numbers.tolist() == [1, 2] and seq.values[:, 2].tolist() == [10, -20]


def test_written_form_is_canonical():
    seq = FapSequence.empty(2, 30)
    seq.mask[:, 2] = True
    seq.values[:, 2] = [5, -7]
    assert dumps_fap(seq, "demo") == (
        f"2.1 demo 30 2\n{_mask_line(3)}\n0 5\n{_mask_line(3)}\n1 -7\n")


@pytest.mark.parametrize("text,message,line", [
    ("", "empty file", 1),
    ("3.0 x 25 1\n", "unsupported FAP file version", 1),
    ("2.1 x 25\n", "header must be", 1),
    ("2.1 x fast 1\n", "frame rate", 1),
    ("2.1 x 25 -1\n", "frame count", 1),
    (f"2.1 x 25 1\n{ZEROS} 0\n0\n", "mask line has 69 entries", 2),
    (f"2.1 x 25 1\n{ZEROS[:-2]}\n0\n", "mask line has 67 entries", 2),
    (f"2.1 x 25 1\n{ZEROS[:-1]}2\n0\n", "is not 0 or 1", 2),
    (f"2.1 x 25 1\n{_mask_line(3, 4)}\n0 1\n", "needs 2", 3),
    (f"2.1 x 25 1\n{_mask_line(3)}\n0 abc\n", "is not a number", 3),
    (f"2.1 x 25 1\n{_mask_line(1)}\n0 1 2 3.5 0\n", "is not an integer", 3),
    (f"2.1 x 25 1\n{_mask_line(3)}\n", "data line missing", 2),
    (f"2.1 x 25 1000000000000\n{_mask_line(3)}\n0 1\n", "header declares 1000000000000", 4),
    (f"2.1 x 25 1\n{_mask_line(3)}\n0 1\n{_mask_line(3)}\n1 1\n", "more frames", 4),
    (f"2.1 x 25 2\n{_mask_line(3)}\n3 1\n{_mask_line(3)}\n2 1\n", "does not follow", 5),
    (f"2.1 x 25 1\n{_mask_line(3)}\n0 99999999999\n", "does not fit 32 bits", 3),
])
def test_malformed_files_give_errors_naming_the_line(text, message, line):
    with pytest.raises(FapFileError) as err:
        read_fap(io.StringIO(text), "bad.fap")
    assert message in str(err.value)
    assert err.value.line == line and err.value.path == "bad.fap"
    assert str(err.value).startswith(f"bad.fap:{line}")


def test_error_names_the_column():
    with pytest.raises(FapFileError) as err:
        loads_fap(f"2.1 x 25 1\n{_mask_line(3, 4)}\n0 1 zz\n", "c.fap")
    assert err.value.column == 5


# -- hypothesis ---------------------------------------------------------------------------
@st.composite
def sequences(draw) -> FapSequence:
    n = draw(st.integers(0, 6))
    decimal = draw(st.booleans())
    seq = FapSequence.empty(n, draw(st.sampled_from([10, 25, 29.97, 30, 100])),
                            dtype=np.float64 if decimal else np.int32)
    start = draw(st.integers(0, 1))
    seq.frame_numbers[:] = start + np.cumsum(draw(st.lists(st.integers(1, 3), min_size=n,
                                                          max_size=n)) or [0])[:n] - 1
    for i in range(n):
        seq.mask[i] = draw(st.lists(st.booleans(), min_size=68, max_size=68))
        for k in np.flatnonzero(seq.mask[i, 2:]) + 2:
            seq.values[i, k] = (draw(st.floats(-1000, 1000, allow_nan=False).map(
                lambda v: round(v, 3))) if decimal else draw(st.integers(-1860, 1860)))
        seq.viseme[i] = [draw(st.integers(0, 14)), draw(st.integers(0, 14)),
                         draw(st.integers(0, 63)), draw(st.integers(0, 1))]
        seq.expression[i] = [draw(st.integers(0, 6)), draw(st.integers(0, 63)),
                             draw(st.integers(0, 6)), draw(st.integers(0, 63)),
                             draw(st.integers(0, 1)), draw(st.integers(0, 1))]
    return seq


@settings(max_examples=150, deadline=None)
@given(sequences())
def test_write_read_round_trip(seq):
    text = dumps_fap(seq, "h")
    back = loads_fap(text)
    assert back.equals(seq)
    assert dumps_fap(back, "h") == text


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet="0123456789 .-\n\r\t#x", max_size=400))
def test_garbage_never_raises_anything_but_fap_file_error(text):
    with contextlib.suppress(FapFileError):
        loads_fap("2.1 x 25 2\n" + text)


def test_an_8_bit_sequence_name_survives_decode(shared_data, tmp_path, capsys):
    # the reader takes the file as Latin-1; `mpeg4fa decode` writes the name back byte for
    # byte (fuzz input 39179 of the 100k run: a UnicodeEncodeError escaped main())
    from mpeg4fa.cli import main

    seq = read_fap(shared_data / "fap" / "vreng" / "sad.fap")
    lines = dumps_fap(seq).encode("ascii").splitlines()
    k = next(i for i, ln in enumerate(lines) if not ln.startswith(b"#"))
    lines[k] = f"2.1 caf\xe9\xff {seq.frame_rate:g} {len(seq)}".encode("latin-1")
    named = tmp_path / "named.fap"
    named.write_bytes(b"\n".join(lines) + b"\n")
    out = tmp_path / "out.fap"
    assert main(["decode", str(named), "-o", str(out)]) == 0
    assert read_fap(out).name == "caf\xe9\xff" and b"caf\xe9\xff" in out.read_bytes()
    with pytest.raises(ParameterError, match="8-bit text"):
        write_fap(seq, tmp_path / "x.fap", name="\u540d")
