"""Interoperability with the public reference codec: the 45 VisageSDK streams of
``shared/data/fba/visage-ref`` (decode to the reference decoder's output; the EPF-driven
encoder reproduces every stream byte for byte)."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest

from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.epf import encode_with_epf, read_epf

# parametrisation needs the list at import time; same location as the shared_data fixture
REF = Path(__file__).resolve().parent / "data" / "third_party" / "fba" / "visage-ref"
ENTRIES = json.loads((REF / "manifest.json").read_text())["entries"]


def test_all_45_streams_listed():
    assert len(ENTRIES) == 45


@pytest.mark.parametrize("entry", ENTRIES, ids=[e["fba"] for e in ENTRIES])
def test_decode_matches_reference_decoder(entry):
    result = decode_fba((REF / entry["fba"]).read_bytes())
    expected = read_fap(REF / entry["decoded"])
    assert len(result.sequence) == len(expected) == entry["frames"]
    assert result.sequence.equals(expected, frame_numbers=False)
    assert list(result.sequence.frame_numbers) == list(range(entry["frames"]))
    assert [int(i) for i in result.is_intra.nonzero()[0]] == entry["intra_frames"]
    # the reference decoder's last PTS (milliseconds, truncated) is in the header comment
    last = int(re.search(r"last PTS=(\d+)", (REF / entry["decoded"]).read_text()).group(1))
    assert int(result.pts[-1] * 1000 + 1e-6) == last


@pytest.mark.parametrize("entry", ENTRIES, ids=[e["fba"] for e in ENTRIES])
def test_epf_encoder_reproduces_reference_bytes(entry, shared_data):
    data = encode_with_epf(read_epf(REF / entry["epf"]), read_fap(shared_data / entry["input"]))
    assert len(data) == entry["bytes"]
    assert hashlib.sha256(data).hexdigest() == entry["sha256"]
    assert data == (REF / entry["fba"]).read_bytes()
