"""Bit syntax of one DCT segment (coding_type 1): writer and reader.

The syntax is ours (facts §5: the segment syntax and the Huffman tables are NOT FOUND); it
is specified in ``docs/formats/fap-dct.md`` §4. Every bit of a segment passes through the
22-zero stuffing filter (§3.7), its zero run starting with the zeros just before the
segment, and a segment ending in 21 or more zeros gets a closing 1 — so no segment, with
what surrounds it, can emulate a start code, and resync at plane start codes stays safe.

::

    dct_segment:
      full_segment                  1      1: 16 frames; 0: segment_length_minus1 (4) follows
      if FAP 1 masked: viseme_events        (state fields 4, 4, 1)
      if FAP 2 masked: expression_events    (state fields 3, 3, 1, 1)
      for every track (viseme_blend, expression intensities, low-level FAPs ascending):
        same_as_previous (1, not for the first track): 1 = the 16 levels of the track
             before, nothing else follows for this track
        dc   intra: sized(level)
             inter: DC_DIFF magnitude + sign, or ESC + sized(difference)
        ac   (run, |level|) AC codes + sign, or ESC + run (4) + sized(level); ...; EOB
             (EOB left out when the last non-zero level is coefficient 15)
      closing 1 if the segment's bits end in 21 or more zeros

    events (intra): state (at frame 0); then {1, delta, change}*, 0
    events (inter): {1, delta, change}*, 0
                    delta: Exp-Golomb (order 0) of frame - previous event frame - 1
                    (previous = -1 at the start of an inter segment), frame < length
                    change: 00 swap selects | 01 select2 := select1 | 100 select2 := v |
                    101 push (select2 := select1, select1 := v) |
                    110 shift (select1 := select2, select2 := v) | 111 every field
    sized(v):       INTRA_DC category c = bit length of |v| (0..15), then c mantissa bits
                    (v itself if v > 0, v + 2^c - 1 if v < 0: JPEG's rule)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mpeg4fa.errors import (
    BitReadError,
    DctStreamError,
    DctTruncatedError,
    FapCodecError,
    FapRangeError,
    ParameterError,
)
from mpeg4fa.fap.bitio import ZERO_RUN_LIMIT, BitReader, BitWriter, StuffingReader, StuffingWriter
from mpeg4fa.fap.codecs import DCT
from mpeg4fa.fap.dct.model import DctSegment, SegmentContext, ac_runs, from_runs, track_names
from mpeg4fa.fap.dct.tables import (
    AC,
    DC_DIFF,
    END_OF_BLOCK,
    ESCAPE,
    ESCAPE_RUN_BITS,
    INTRA_DC,
)
from mpeg4fa.fap.dct.transform import SEGMENT_LENGTH
from mpeg4fa.fap.fba.decoder import fba_codec
from mpeg4fa.fap.fba.syntax import (
    DCT_CODING,
)
from mpeg4fa.fap.tables import NUM_EXPRESSIONS, NUM_VISEMES
from mpeg4fa.packet import Packet

if TYPE_CHECKING:
    from mpeg4fa.fap.fba.rate_control import RateControlOptions
    from mpeg4fa.fap.sequence import FapSequence

__all__ = ["CHANGE_CODES", "CLOSING_RUN", "CODEC", "EXPRESSION_STATE_BITS", "MAX_LEVEL",
           "VISEME_STATE_BITS", "SegmentBits", "TrackBits", "read_segment", "write_segment"]

#: Bits of the categorical state fields: viseme select1, select2, viseme_def.
VISEME_STATE_BITS: tuple[int, ...] = (4, 4, 1)
#: expression select1, select2, init_face, expression_def.
EXPRESSION_STATE_BITS: tuple[int, ...] = (3, 3, 1, 1)
#: Exclusive upper bounds of the state fields, by state width (3: viseme, 4: expression).
_STATE_LIMITS = {3: (NUM_VISEMES, NUM_VISEMES, 2),
                 4: (NUM_EXPRESSIONS, NUM_EXPRESSIONS, 2, 2)}
#: Largest level (or DC difference) magnitude the syntax carries: 15 size categories.
MAX_LEVEL = (1 << (len(INTRA_DC.symbols) - 1)) - 1
#: Change types of a categorical state (select1, select2, flags...) as (code, length):
#: 0 swap the selects; 1 select2 := select1; 2 select2 := v; 3 push (select2 := select1,
#: select1 := v); 4 shift (select1 := select2, select2 := v); 5 explicit (every field).
#: Flags change only through "explicit".
CHANGE_CODES: tuple[tuple[int, int], ...] = ((0b00, 2), (0b01, 2), (0b100, 3), (0b101, 3),
                                             (0b110, 3), (0b111, 3))
_EXPLICIT = 5
#: A segment ending in this many zeros gets a closing 1: the plane header or stuffing that
#: follows adds at most 2 zeros, and 23 zeros and a 1 would look like a start code.
CLOSING_RUN = ZERO_RUN_LIMIT - 1
_AC_COUNT = SEGMENT_LENGTH - 1


@dataclass
class TrackBits:
    """Where the bits of one track went (for ``inspect --show-frames``)."""

    name: str
    dc_bits: int
    ac_bits: int


@dataclass
class SegmentBits:
    """Bit counts of one segment: header (length + events) and per track."""

    header_bits: int = 0
    tracks: list[TrackBits] = field(default_factory=list)

    @property
    def total(self) -> int:
        return self.header_bits + sum(t.dc_bits + t.ac_bits for t in self.tracks)


# -- writing ------------------------------------------------------------------------------
def _zeros_before(bit_at, pos: int) -> int:
    """How many 0 bits end the stream just before ``pos`` (at most the stuffing limit)."""
    n = 0
    while n < ZERO_RUN_LIMIT and n < pos and bit_at(pos - 1 - n) == 0:
        n += 1
    return n


class _Out:
    """Stuffed bit output; the zero run starts with the zeros already before it."""

    def __init__(self, writer: BitWriter) -> None:
        self.writer = writer
        self.stuff = StuffingWriter(writer)
        self.stuff.zerorun = _zeros_before(lambda i: int(writer.bits[i]), writer.pos)

    @property
    def pos(self) -> int:
        return self.writer.pos

    def put(self, nbits: int, value: int) -> None:
        for shift in range(nbits - 1, -1, -1):
            self.stuff.put((value >> shift) & 1)

    def code(self, table, symbol) -> None:
        self.put(table.code(symbol)[1], table.code(symbol)[0])


def _put_sized(out: _Out, value: int) -> None:
    """``value`` as an INTRA_DC size category and its mantissa (negative values as the
    one's complement of their magnitude, as JPEG does)."""
    cat = abs(value).bit_length()
    out.code(INTRA_DC, cat)
    out.put(cat, value if value >= 0 else value + (1 << cat) - 1)


def _change(state: tuple[int, ...], previous: tuple[int, ...]) -> tuple[int, tuple[int, ...]]:
    """The first change type of :data:`CHANGE_CODES` that turns ``previous`` into
    ``state``, and the fields it sends."""
    s1, s2, *flags = previous
    n1, n2, *new_flags = state
    if new_flags == flags:
        if (n1, n2) == (s2, s1):
            return 0, ()
        if (n1, n2) == (s1, s1):
            return 1, ()
        if n1 == s1:
            return 2, (n2,)
        if n2 == s1:
            return 3, (n1,)
        if n1 == s2:
            return 4, (n2,)
    return _EXPLICIT, state


def _put_delta(out: _Out, delta: int) -> None:
    """``delta`` ≥ 0 as an order-0 Exp-Golomb code."""
    n = (delta + 1).bit_length()
    out.put(n - 1, 0)
    out.put(n, delta + 1)


def _write_events(out: _Out, events, intra: bool, previous: tuple[int, ...] | None,
                  widths: tuple[int, ...]) -> None:
    todo = list(events)
    last = -1
    if intra:
        last, previous = todo.pop(0)
        for w, v in zip(widths, previous, strict=True):
            out.put(w, v)
    for frame, state in todo:
        if previous is None:
            raise ParameterError(f"inter DCT event at frame {frame} without the state it "
                                 "changes")
        out.put(1, 1)
        _put_delta(out, frame - last - 1)
        kind, fields = _change(state, previous)
        code, length = CHANGE_CODES[kind]
        out.put(length, code)
        field_widths = widths if kind == _EXPLICIT else widths[:1]
        for w, v in zip(field_widths, fields, strict=False):
            out.put(w, v)
        previous, last = state, frame
    out.put(1, 0)


def _check_level(seg: DctSegment, track: int, value: int) -> None:
    if abs(value) > MAX_LEVEL:
        name = seg.tracks[track]
        raise FapRangeError(f"DCT level {value} of track {name} exceeds ±{MAX_LEVEL}; use a "
                            "larger fap_quant", frame=seg.start,
                            fap=int(name[3:]) if name.startswith("fap") else None)


def write_segment(writer: BitWriter, seg: DctSegment, previous: SegmentContext | None,
                  ) -> SegmentBits:
    """Append ``seg`` to ``writer``; ``previous`` is the context after the previous segment
    (DC predictors and categorical states; None or ignored for an intra segment)."""
    out = _Out(writer)
    start = out.pos
    if seg.length == SEGMENT_LENGTH:
        out.put(1, 1)
    else:
        out.put(1, 0)
        out.put(4, seg.length - 1)
    ctx = None if seg.intra else previous
    if ctx is None and not seg.intra:
        raise ParameterError(f"inter DCT segment at frame {seg.start} without the context "
                             "of a previous segment")
    if seg.mask[0]:
        _write_events(out, seg.viseme_events, seg.intra, None if ctx is None else ctx.viseme,
                      VISEME_STATE_BITS)
    if seg.mask[1]:
        _write_events(out, seg.expression_events, seg.intra,
                      None if ctx is None else ctx.expression, EXPRESSION_STATE_BITS)
    bits = SegmentBits(header_bits=out.pos - start)
    for t, name in enumerate(seg.tracks):
        t0 = out.pos
        if t:
            # same_as_previous: left/right pairs (eyelids, lip corners) often move alike
            same = bool(np.array_equal(seg.levels[t], seg.levels[t - 1]))
            out.put(1, same)
            if same:
                bits.tracks.append(TrackBits(name, out.pos - t0, 0))
                continue
        dc = int(seg.levels[t, 0])
        _check_level(seg, t, dc)
        if ctx is None:  # intra
            _put_sized(out, dc)
        else:
            diff = dc - int(ctx.dc[t])
            _check_level(seg, t, diff)
            if abs(diff) in DC_DIFF:
                out.code(DC_DIFF, abs(diff))
                if diff:
                    out.put(1, diff < 0)
            else:
                out.code(DC_DIFF, ESCAPE)
                _put_sized(out, diff)
        t1 = out.pos
        pairs = ac_runs(seg.levels[t, 1:])
        for run, level in pairs:
            _check_level(seg, t, level)
            if (run, abs(level)) in AC:
                out.code(AC, (run, abs(level)))
                out.put(1, level < 0)
            else:
                out.code(AC, ESCAPE)
                out.put(ESCAPE_RUN_BITS, run)
                _put_sized(out, level)
        if not pairs or sum(r + 1 for r, _ in pairs) < _AC_COUNT:
            out.code(AC, END_OF_BLOCK)
        bits.tracks.append(TrackBits(name, t1 - t0, out.pos - t1))
    if out.stuff.zerorun >= CLOSING_RUN:
        out.put(1, 1)  # closing bit: what follows a segment adds at most 2 zeros
        bits.header_bits += 1
    return bits


# -- reading ------------------------------------------------------------------------------
class _In:
    """Stuffed bit input; every failure becomes a :class:`DctStreamError`."""

    def __init__(self, reader: BitReader, frame: int | None) -> None:
        self.reader = reader
        self.stuff = StuffingReader(reader)
        self.stuff.zerorun = _zeros_before(lambda i: reader.peek(1, i), reader.pos)
        self.frame = frame

    @property
    def pos(self) -> int:
        return self.reader.pos

    def fail(self, message: str, at: int | None = None):
        return DctStreamError(message, bit_offset=self.pos if at is None else at,
                              frame=self.frame)

    def bit(self) -> int:
        try:
            return self.stuff.get()
        except BitReadError as exc:
            if self.reader.pos >= self.reader.nbits - 1:
                raise DctTruncatedError("data ends inside a DCT segment",
                                        bit_offset=exc.bit_offset, frame=self.frame) from None
            raise DctStreamError(exc.reason, bit_offset=exc.bit_offset, frame=self.frame) from None

    def get(self, nbits: int) -> int:
        value = 0
        for _ in range(nbits):
            value = (value << 1) | self.bit()
        return value

    def sized(self) -> int:
        """The inverse of ``_put_sized``."""
        cat = self.symbol(INTRA_DC)
        mantissa = self.get(cat)
        if cat == 0 or mantissa >> (cat - 1):
            return mantissa
        return mantissa - (1 << cat) + 1

    def symbol(self, table):
        at = self.pos
        sym = table.decode(self.bit)
        if sym is None:
            raise self.fail(f"no {table.name} code matches", at)
        return sym


def _check_state(inp: _In, state: tuple[int, ...], at: int) -> tuple[int, ...]:
    for v, limit in zip(state, _STATE_LIMITS[len(state)], strict=True):
        if v >= limit:
            raise inp.fail(f"categorical value {v} outside 0..{limit - 1}", at)
    return state


def _read_delta(inp: _In) -> int:
    zeros = 0
    while not inp.bit():
        zeros += 1
        if zeros > 4:  # frames are < 16: deltas need at most 4 leading zeros
            raise inp.fail("event frame delta too long")
    return ((1 << zeros) | inp.get(zeros)) - 1


def _read_events(inp: _In, intra: bool, previous: tuple[int, ...] | None,
                 widths: tuple[int, ...], length: int) -> list:
    events = []
    last = -1
    if intra:
        at = inp.pos
        previous = _check_state(inp, tuple(inp.get(w) for w in widths), at)
        last = 0
        events.append((0, previous))
    while inp.bit():
        at = inp.pos
        frame = last + 1 + _read_delta(inp)
        if frame >= length:
            raise inp.fail(f"event at frame {frame} past the segment ({length} frames)", at)
        kind = inp.get(2)
        if kind >= 2:  # 1xx: the 3-bit codes 100..111 are kinds 2..5
            kind = 2 + ((kind & 1) << 1 | inp.bit())
        at = inp.pos
        if previous is None:
            raise inp.fail("inter event without a state to change (FAP not in the last "
                           "segment)", at)
        s1, s2, *flags = previous
        if kind == 0:
            state = (s2, s1, *flags)
        elif kind == 1:
            state = (s1, s1, *flags)
        elif kind == 2:
            state = (s1, inp.get(widths[0]), *flags)
        elif kind == 3:
            state = (inp.get(widths[0]), s1, *flags)
        elif kind == 4:
            state = (s2, inp.get(widths[0]), *flags)
        else:
            state = tuple(inp.get(w) for w in widths)
        previous = _check_state(inp, state, at)
        last = frame
        events.append((frame, previous))
    return events


def read_segment(reader: BitReader, *, intra: bool, mask: np.ndarray, fap_quant: int,
                 previous: SegmentContext | None, start: int = 0,
                 ) -> tuple[DctSegment, SegmentBits]:
    """Parse one segment at the reader's position (the inverse of :func:`write_segment`);
    ``previous`` is the context after the previous segment (needed for an inter segment),
    ``start`` the index of its first frame (for error messages and the result)."""
    inp = _In(reader, start)
    begin = inp.pos
    length = SEGMENT_LENGTH if inp.bit() else inp.get(4) + 1
    seg = DctSegment(intra, start, length, np.asarray(mask, dtype=bool).copy(), fap_quant,
                     np.zeros((len(track_names(mask)), SEGMENT_LENGTH), dtype=np.int64))
    if not intra and previous is None:
        raise inp.fail("inter DCT segment without a preceding intra segment", begin)
    ctx = None if intra else previous
    if seg.mask[0]:
        seg.viseme_events = _read_events(inp, intra, None if ctx is None else ctx.viseme,
                                         VISEME_STATE_BITS, length)
    if seg.mask[1]:
        seg.expression_events = _read_events(inp, intra,
                                             None if ctx is None else ctx.expression,
                                             EXPRESSION_STATE_BITS, length)
    bits = SegmentBits(header_bits=inp.pos - begin)
    for t, name in enumerate(seg.tracks):
        t0 = inp.pos
        if t and inp.bit():
            seg.levels[t] = seg.levels[t - 1]
            bits.tracks.append(TrackBits(name, inp.pos - t0, 0))
            continue
        if ctx is None:  # intra
            dc = inp.sized()
        else:
            sym = inp.symbol(DC_DIFF)
            if sym == ESCAPE:
                diff = inp.sized()
            elif sym and inp.bit():
                diff = -sym
            else:
                diff = sym
            dc = int(ctx.dc[t]) + diff
            if abs(dc) > MAX_LEVEL:
                raise inp.fail(f"DC level {dc} of track {name} exceeds ±{MAX_LEVEL}", t0)
        seg.levels[t, 0] = dc
        t1 = inp.pos
        pairs, pos = [], 0
        while pos < _AC_COUNT:
            at = inp.pos
            sym = inp.symbol(AC)
            if sym == END_OF_BLOCK:
                break
            if sym == ESCAPE:
                run, level = inp.get(ESCAPE_RUN_BITS), inp.sized()
                if level == 0:
                    raise inp.fail("escaped AC level 0", at)
            else:
                run, level = sym[0], -sym[1] if inp.bit() else sym[1]
            pos += run + 1
            if pos > _AC_COUNT:
                raise inp.fail(f"AC run past coefficient {_AC_COUNT} in track {name}", at)
            pairs.append((run, level))
        seg.levels[t, 1:] = from_runs(pairs)
        bits.tracks.append(TrackBits(name, t1 - t0, inp.pos - t1))
    if inp.stuff.zerorun >= CLOSING_RUN:
        at = inp.pos
        if not inp.bit():
            raise inp.fail("closing bit after a long zero run is 0", at)
        bits.header_bits += 1
    return seg, bits


# -- the codec entry of the DCT mode --------------------------------------------------------
def _encode_units(seq: FapSequence, *, drop_other: bool = False, quant: int | None = None,
                  rate_control: RateControlOptions | None = None,
                  ) -> tuple[bytes, list[Packet]]:
    """The DCT mode's :class:`~mpeg4fa.fap.codecs.PacketEncoder`: one unit per plane,
    indexed by its frame (a plane may stand for a whole segment, §2)."""
    if rate_control is not None:
        raise FapCodecError(f"the {DCT} FAP codec has no rate control")
    from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba_packets

    return encode_dct_fba_packets(seq, None if quant is None else DctEncoderOptions(quant=quant))


#: FBA stream, ``coding_type`` 1; container codec id 3.
CODEC = dataclasses.replace(
    fba_codec(DCT, 3, DCT_CODING, "an FBA stream (DCT)", "mpeg4fa.fap.dct.coder",
              "encode_dct_fba", "encode_dct_fba_packets", "DctEncoderOptions"),
    encode_packets=_encode_units)
