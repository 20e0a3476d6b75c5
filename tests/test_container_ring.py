"""The streaming readers' bounded ring buffer."""

from __future__ import annotations

import pytest

from mpeg4fa.container.ring import RingBuffer
from mpeg4fa.container.vrt import VrtStreamReader
from mpeg4fa.container.vrt.packets import FileHeader
from mpeg4fa.errors import VrtError


def test_wraps_around_and_never_exceeds_capacity():
    ring = RingBuffer(8)
    assert ring.write(b"abcdef") == 6
    ring.consume(4)
    assert ring.write(b"ghijklmn") == 6  # only what fits
    assert len(ring) == 8 and ring.free == 0
    assert ring.peek(8) == b"efghijkl" and ring.peek(3, 6) == b"kl"
    assert ring.find(b"hi") == 3 and ring.find(b"zz") == -1
    ring.consume(100)
    assert len(ring) == 0 and ring.offset == 12
    with pytest.raises(ValueError):
        ring.peek(1, -1)
    with pytest.raises(ValueError):
        RingBuffer(0)


def test_stream_ending_in_half_a_sync_terminates():
    # A trailing "V" (first byte of the sync) after garbage must not loop at close.
    reader = VrtStreamReader(capacity=1024)
    reader.feed(FileHeader(0).render() + b"xxV")
    reader.close()
    assert isinstance(reader.error, VrtError)
