"""The raw FAP stream (docs/formats/raw-fap.md) and format detection."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.errors import FapRangeError, FileFormatError, RawFapError
from mpeg4fa.fap.codecs import decode_any, detect_fap_stream
from mpeg4fa.fap.fapfile import dumps_fap
from mpeg4fa.fap.fba.encoder import encode_fba
from mpeg4fa.fap.raw import (
    FRAME_BYTES,
    HEADER,
    RawHeader,
    decode_raw,
    decode_raw_frames,
    encode_raw,
    encode_raw_frames,
)
from mpeg4fa.fap.synthetic import talking_head


def test_round_trip_is_exact():
    seq = talking_head(90, 30.0, seed=1)
    data = encode_raw(seq)
    assert len(data) == HEADER.size + 90 * FRAME_BYTES
    assert decode_raw(data).equals(seq)


def test_bitrate_is_the_papers():
    seq = talking_head(300, 30.0)
    body = len(encode_raw(seq)) - HEADER.size
    assert 8 * body / seq.duration / 1000 == pytest.approx(8.64)


def test_known_frame_bytes():
    seq = talking_head(1, 30.0)
    seq.viseme[0] = (10, 1, 42, 1)
    seq.expression[0] = (1, 50, 0, 0, 0, 1)
    seq.values[0, [18, 19, 20, 21, 47, 48, 49]] = [1, -1, 2, -2, 1000, -70000, 5]
    _, [packet] = encode_raw_frames(seq)
    words = np.frombuffer(packet, dtype=">u4")
    assert words[0] == (0x1FF << 23) | (10 << 11) | (1 << 7) | (42 << 1) | 1
    assert words[1] == (1 << 17) | (50 << 11) | 1
    assert list(words[2:].astype(np.uint32).view(np.int32)) == [1, -1, 2, -2, 1000, -70000, 5]


def test_partial_masks_and_frame_numbers():
    seq = talking_head(20, 25.0, seed=2)
    seq.mask[5:10, 47:50] = False
    seq.values[5:10, 47:50] = 0
    seq.frame_numbers[:] = np.arange(20) * 3 + 7
    header, packets = encode_raw_frames(seq)
    assert RawHeader.parse(header).frame_numbers and len(packets[0]) == FRAME_BYTES + 4
    out = decode_raw(header + b"".join(packets))
    assert out.equals(seq)
    # a container can decode any run of packets with the header
    part = decode_raw_frames(RawHeader.parse(header), b"".join(packets[4:8]))
    assert list(part.frame_numbers) == list(seq.frame_numbers[4:8])


def test_other_faps_are_refused_unless_dropped():
    seq = talking_head(5, 30.0)
    seq.mask[:, 2] = True
    with pytest.raises(FapRangeError, match="FAP 3"):
        encode_raw(seq)
    assert decode_raw(encode_raw(seq, drop_other=True)).faps_used() == \
        [1, 2, 19, 20, 21, 22, 48, 49, 50]


def test_bad_raw_streams():
    data = encode_raw(talking_head(4, 30.0))
    with pytest.raises(RawFapError, match="multiple"):
        decode_raw(data[:-3])
    with pytest.raises(RawFapError, match="announces"):
        decode_raw(data[:-FRAME_BYTES])
    with pytest.raises(RawFapError, match="version"):
        decode_raw(data[:4] + b"\x09" + data[5:])
    bad = bytearray(data)
    bad[HEADER.size + 3] = 0xFF  # viseme_blend 127 and def: outside 0..63
    bad[HEADER.size + 2] = 0x7F
    with pytest.raises(RawFapError, match="invalid value"):
        decode_raw(bytes(bad))


def test_detect_and_decode_any():
    seq = talking_head(10, 30.0, seed=3)
    fba, raw, text = encode_fba(seq), encode_raw(seq), dumps_fap(seq).encode()
    assert detect_fap_stream(fba) == "arith"
    assert detect_fap_stream(raw) == "raw"
    assert detect_fap_stream(b"# comment\n" + text) == "fap"
    assert decode_any(raw).equals(seq) and decode_any(text).equals(seq)
    assert len(decode_any(fba)) == 10
    with pytest.raises(FileFormatError):
        detect_fap_stream(b"\x89PNG....")
