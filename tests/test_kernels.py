"""Kernels written once, run as plain Python or compiled by numba (``mpeg4fa._kernels``):
both versions give the same bits on the third-party reference streams and the conformance
suite, and the switch hands a stream over to numba part-way through without a seam."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa import _kernels
from mpeg4fa.conformance import DEFAULT_DIR, load_manifest, run_entry
from mpeg4fa.errors import ParameterError
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba import arithmetic
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import encode_fba
from mpeg4fa.fap.fba.epf import encode_with_epf, read_epf

REF = Path(__file__).resolve().parent / "data" / "third_party" / "fba" / "visage-ref"
ENTRIES = json.loads((REF / "manifest.json").read_text())["entries"]
MODES = ("python", "numba")
#: Every entry of the conformance suite that codes or decodes FAPs (the arithmetic and DCT
#: goldens, the raw stream, the resync cases): all but the rendered frames.
SUITE = [e for e in load_manifest(DEFAULT_DIR)["entries"] if e["kind"] != "render-golden"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("entry", ENTRIES, ids=[e["fba"] for e in ENTRIES])
def test_reference_streams_in_both_kernel_modes(entry, mode, shared_data):
    """The 45 VisageSDK streams: decoded to the reference decoder's output, and the EPF
    encoder writes the reference bytes, whether the coder runs as plain Python or numba."""
    with _kernels.forced(mode):
        result = decode_fba((REF / entry["fba"]).read_bytes())
        data = encode_with_epf(read_epf(REF / entry["epf"]),
                               read_fap(shared_data / entry["input"]))
    assert result.sequence.equals(read_fap(REF / entry["decoded"]), frame_numbers=False)
    assert data == (REF / entry["fba"]).read_bytes()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("entry", SUITE, ids=[e["name"] for e in SUITE])
def test_conformance_suite_in_both_kernel_modes(entry, mode):
    with _kernels.forced(mode):
        result = run_entry(entry, DEFAULT_DIR)
    assert result.checks and all(c.passed for c in result.checks), result.checks


@pytest.fixture
def fresh_switch(monkeypatch):
    """The arithmetic coder's switch as in a new process, with a small threshold."""
    monkeypatch.setattr(arithmetic.SWITCH, "spent", 0)
    monkeypatch.setattr(arithmetic.SWITCH, "switched", False)
    monkeypatch.setattr(arithmetic.SWITCH, "threshold", 3000)
    return arithmetic.SWITCH


def test_a_long_stream_is_handed_to_numba_part_way(fresh_switch):
    """long.fba (3000 frames) in auto mode: plain Python decodes the first ~3000 symbols,
    numba the rest; the result equals a decode done wholly by either."""
    data = (DEFAULT_DIR / "streams" / "long.fba").read_bytes()
    auto = decode_fba(data)
    assert fresh_switch.switched and fresh_switch.spent >= 3000
    for mode in MODES:
        with _kernels.forced(mode):
            whole = decode_fba(data)
        assert np.array_equal(auto.sequence.values, whole.sequence.values)
        assert np.array_equal(auto.bits, whole.bits)
        assert auto.sequence.equals(whole.sequence)


def test_the_encoder_switches_part_way_too(fresh_switch):
    seq = decode_fba((DEFAULT_DIR / "streams" / "all68_q1.fba").read_bytes()).sequence
    auto = encode_fba(seq)
    assert fresh_switch.switched
    with _kernels.forced("python"):
        assert encode_fba(seq) == auto


def test_short_streams_stay_in_plain_python(fresh_switch):
    fresh_switch.threshold = 10**6
    decode_fba((DEFAULT_DIR / "streams" / "crystal_emotion.fba").read_bytes())
    assert not fresh_switch.switched and 0 < fresh_switch.spent < 10**6


def test_the_compiled_twin_calls_compiled_kernels():
    decode = _kernels.compiled(arithmetic.decode_segment)
    assert decode is _kernels.compiled(arithmetic.decode_segment)
    assert type(decode).__module__.startswith("numba")
    assert "numba" in sys.modules


def test_kernel_mode_and_kernels_are_checked():
    with pytest.raises(ParameterError, match="python, numba"), _kernels.forced("fast"):
        pass
    with pytest.raises(ParameterError, match="not a kernel"):
        _kernels.compiled(json.dumps)


def test_a_job_known_to_be_long_is_coded_by_numba_from_its_first_symbol(fresh_switch):
    """The encoder announces its job (``KernelSwitch.expect``): a sequence whose symbols
    alone pass the threshold goes to numba at once, plain Python codes none of it, and the
    bytes are those of a plain-Python encode; a short job leaves the switch alone."""
    from mpeg4fa.fap.fba.encoder import coded_symbols

    seq = decode_fba((DEFAULT_DIR / "streams" / "all68_q1.fba").read_bytes()).sequence
    assert coded_symbols(seq.mask) > fresh_switch.threshold
    fresh_switch.spent, fresh_switch.switched = 0, False  # as if the decode had not run
    auto = encode_fba(seq)
    assert fresh_switch.switched and fresh_switch.spent == 0
    with _kernels.forced("python"):
        assert encode_fba(seq) == auto
    fresh_switch.spent, fresh_switch.switched = 0, False
    encode_fba(seq.slice(0, 2))
    assert not fresh_switch.switched and fresh_switch.spent == coded_symbols(seq.mask[:2])
