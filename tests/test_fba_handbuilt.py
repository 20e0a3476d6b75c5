"""Hand-built FBA face streams for the syntax the 45 reference streams never use (issue 14,
item 9): time codes, skip_frames (with nibble continuation), every fap_mask_type (0, 1, 2,
3), fap_quant 0, decoder-default min/max (no tables sent), plane start codes between P
frames (and the short frame that must not be followed by one), and a mask change — which a
P frame cannot carry, so it happens at an intra frame in the middle of the stream.

How each stream was made (nothing here comes from mpeg4fa's encoder):

* **Fixed-length fields** — start codes, plane headers, masks, min/max tables, raw flag
  bits, ``next_start_code`` stuffing — are written bit by bit from
  ``mpeg4-fba-facts.md`` §1.1–§1.3, §2, §3.2–§3.4 in the ``(field, bits)`` lists below.
* **Arithmetic-coded segments.** The symbol of every coded value is worked out by hand in
  the comments (quantiser and prediction §4.6, ranges §3.4/§4.7/§3.8, symbol = level −
  range minimum); its bits were produced by :class:`RefArithEncoder`, a plain-integer
  re-statement of §4.2–§4.5 and §3.7 written for this module (it shares no code with
  ``mpeg4fa/fap/fba/arithmetic.py``), and pasted as literals. Each segment entry lists its
  symbols and model sizes; ``test_segments_follow_the_reference_coder`` re-derives every
  literal, and the coder itself reproduces the facts' own worked example (§4.11).
* **Expected decoded values** are worked out by hand in the comments (dequantisation
  ``level · QP · fap_quant``, P frames add to the previous reconstruction).

Each stream must (a) decode to exactly those values through :func:`decode_fba` and through
``mpeg4fa decode`` / ``mpeg4fa inspect``, and (b) be what our encoder writes when asked for
the same features (:class:`FbaEncoderOptions` and the ``mpeg4fa encode`` options) from the
hand-written ``.fap`` source next to it.

Why a P frame cannot change the mask: a P plane header is ``is_intra``, the paramset mask
and ``skip_frames`` only (§2: frame rate and time code "is_intra AND face"), and "Predictive
(P) face data: nothing but the arithmetic-coded segments of §3.5, using the mask,
fap_quant, coding_type and ranges of the most recent intra frame" (§3.2). The nearest legal
case, ``MASK_CHANGE``, sends the new mask in an intra frame between P frames.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import loads_fap, read_fap
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions, encode_fba_packets

# -- a reference arithmetic encoder, from the facts alone ------------------------------------

Q1, Q2, Q3 = 16384, 32768, 49152  # §4.1 quarter, half, third quarter of the 16-bit range
MAX_TOTAL = 16383  # §4.1 Max_frequency: the model is halved when its total reaches it
ZERO_RUN = 22  # §3.7: a stuffing 1 after 22 coder zeros


class RefModel:
    """An adaptive model of ``n`` symbols (§4.2, §4.5): frequencies start at 1; the
    cumulative count ``cum(k)`` runs *down* from symbol k to n−1, so symbol s owns
    ``[cum(s+1), cum(s))`` of ``cum(0)``."""

    def __init__(self, n: int) -> None:
        self.freq = [1] * n

    def cum(self, k: int) -> int:
        return sum(self.freq[k:])

    def update(self, s: int) -> None:
        if self.cum(0) == MAX_TOTAL:
            self.freq = [(f + 1) // 2 for f in self.freq]
        self.freq[s] += 1


class RefArithEncoder:
    """One segment of the FBA arithmetic coder (§4.3) with the 22-zero stuffing (§3.7)."""

    def __init__(self) -> None:
        self.bits: list[int] = []
        self.low, self.high, self.pending, self.zeros = 0, 65535, 0, 0

    def _put(self, bit: int) -> None:
        if self.zeros == ZERO_RUN:
            self.bits.append(1)
            self.zeros = 0
        self.bits.append(bit)
        self.zeros = 0 if bit else self.zeros + 1

    def _put_with_pending(self, bit: int) -> None:
        self._put(bit)
        for _ in range(self.pending):
            self._put(1 - bit)
        self.pending = 0

    def encode(self, s: int, model: RefModel) -> None:
        r = self.high - self.low + 1
        total = model.cum(0)
        self.high = self.low + r * model.cum(s) // total - 1
        self.low = self.low + r * model.cum(s + 1) // total
        while True:
            if self.high < Q2:
                self._put_with_pending(0)
            elif self.low >= Q2:
                self._put_with_pending(1)
                self.low, self.high = self.low - Q2, self.high - Q2
            elif self.low >= Q1 and self.high < Q3:
                self.pending += 1
                self.low, self.high = self.low - Q1, self.high - Q1
            else:
                break
            self.low, self.high = 2 * self.low, 2 * self.high + 1
        model.update(s)  # V-ENC adapts every model it uses (§4.5)

    def flush(self) -> str:
        """End the segment: one more pending bit, then low's quarter bit (§4.3)."""
        self.pending += 1
        self._put_with_pending(0 if self.low < Q1 else 1)
        return "".join(map(str, self.bits))


# -- the streams ----------------------------------------------------------------------------

OBJECT_START = ("fba_object_start_code 0x000001BA", "00000000 00000000 00000001 10111010")
PLANE_START = ("fba_object_plane_start_code 0x000001BB", "00000000 00000000 00000001 10111011")
END = ("visual_object_sequence_end_code 0x000001B1", "00000000 00000000 00000001 10110001")
STUFF_ALIGNED = ("next_start_code stuffing: byte aligned, so 0x7F", "01111111")
INTRA = ("is_intra = 1, paramset = 01 (face)", "1 01")
P_FRAME = ("is_intra = 0, paramset = 01 (face)", "0 01")
RATE_25 = ("is_frame_rate = 1, frame_rate = 25, seconds = 0/16, frequency_offset = 0",
           "1 00011001 0000 0")
NO_TIME_CODE = ("is_time_code = 0", "0")
NO_SKIP = ("skip_frames = 0", "0")
PREDICTIVE = ("suggested_gender = 0, coding_type = 0 (predictive)", "0 0")
ALL_TABLES = ("is_i_new_max, is_i_new_min, is_p_new_max, is_p_new_min = 1 1 1 1", "1 1 1 1")


@dataclass
class Frame:
    """What the decoder must give for one frame."""

    number: int
    faps: dict[int, int]
    viseme: tuple[int, int, int, int] | None = None
    expression: tuple[int, int, int, int, int, int] | None = None
    intra: bool = False
    start_code: bool = False
    time_code: tuple[int, int, int, int] | None = None


@dataclass
class HandBuilt:
    name: str
    fields: list[tuple]  # (field, bits) or (segment, bits, [(I/P, model, symbol, size)])
    frames: list[Frame]
    mask_types: list[tuple[int, ...]]  # fap_mask_type of groups 1..10, per intra frame
    source: str  # the .fap our encoder is given
    options: dict
    cli: list[str]
    minmax_sent: list[tuple[bool, ...]] = field(default_factory=list)

    @property
    def bits(self) -> str:
        return "".join(f[1].replace(" ", "") for f in self.fields)

    @property
    def data(self) -> bytes:
        bits = self.bits
        assert len(bits) % 8 == 0, f"{self.name}: {len(bits)} bits"
        return bytes(int(bits[i:i + 8], 2) for i in range(0, len(bits), 8))


def _mask(*faps: int) -> str:
    """A .fap mask line with 1 for ``faps``."""
    return " ".join("1" if k in faps else "0" for k in range(1, 69))


# Time codes (§2, fields 4–4d). 1 fps, head_yaw (FAP 49, QP 170) at fap_quant 1: step 170.
# Frame 0 (I, time code 0:59:58): 1000 → level (1000 + 85) // 170 = 6 → 6·170 = 1020.
#   I range: max code 1 → 1·60/1 = 60, min code 0 → 0; model 0..60 (61 symbols), symbol 6.
# Frame 1 (P): d = 1400 − 1020 = 380 → (380 + 85) // 170 = 2 → 1020 + 340 = 1360;
#   P range 0..60 (codes 1/0), symbol 2.
# Frame 2 (I, 1:00:00): 1700 → (1700 + 85) // 170 = 10 → 1700; I codes 1/0, symbol 10.
# Frame 3 (P): d = 1500 − 1700 = −200 → −((200 + 85) // 170) = −1 → 1530;
#   P codes 0/1 → range −60..0, symbol −1 + 60 = 59.
# The encoder's clock starts at 3598 s (time_code_start): frame 0 → 3598 s = 0 h 59 min
# 58 s, frame 2 → 3600 s = 1 h 0 min 0 s. Frame 1 ends at bit 263 (1 bit left in the byte:
# stuffing "0"), frame 3 at bit 487 (stuffing "0").
TIME_CODES = HandBuilt(
    "time_codes",
    [OBJECT_START, STUFF_ALIGNED, PLANE_START,
     INTRA,
     ("is_frame_rate = 1, frame_rate = 1, seconds = 0/16, frequency_offset = 0",
      "1 00000001 0000 0"),
     ("is_time_code = 1, hours = 0, minutes = 59, marker_bit = 1, seconds = 58",
      "1 00000 111011 1 111010"),
     NO_SKIP,
     ("fap_quant = 1", "00001"),
     ("groups 1-6: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100"),
     ("group 7: marker_bit 1, fap_mask_type 01, mask bits FAP 48-50 = 0 1 0", "1 01 010"),
     ("groups 8-10: marker_bit 1, fap_mask_type 00", "100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: 12 markers (groups 2-6), 1 (group 7), FAP 49 code 1, 5 markers (groups 8-10)",
      "111111111111 1 00001 11111"),
     ("I min: markers, FAP 49 code 0, markers", "111111111111 1 00000 11111"),
     ("P max: markers, FAP 49 code 1, markers", "111111111111 1 00001 11111"),
     ("P min: markers, FAP 49 code 0, markers", "111111111111 1 00000 11111"),
     ("segment C: FAP 49 symbol 6 of 61", "1110010", [("I", 49, 6, 61)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 49 symbol 2 of 61", "1111010", [("P", 49, 2, 61)]),
     ("next_start_code stuffing: 1 bit left", "0"), PLANE_START,
     INTRA,
     ("is_frame_rate = 1, frame_rate = 1, seconds = 0/16, frequency_offset = 0",
      "1 00000001 0000 0"),
     ("is_time_code = 1, hours = 1, minutes = 0, marker_bit = 1, seconds = 0",
      "1 00001 000000 1 000000"),
     NO_SKIP,
     ("fap_quant = 1", "00001"),
     ("groups 1-6: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100"),
     ("group 7: marker_bit 1, fap_mask_type 01, mask bits FAP 48-50 = 0 1 0", "1 01 010"),
     ("groups 8-10: marker_bit 1, fap_mask_type 00", "100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: markers, FAP 49 code 1, markers", "111111111111 1 00001 11111"),
     ("I min: markers, FAP 49 code 0, markers", "111111111111 1 00000 11111"),
     ("P max: markers, FAP 49 code 0, markers", "111111111111 1 00000 11111"),
     ("P min: markers, FAP 49 code 1, markers", "111111111111 1 00001 11111"),
     ("segment C: FAP 49 symbol 10 of 61", "1101001", [("I", 49, 10, 61)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 49 symbol 59 of 61", "0000011", [("P", 49, 59, 61)]),
     ("next_start_code stuffing: 1 bit left", "0"), END],
    [Frame(0, {49: 1020}, intra=True, start_code=True, time_code=(0, 59, 1, 58)),
     Frame(1, {49: 1360}),
     Frame(2, {49: 1700}, intra=True, start_code=True, time_code=(1, 0, 1, 0)),
     Frame(3, {49: 1530})],
    [(0, 0, 0, 0, 0, 0, 1, 0, 0, 0)] * 2,
    "2.1 time_codes 1 4\n" + "".join(f"{_mask(49)}\n{i} {v}\n"
                                     for i, v in enumerate((1000, 1400, 1700, 1500))),
    {"quant": 1, "intra_period": 2, "time_codes": True, "time_code_start": 3598.0},
    ["--quant", "1", "--intra", "2", "--time-codes", "--time-code-start", "59:58"],
)

# skip_frames (§2 field 5): nibbles summed while a nibble is 15 — 3 = 0011, 15 = 1111 0000,
# 20 = 1111 0101, 30 = 1111 1111 0000; present in I and P frames. number_of_frames_to_skip
# in frame k is the gap after it (V-DEC: NEXT_PTS += (skip + 1)/rate), so the frame numbers
# are 0, 0+1+3 = 4, 4+1+15 = 20, 20+1+20 = 41, 41+1+30 = 72.
# raise_l_i_eyebrow (FAP 31, QP 2) at fap_quant 2: step 4, half step 2.
# Frame 0 (I): 40 → (40 + 2) // 4 = 10 → 40; I codes max 1 (1·60/2 = 30), min 0: model
#   0..30 (31 symbols), symbol 10.
# P range: codes 1/1 → −30..30 (61 symbols), symbol = level + 30; the model adapts.
#   frame 1: d = 52 − 40 = 12 → (12 + 2) // 4 = 3 → 52, symbol 33;
#   frame 2: d = 0 → 0 → 52, symbol 30;
#   frame 3: d = 30 − 52 = −22 → −((22 + 2) // 4) = −6 → 28, symbol 24;
#   frame 4: d = 31 − 28 = 3 > 2 → (3 + 2) // 4 = 1 → 32, symbol 31.
# The end: frame 4 ends at bit 275, 5 bits left: stuffing 01111.
SKIP_FRAMES = HandBuilt(
    "skip_frames",
    [OBJECT_START,
     INTRA, RATE_25, NO_TIME_CODE,
     ("skip_frames = 1, number_of_frames_to_skip = 3", "1 0011"),
     ("fap_quant = 2", "00010"),
     ("groups 1-3: marker_bit 1, fap_mask_type 00", "100 100 100"),
     ("group 4: marker_bit 1, fap_mask_type 01, mask bits FAP 31-38", "1 01 10000000"),
     ("groups 5-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: 8 markers (groups 2-4), FAP 31 code 1, 10 markers", "11111111 00001 1111111111"),
     ("I min: markers, FAP 31 code 0, markers", "11111111 00000 1111111111"),
     ("P max: markers, FAP 31 code 1, markers", "11111111 00001 1111111111"),
     ("P min: markers, FAP 31 code 1, markers", "11111111 00001 1111111111"),
     ("segment C: FAP 31 symbol 10 of 31", "101010", [("I", 31, 10, 31)]),
     P_FRAME, ("skip_frames = 1, number_of_frames_to_skip = 15 + 0", "1 1111 0000"),
     ("segment C: FAP 31 symbol 33 of 61", "0111001", [("P", 31, 33, 61)]),
     P_FRAME, ("skip_frames = 1, number_of_frames_to_skip = 15 + 5", "1 1111 0101"),
     ("segment C: FAP 31 symbol 30 of 61", "1000001", [("P", 31, 30, 61)]),
     P_FRAME, ("skip_frames = 1, number_of_frames_to_skip = 15 + 15 + 0", "1 1111 1111 0000"),
     ("segment C: FAP 31 symbol 24 of 61", "1001110", [("P", 31, 24, 61)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 31 symbol 31 of 61", "01111001", [("P", 31, 31, 61)]),
     ("next_start_code stuffing: 5 bits left", "01111"), END],
    [Frame(0, {31: 40}, intra=True), Frame(4, {31: 52}), Frame(20, {31: 52}),
     Frame(41, {31: 28}), Frame(72, {31: 32})],
    [(0, 0, 0, 1, 0, 0, 0, 0, 0, 0)],
    "2.1 skip_frames 25 5\n" + "".join(f"{_mask(31)}\n{n} {v}\n" for n, v in
                                       ((0, 40), (4, 52), (20, 52), (41, 30), (72, 31))),
    {"quant": 2, "start_codes": False},
    ["--quant", "2", "--no-start-codes"],
)

# Every fap_mask_type in one intra frame (§3.3): group 1 type 2 (bits 1 0: viseme only),
# group 2 type 1 (open_jaw 3 and raise_b_midlip 5), group 5 type 3 (all four cheek FAPs
# 39-42, no bits), group 9 type 2 (raise_nose 63), all others type 0. fap_quant 2.
# Viseme (§3.8): I ranges select 0..14 (15 symbols), blend 0..(63 + 1) // 2 = 32 (33).
#   frame 0: select1 1, select2 10, blend 45 → (45 + 1) // 2 = 23 → 46; viseme_def 1.
#   frame 1 (P, ranges −14..14 (29) and −32..32 (65)): select1 1 (d 0, symbol 14),
#   select2 11 (d 1, symbol 15), blend 30: d = 30 − 46 = −16 → −((16 + 1) // 2) = −8 →
#   46 − 16 = 30, symbol −8 + 32 = 24; viseme_def 1.
# Low-level FAPs, step QP·2: FAP 3 → 8, FAPs 5 and 39-42 → 4, FAP 63 → 2.
#   frame 0: 3: 100 → (100 + 4) // 8 = 13 → 104; 5: −30 → −((30 + 2) // 4) = −8 → −32;
#   39: 20 → 5 → 20; 40: −12 → −3 → −12; 41: 0 → 0; 42: 7 → (7 + 2) // 4 = 2 → 8;
#   63: 11 → (11 + 1) // 2 = 6 → 12.
#   I codes = ⌈|level|·2/60⌉ on the side used: 1 for every non-zero level (range 30), so
#   models 0..30 or −30..0 (31 symbols) and 0..0 (1 symbol) for FAP 41; symbols 13,
#   −8+30 = 22, 5, −3+30 = 27, 0, 2, 6.
#   frame 1: 3: d = 120 − 104 = 16 → (16 + 4) // 8 = 2 → 120 (P 0..30, symbol 2);
#   5: d = 2 ≤ 2 → 0 → −32; 39-42 unchanged (P 0..0); 63: d = 5 − 12 = −7 → −4 → 12 − 8 = 4
#   (P −30..0, symbol 26).
MASK_TYPES = HandBuilt(
    "mask_types",
    [OBJECT_START, STUFF_ALIGNED, PLANE_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 2", "00010"),
     ("group 1: marker_bit 1, fap_mask_type 10, mask bits FAP 1-2 = 1 0", "1 10 10"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 3 and 5",
      "1 01 1010000000000000"),
     ("groups 3-4: marker_bit 1, fap_mask_type 00", "100 100"),
     ("group 5: marker_bit 1, fap_mask_type 11 (FAPs 39-42, no bits)", "1 11"),
     ("groups 6-8: marker_bit 1, fap_mask_type 00", "100 100 100"),
     ("group 9: marker_bit 1, fap_mask_type 10, mask bits FAP 61-64 = 0 0 1 0", "1 10 0010"),
     ("group 10: marker_bit 1, fap_mask_type 00", "100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker, FAP 3 code 1, FAP 5 code 0, 9 markers (rest of group 2, groups 3-5), "
      "FAPs 39-42 codes 1 0 0 1, 7 markers (groups 6-9), FAP 63 code 1, 1 marker",
      "1 00001 00000 111111111 00001 00000 00000 00001 1111111 00001 1"),
     ("I min: FAP 3 code 0, FAP 5 code 1, FAPs 39-42 codes 0 1 0 0, FAP 63 code 0",
      "1 00000 00001 111111111 00000 00001 00000 00000 1111111 00000 1"),
     ("P max: FAP 3 code 1, all others 0",
      "1 00001 00000 111111111 00000 00000 00000 00000 1111111 00000 1"),
     ("P min: FAP 63 code 1, all others 0",
      "1 00000 00000 111111111 00000 00000 00000 00000 1111111 00001 1"),
     ("segment A: viseme_select1 1 of 15, viseme_select2 10 of 15, viseme_blend 23 of 33",
      "11100010101111",
      [("I", "viseme_select1", 1, 15), ("I", "viseme_select2", 10, 15),
       ("I", "viseme_blend", 23, 33)]),
     ("viseme_def = 1", "1"),
     ("segment C: FAPs 3, 5, 39, 40, 41, 42, 63 = symbols 13, 22, 5, 27, 0, 2, 6",
      "1000111010111011110001000110011",
      [("I", 3, 13, 31), ("I", 5, 22, 31), ("I", 39, 5, 31), ("I", 40, 27, 31),
       ("I", 41, 0, 1), ("I", 42, 2, 31), ("I", 63, 6, 31)]),
     P_FRAME, NO_SKIP,
     ("segment A: symbols 14 of 29, 15 of 29, 24 of 65", "01111111101110110",
      [("P", "viseme_select1", 14, 29), ("P", "viseme_select2", 15, 29),
       ("P", "viseme_blend", 24, 65)]),
     ("viseme_def = 1", "1"),
     ("segment C: symbols 2 of 31, five of 1, 26 of 31", "11101000011",
      [("P", 3, 2, 31), ("P", 5, 0, 1), ("P", 39, 0, 1), ("P", 40, 0, 1), ("P", 41, 0, 1),
       ("P", 42, 0, 1), ("P", 63, 26, 31)]),
     ("next_start_code stuffing: 3 bits left", "011"), END],
    [Frame(0, {3: 104, 5: -32, 39: 20, 40: -12, 41: 0, 42: 8, 63: 12}, viseme=(1, 10, 46, 1),
           intra=True, start_code=True),
     Frame(1, {3: 120, 5: -32, 39: 20, 40: -12, 41: 0, 42: 8, 63: 4}, viseme=(1, 11, 30, 1))],
    [(2, 1, 0, 0, 3, 0, 0, 0, 2, 0)],
    "2.1 mask_types 25 2\n"
    f"{_mask(1, 3, 5, 39, 40, 41, 42, 63)}\n0 1 10 45 1 100 -30 20 -12 0 7 11\n"
    f"{_mask(1, 3, 5, 39, 40, 41, 42, 63)}\n1 1 11 30 1 120 -30 20 -12 0 8 5\n",
    {"quant": 2, "explicit_mask_type": (2, 1, 1, 1, 1, 1, 1, 1, 2, 1)},
    ["--quant", "2", "--mask-type", "2,1,1,1,1,1,1,1,2,1"],
)

# fap_quant 0 (§4.6: step 0 = no quantisation; §3.4: ranges = code·60, no division;
# §3.8: blend/intensity ranges stay 63). Expression (FAP 2, group 1 type 1 bits 0 1),
# thrust_jaw (14) and yaw_l_eyeball (23, QP 128 but step 128·0 = 0: exact values).
# Expression I ranges: selects 0..6 (7 symbols), intensities 0..63 (64); P: −6..6 (13),
# −63..63 (127); symbol = value (I) or difference − minimum (P).
#   frame 0: joy 50, surprise 13 (symbols 1, 50, 6, 13), init_face 1, expression_def 0.
#   frame 1: intensity1 51 (d +1 → symbol 1 + 63 = 64), the other three unchanged
#   (symbols 0 + 6 = 6, 0 + 6 = 6, 0 + 63 = 63), flags 1 0.
#   frame 2: select1 3 (d +2 → symbol 8), intensity2 20 (d +7 → symbol 70), flags 0 1.
# Low-level: 14: 7, 8, 5 (I 0..60 from code 1/0: symbol 7; P diffs +1, −3 → codes 1/1,
#   −60..60: symbols 61, 57); 23: −1000, −1003, −1003 (I code 0/⌈1000/60⌉ = 17 →
#   −1020..0, symbol −1000 + 1020 = 20; P diffs −3, 0 → codes 0/1, −60..0: symbols 57, 60).
FAP_QUANT_0 = HandBuilt(
    "fap_quant_0",
    [OBJECT_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 0", "00000"),
     ("group 1: marker_bit 1, fap_mask_type 01, mask bits FAP 1-2 = 0 1", "1 01 01"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 14",
      "1 01 0000000000010000"),
     ("group 3: marker_bit 1, fap_mask_type 01, mask bits FAP 19-30: 23",
      "1 01 000010000000"),
     ("groups 4-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: 3 markers, FAP 14 code 1, 3 markers (group 2 j=12, group 3 j=0, 4), "
      "FAP 23 code 0, 12 markers", "111 00001 111 00000 111111111111"),
     ("I min: FAP 14 code 0, FAP 23 code 17", "111 00000 111 10001 111111111111"),
     ("P max: FAP 14 code 1, FAP 23 code 0", "111 00001 111 00000 111111111111"),
     ("P min: FAP 14 code 1, FAP 23 code 1", "111 00001 111 00001 111111111111"),
     ("segment B: expression symbols 1 of 7, 50 of 64, 6 of 7, 13 of 64",
      "1011111001011000111",
      [("I", "expression_select1", 1, 7), ("I", "expression_intensity1", 50, 64),
       ("I", "expression_select2", 6, 7), ("I", "expression_intensity2", 13, 64)]),
     ("init_face = 1, expression_def = 0", "1 0"),
     ("segment C: FAP 14 symbol 7 of 61, FAP 23 symbol 20 of 1021", "11100010100010010",
      [("I", 14, 7, 61), ("I", 23, 20, 1021)]),
     P_FRAME, NO_SKIP,
     ("segment B: symbols 6 of 13, 64 of 127, 6 of 13, 63 of 127", "01111111110101111011111",
      [("P", "expression_select1", 6, 13), ("P", "expression_intensity1", 64, 127),
       ("P", "expression_select2", 6, 13), ("P", "expression_intensity2", 63, 127)]),
     ("init_face = 1, expression_def = 0", "1 0"),
     ("segment C: FAP 14 symbol 61 of 121, FAP 23 symbol 57 of 61", "01111100111100",
      [("P", 14, 61, 121), ("P", 23, 57, 61)]),
     P_FRAME, NO_SKIP,
     ("segment B: symbols 8 of 13, 63 of 127, 6 of 13, 70 of 127", "0101001001011010011100",
      [("P", "expression_select1", 8, 13), ("P", "expression_intensity1", 63, 127),
       ("P", "expression_select2", 6, 13), ("P", "expression_intensity2", 70, 127)]),
     ("init_face = 0, expression_def = 1", "0 1"),
     ("segment C: FAP 14 symbol 57 of 121, FAP 23 symbol 60 of 61", "10000110010011",
      [("P", 14, 57, 121), ("P", 23, 60, 61)]),
     ("next_start_code stuffing: 3 bits left", "011"), END],
    [Frame(0, {14: 7, 23: -1000}, expression=(1, 50, 6, 13, 1, 0), intra=True),
     Frame(1, {14: 8, 23: -1003}, expression=(1, 51, 6, 13, 1, 0)),
     Frame(2, {14: 5, 23: -1003}, expression=(3, 51, 6, 20, 0, 1))],
    [(1, 1, 1, 0, 0, 0, 0, 0, 0, 0)],
    "2.1 fap_quant_0 25 3\n"
    f"{_mask(2, 14, 23)}\n0 1 50 6 13 1 0 7 -1000\n"
    f"{_mask(2, 14, 23)}\n1 1 51 6 13 1 0 8 -1003\n"
    f"{_mask(2, 14, 23)}\n2 3 51 6 20 0 1 5 -1003\n",
    {"quant": 0, "start_codes": False},
    ["--quant", "0", "--no-start-codes"],
)

# Decoder-default min/max (§4.7, §4.9): no table sent (flags 0000), so the decoder installs
# its defaults at this first intra frame, scaled by fap_quant 7 with C truncation:
#   open_jaw (3, QP 4, step 28): I ⌈1080/60⌉·60 = 1080 → 1080/7 = 154 (−154..154, 309
#   symbols), P 360/7 = 51 (−51..51, 103 symbols);
#   raise_nose (63, QP 1, step 7): I 680 rounds up to 720 → 720/7 = 102 (205 symbols),
#   P 180/7 = 25 (51 symbols);
#   blend 0..(63 + 3) // 7 = 9 (10 symbols), P −9..9 (19); selects 0..14 / −14..14.
# Frame 0: open_jaw 300 → (300 + 14) // 28 = 11 → 308, symbol 11 + 154 = 165;
#   raise_nose −100 → −((100 + 3) // 7) = −14 → −98, symbol −14 + 102 = 88;
#   viseme 5, 7, blend 40 → (40 + 3) // 7 = 6 → 42 (symbols 5, 7, 6); viseme_def 0.
# Frame 1: open_jaw d = 250 − 308 = −58 → −((58 + 14) // 28) = −2 → 252, symbol 49;
#   raise_nose d = −60 + 98 = 38 → (38 + 3) // 7 = 5 → −63, symbol 30;
#   viseme unchanged (symbols 14, 14, 9).
DEFAULT_MINMAX = HandBuilt(
    "default_minmax",
    [OBJECT_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 7", "00111"),
     ("group 1: marker_bit 1, fap_mask_type 01, mask bits FAP 1-2 = 1 0", "1 01 10"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 3",
      "1 01 1000000000000000"),
     ("groups 3-8: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100"),
     ("group 9: marker_bit 1, fap_mask_type 01, mask bits FAP 61-64 = 0 0 1 0", "1 01 0010"),
     ("group 10: marker_bit 1, fap_mask_type 00", "100"),
     PREDICTIVE,
     ("is_i_new_max, is_i_new_min, is_p_new_max, is_p_new_min = 0 0 0 0 (no tables)",
      "0 0 0 0"),
     ("segment A: symbols 5 of 15, 7 of 15, 6 of 10", "101000011111",
      [("I", "viseme_select1", 5, 15), ("I", "viseme_select2", 7, 15),
       ("I", "viseme_blend", 6, 10)]),
     ("viseme_def = 0", "0"),
     ("segment C: FAP 3 symbol 165 of 309, FAP 63 symbol 88 of 205", "01110110111100010",
      [("I", 3, 165, 309), ("I", 63, 88, 205)]),
     P_FRAME, NO_SKIP,
     ("segment A: symbols 14 of 29, 14 of 29, 9 of 19", "011111111111111",
      [("P", "viseme_select1", 14, 29), ("P", "viseme_select2", 14, 29),
       ("P", "viseme_blend", 9, 19)]),
     ("viseme_def = 0", "0"),
     ("segment C: FAP 3 symbol 49 of 103, FAP 63 symbol 30 of 51", "10000100101101",
      [("P", 3, 49, 103), ("P", 63, 30, 51)]),
     ("next_start_code stuffing: 6 bits left", "011111"), END],
    [Frame(0, {3: 308, 63: -98}, viseme=(5, 7, 42, 0), intra=True),
     Frame(1, {3: 252, 63: -63}, viseme=(5, 7, 42, 0))],
    [(1, 1, 0, 0, 0, 0, 0, 0, 1, 0)],
    "2.1 default_minmax 25 2\n"
    f"{_mask(1, 3, 63)}\n0 5 7 40 0 300 -100\n{_mask(1, 3, 63)}\n1 5 7 42 0 250 -60\n",
    {"quant": 7, "minmax": "auto", "start_codes": False},
    ["--quant", "7", "--minmax", "auto", "--no-start-codes"],
    minmax_sent=[(False,) * 4],
)

# A mask change between P frames — at an intra frame, the only place a mask can be sent
# (module docstring). fap_quant 3; open_jaw (3, step 12), lower_t_midlip (4, step 6),
# head_pitch (48, step 510). Codes ⌈|level|·3/60⌉ = 1 for every level used → range 60/3 = 20.
# Frame 0 (I, FAPs 3 and 48): 200 → (200 + 6) // 12 = 17 → 204; 3000 → (3000 + 255) // 510
#   = 6 → 3060. Models 0..20 (21 symbols): symbols 17, 6.
# Frame 1 (P): d = 230 − 204 = 26 → (26 + 6) // 12 = 2 → 228 (P 0..20, symbol 2);
#   d = 2000 − 3060 = −1060 → −((1060 + 255) // 510) = −2 → 2040 (P −20..0, symbol 18).
# Frame 2 (I, new mask: FAPs 4 and 48; open_jaw is no longer sent): −40 → −((40 + 3) // 6)
#   = −7 → −42 (−20..0, symbol 13); 2100 → (2100 + 255) // 510 = 4 → 2040 (symbol 4).
# Frame 3 (P, predicted from frame 2): d = −20 + 42 = 22 → (22 + 3) // 6 = 4 → −18
#   (P 0..20, symbol 4); d = 2600 − 2040 = 560 → (560 + 255) // 510 = 1 → 2550 (symbol 1).
MASK_CHANGE = HandBuilt(
    "mask_change",
    [OBJECT_START, STUFF_ALIGNED, PLANE_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 3", "00011"),
     ("group 1: marker_bit 1, fap_mask_type 00", "100"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 3",
      "1 01 1000000000000000"),
     ("groups 3-6: marker_bit 1, fap_mask_type 00", "100 100 100 100"),
     ("group 7: marker_bit 1, fap_mask_type 01, mask bits FAP 48-50 = 1 0 0", "1 01 100"),
     ("groups 8-10: marker_bit 1, fap_mask_type 00", "100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker, FAP 3 code 1, 12 markers, FAP 48 code 1, 5 markers",
      "1 00001 111111111111 00001 11111"),
     ("I min: FAP 3 code 0, FAP 48 code 0", "1 00000 111111111111 00000 11111"),
     ("P max: FAP 3 code 1, FAP 48 code 0", "1 00001 111111111111 00000 11111"),
     ("P min: FAP 3 code 0, FAP 48 code 1", "1 00000 111111111111 00001 11111"),
     ("segment C: FAP 3 symbol 17 of 21, FAP 48 symbol 6 of 21", "0010110011",
      [("I", 3, 17, 21), ("I", 48, 6, 21)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 3 symbol 2 of 21, FAP 48 symbol 18 of 21", "1101110011",
      [("P", 3, 2, 21), ("P", 48, 18, 21)]),
     ("next_start_code stuffing: 1 bit left", "0"), PLANE_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 3", "00011"),
     ("group 1: marker_bit 1, fap_mask_type 00", "100"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 4",
      "1 01 0100000000000000"),
     ("groups 3-6: marker_bit 1, fap_mask_type 00", "100 100 100 100"),
     ("group 7: marker_bit 1, fap_mask_type 01, mask bits FAP 48-50 = 1 0 0", "1 01 100"),
     ("groups 8-10: marker_bit 1, fap_mask_type 00", "100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker, FAP 4 code 0, 12 markers, FAP 48 code 1, 5 markers",
      "1 00000 111111111111 00001 11111"),
     ("I min: FAP 4 code 1, FAP 48 code 0", "1 00001 111111111111 00000 11111"),
     ("P max: FAP 4 code 1, FAP 48 code 1", "1 00001 111111111111 00001 11111"),
     ("P min: FAP 4 code 0, FAP 48 code 0", "1 00000 111111111111 00000 11111"),
     ("segment C: FAP 4 symbol 13 of 21, FAP 48 symbol 4 of 21", "0101111011",
      [("I", 4, 13, 21), ("I", 48, 4, 21)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 4 symbol 4 of 21, FAP 48 symbol 1 of 21", "1100111001",
      [("P", 4, 4, 21), ("P", 48, 1, 21)]),
     ("next_start_code stuffing: 1 bit left", "0"), END],
    [Frame(0, {3: 204, 48: 3060}, intra=True, start_code=True),
     Frame(1, {3: 228, 48: 2040}),
     Frame(2, {4: -42, 48: 2040}, intra=True, start_code=True),
     Frame(3, {4: -18, 48: 2550})],
    [(0, 1, 0, 0, 0, 0, 1, 0, 0, 0)] * 2,
    "2.1 mask_change 25 4\n"
    f"{_mask(3, 48)}\n0 200 3000\n{_mask(3, 48)}\n1 230 2000\n"
    f"{_mask(4, 48)}\n2 -40 2100\n{_mask(4, 48)}\n3 -20 2600\n",
    {"quant": 3, "intra_period": 0},
    ["--quant", "3", "--intra", "0"],
)

# Plane start codes between P frames (§1.2: optional before any plane). Each P plane starts
# byte aligned after its start code; the three P frames are 16, 15 and 17 bits long, so the
# stuffing after them is the whole byte 0x7F, a single 0, and 0111111.
# stretch_l/r_cornerlip (6, 7; QP 2) at fap_quant 1: step 2, half step 1.
# Frame 0 (I): 6: 50 → (50 + 1) // 2 = 25 → 50 (codes 1/0: 0..60, symbol 25);
#   7: −50 → −25 → −50 (codes 0/1: −60..0, symbol 35).
# P ranges −60..0 for both (codes 0/1); symbol = level + 60:
#   frame 1: d = 31 − 50 = −19 → −((19 + 1) // 2) = −10 → 30 (symbol 50);
#            d = −60 + 50 = −10 → −5 → −60 (symbol 55);
#   frame 2: d = 12 − 30 = −18 → −9 → 12 (51); d = −10 → −5 → −70 (55);
#   frame 3: d = −2 − 12 = −14 → −7 → −2 (53); d = −86 + 70 = −16 → −8 → −86 (52).
P_START_CODES = HandBuilt(
    "p_start_codes",
    [OBJECT_START, STUFF_ALIGNED, PLANE_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 1", "00001"),
     ("group 1: marker_bit 1, fap_mask_type 00", "100"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 6 and 7",
      "1 01 0001100000000000"),
     ("groups 3-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker (j=0), FAP 6 code 1, marker (j=4), FAP 7 code 0, 16 markers",
      "1 00001 1 00000 1111111111111111"),
     ("I min: FAP 6 code 0, FAP 7 code 1", "1 00000 1 00001 1111111111111111"),
     ("P max: FAP 6 code 0, FAP 7 code 0", "1 00000 1 00000 1111111111111111"),
     ("P min: FAP 6 code 1, FAP 7 code 1", "1 00001 1 00001 1111111111111111"),
     ("segment C: FAP 6 symbol 25 of 61, FAP 7 symbol 35 of 61", "1001010010100",
      [("I", 6, 25, 61), ("I", 7, 35, 61)]),
     ("next_start_code stuffing: 7 bits left", "0111111"), PLANE_START,
     P_FRAME, NO_SKIP,
     ("segment C: symbols 50, 55 of 61", "001010100101", [("P", 6, 50, 61), ("P", 7, 55, 61)]),
     STUFF_ALIGNED, PLANE_START,
     P_FRAME, NO_SKIP,
     ("segment C: symbols 51, 55 of 61", "00100101100", [("P", 6, 51, 61), ("P", 7, 55, 61)]),
     ("next_start_code stuffing: 1 bit left", "0"), PLANE_START,
     P_FRAME, NO_SKIP,
     ("segment C: symbols 53, 52 of 61", "0001110100011", [("P", 6, 53, 61), ("P", 7, 52, 61)]),
     ("next_start_code stuffing: 7 bits left", "0111111"), END],
    [Frame(0, {6: 50, 7: -50}, intra=True, start_code=True),
     Frame(1, {6: 30, 7: -60}, start_code=True),
     Frame(2, {6: 12, 7: -70}, start_code=True),
     Frame(3, {6: -2, 7: -86}, start_code=True)],
    [(0, 1, 0, 0, 0, 0, 0, 0, 0, 0)],
    "2.1 p_start_codes 25 4\n" + "".join(f"{_mask(6, 7)}\n{i} {a} {b}\n" for i, (a, b) in
                                         enumerate(((50, -50), (31, -60), (12, -70),
                                                    (-2, -86)))),
    {"quant": 1, "p_start_codes": True},
    ["--quant", "1", "--p-start-codes"],
)

# A frame that ends in the byte where the decoder starts reading it may not be followed by
# a start code: the decoder looks for one at the next byte boundary (one byte further when
# aligned) *before* it reads a frame (§1.2, §1.3), and would take that frame's successor's
# start code for its own and drop it (test_start_code_after_a_short_frame_hides_it). So our
# encoder leaves out the start code of intra frame 2 here. FAP 6 (QP 2) at fap_quant 1:
# Frame 0 (I): 160 → (160 + 1) // 2 = 80 → 160; I codes 2/0 → 0..120 (121 symbols),
#   symbol 80: an 8-bit segment, so the frame ends byte aligned at bit 248.
# Frame 1 (P): d = 161 − 160 = 1 ≤ 1 → 0 → 160; P codes 0/0, a 1-symbol model that costs
#   no bits: segment = flush "01", frame = 0 01 0 01, bits 248..254 of one byte.
# Frame 2 (I, no start code): 150 → (150 + 1) // 2 = 75 → 150; I codes 2/0, symbol 75.
# Frame 3 (P): d = 170 − 150 = 20 → (20 + 1) // 2 = 10 → 170; P codes 1/0 → 0..60,
#   symbol 10.
SHORT_P_FRAME = HandBuilt(
    "short_p_frame",
    [OBJECT_START, STUFF_ALIGNED, PLANE_START,
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 1", "00001"),
     ("group 1: marker_bit 1, fap_mask_type 00", "100"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 6",
      "1 01 0001000000000000"),
     ("groups 3-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker, FAP 6 code 2, 17 markers", "1 00010 11111111111111111"),
     ("I min: FAP 6 code 0", "1 00000 11111111111111111"),
     ("P max: FAP 6 code 0", "1 00000 11111111111111111"),
     ("P min: FAP 6 code 0", "1 00000 11111111111111111"),
     ("segment C: FAP 6 symbol 80 of 121", "01010101", [("I", 6, 80, 121)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 6 symbol 0 of 1 (no bits) + flush", "01", [("P", 6, 0, 1)]),
     INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
     ("fap_quant = 1", "00001"),
     ("group 1: marker_bit 1, fap_mask_type 00", "100"),
     ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 6",
      "1 01 0001000000000000"),
     ("groups 3-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100 100 100"),
     PREDICTIVE, ALL_TABLES,
     ("I max: marker, FAP 6 code 2, 17 markers", "1 00010 11111111111111111"),
     ("I min: FAP 6 code 0", "1 00000 11111111111111111"),
     ("P max: FAP 6 code 1", "1 00001 11111111111111111"),
     ("P min: FAP 6 code 0", "1 00000 11111111111111111"),
     ("segment C: FAP 6 symbol 75 of 121", "01100000", [("I", 6, 75, 121)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 6 symbol 10 of 61", "1101001", [("P", 6, 10, 61)]),
     ("next_start_code stuffing: 7 bits left", "0111111"), END],
    [Frame(0, {6: 160}, intra=True, start_code=True), Frame(1, {6: 160}),
     Frame(2, {6: 150}, intra=True), Frame(3, {6: 170})],
    [(0, 1, 0, 0, 0, 0, 0, 0, 0, 0)] * 2,
    "2.1 short_p_frame 25 4\n" + "".join(f"{_mask(6)}\n{i} {v}\n"
                                         for i, v in enumerate((160, 161, 150, 170))),
    {"quant": 1, "intra_period": 2},
    ["--quant", "1", "--intra", "2"],
)

# An intra frame's fields up to coding_type: open_jaw alone at fap_quant 1, 25 fps.
OPEN_JAW_INTRA = [
    INTRA, RATE_25, NO_TIME_CODE, NO_SKIP,
    ("fap_quant = 1", "00001"),
    ("group 1: marker_bit 1, fap_mask_type 00", "100"),
    ("group 2: marker_bit 1, fap_mask_type 01, mask bits FAP 3-18: 3", "1 01 1000000000000000"),
    ("groups 3-10: marker_bit 1, fap_mask_type 00", "100 100 100 100 100 100 100 100"),
    PREDICTIVE]

# The facts' own worked example (§4.11: open_jaw only, fap_quant 1, default ranges I ±1080,
# P ±360): 100 → (100 + 2) // 4 = 25, symbol 25 + 1080 = 1105 of 2161; 108: d = 8 → 2,
# symbol 362 of 721. It checks the reference coder, and our encoder against the facts.
FACTS_EXAMPLE = HandBuilt(
    "facts_example",
    [OBJECT_START,
     *OPEN_JAW_INTRA, ("no new min/max", "0 0 0 0"),
     ("segment C: FAP 3 symbol 1105 of 2161", "011111010000", [("I", 3, 1105, 2161)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 3 symbol 362 of 721", "01111111001", [("P", 3, 362, 721)]),
     ("next_start_code stuffing: 1 bit left", "0"), END],
    [Frame(0, {3: 100}, intra=True), Frame(1, {3: 108})],
    [(0, 1, 0, 0, 0, 0, 0, 0, 0, 0)],
    "2.1 demo 25 2\n" + "".join(f"{_mask(3)}\n{i} {v}\n" for i, v in enumerate((100, 108))),
    {"quant": 1, "minmax": "auto", "start_codes": False},
    ["--quant", "1", "--minmax", "auto", "--no-start-codes"],
    minmax_sent=[(False,) * 4],
)

# Some tables sent, the others from the defaults: the four flags are independent (§3.2 step
# 5); §4.7: defaults first, then the sent tables overwrite. Our encoder's minmax="needed"
# sends a table only where the decoder's current range does not hold the data.
# open_jaw (QP 4) at fap_quant 1, defaults I ±1080, P ±360 (FACTS_EXAMPLE):
# Frame 0: 4400 → (4400 + 2) // 4 = 1100 → 4400: beyond I max 1080, so I max is sent with
#   code ⌈1100/60⌉ = 19 → 1140; I min keeps −1080: model −1080..1140 (2221 symbols),
#   symbol 1100 + 1080 = 2180.
# Frame 1: 2800: d = −1600 → −((1600 + 2) // 4) = −400 → 2800: beyond P min −360, so P min
#   is sent with code ⌈400/60⌉ = 7 → −420; P max keeps 360: model −420..360 (781),
#   symbol −400 + 420 = 20.
PARTIAL_TABLES = HandBuilt(
    "partial_tables",
    [OBJECT_START,
     *OPEN_JAW_INTRA,
     ("is_i_new_max = 1, is_i_new_min = 0, is_p_new_max = 0, is_p_new_min = 1", "1 0 0 1"),
     ("I max: marker, FAP 3 code 19, 17 markers", "1 10011 11111111111111111"),
     ("P min: marker, FAP 3 code 7, 17 markers", "1 00111 11111111111111111"),
     ("segment C: FAP 3 symbol 2180 of 2221", "000001001010", [("I", 3, 2180, 2221)]),
     P_FRAME, NO_SKIP,
     ("segment C: FAP 3 symbol 20 of 781", "11111001001", [("P", 3, 20, 781)]),
     ("next_start_code stuffing: 3 bits left", "011"), END],
    [Frame(0, {3: 4400}, intra=True), Frame(1, {3: 2800})],
    [(0, 1, 0, 0, 0, 0, 0, 0, 0, 0)],
    "2.1 partial_tables 25 2\n" + "".join(f"{_mask(3)}\n{i} {v}\n"
                                          for i, v in enumerate((4400, 2800))),
    {"quant": 1, "minmax": "needed", "start_codes": False},
    ["--quant", "1", "--minmax", "needed", "--no-start-codes"],
    minmax_sent=[(True, False, False, True)],
)

CASES = [TIME_CODES, SKIP_FRAMES, MASK_TYPES, FAP_QUANT_0, DEFAULT_MINMAX, PARTIAL_TABLES,
         MASK_CHANGE, P_START_CODES, SHORT_P_FRAME, FACTS_EXAMPLE]
IDS = [c.name for c in CASES]


# -- the streams are what they say ---------------------------------------------------------

def test_reference_coder_reproduces_the_facts_worked_example():
    # §4.11 lists the stream's bytes and its two segments
    assert FACTS_EXAMPLE.data == bytes.fromhex(
        "000001BA B1900196 00024924 9007D027 F2 000001B1".replace(" ", ""))
    coder = RefArithEncoder()
    coder.encode(1105, RefModel(2161))
    assert coder.flush() == "011111010000"
    coder = RefArithEncoder()
    coder.encode(362, RefModel(721))
    assert coder.flush() == "01111111001"
    assert RefArithEncoder().flush() == "01"  # an empty segment costs 2 bits (§3.5)


def test_reference_coder_stuffs_after_22_zeros():
    # the last symbol of a fresh 1000-symbol model owns [0, 1) of 1000: about 10 zeros each
    coder = RefArithEncoder()
    for _ in range(3):
        coder.encode(999, RefModel(1000))
    bits = coder.flush()
    assert "0" * 23 not in bits and bits.startswith("0" * 22 + "1")


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_segments_follow_the_reference_coder(case):
    models: dict[tuple[str, object], RefModel] = {}
    segments = 0
    for entry in case.fields:
        if entry[0].startswith("is_intra = 1"):
            models = {}  # every model is rebuilt uniform at an intra frame (§4.5)
        if len(entry) == 3:
            coder = RefArithEncoder()
            for kind, key, symbol, size in entry[2]:
                model = models.setdefault((kind, key), RefModel(size))
                assert len(model.freq) == size and 0 <= symbol < size
                coder.encode(symbol, model)
            assert coder.flush() == entry[1], entry[0]
            segments += 1
    assert segments >= 2


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_start_codes_are_byte_aligned(case):
    pos = 0
    for entry in case.fields:
        bits = entry[1].replace(" ", "")
        assert set(bits) <= {"0", "1"}, entry[0]
        if entry in (OBJECT_START, PLANE_START, END):
            assert pos % 8 == 0, entry[0]
        pos += len(bits)
    assert pos % 8 == 0 and case.fields[-1] == END


# -- (a) the decoder and the commands --------------------------------------------------------

def _check_sequence(seq, case: HandBuilt) -> None:
    assert list(seq.frame_numbers) == [f.number for f in case.frames]
    for i, want in enumerate(case.frames):
        coded = {int(k) + 1 for k in np.flatnonzero(seq.mask[i, 2:]) + 2}
        assert coded == set(want.faps), i
        assert {k: int(seq.values[i, k - 1]) for k in coded} == want.faps, i
        assert bool(seq.mask[i, 0]) == (want.viseme is not None)
        assert bool(seq.mask[i, 1]) == (want.expression is not None)
        if want.viseme is not None:
            assert tuple(seq.viseme[i]) == want.viseme, i
        if want.expression is not None:
            assert tuple(seq.expression[i]) == want.expression, i


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_decoder_gives_the_hand_worked_values(case):
    result = decode_fba(case.data)
    _check_sequence(result.sequence, case)
    assert list(result.is_intra) == [f.intra for f in case.frames]
    assert list(result.start_code) == [f.start_code for f in case.frames]
    assert result.time_codes == {i: f.time_code for i, f in enumerate(case.frames)
                                 if f.time_code is not None}
    assert [h.mask_types for h in result.intra_headers] == case.mask_types
    if case.minmax_sent:
        assert result.minmax_sent == case.minmax_sent
    rate = 1.0 if case is TIME_CODES else 25.0
    assert result.frame_rate == rate
    assert np.allclose(result.pts, [f.number / rate for f in case.frames])


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_frame_at_a_time_decoder_byte_by_byte(case):
    """The player's decoder (Python path, one byte at a time) gives the same frames."""
    decoder = FbaStreamDecoder()
    frames = []
    for k in range(len(case.data)):
        frames += decoder.feed(case.data[k:k + 1], final=k + 1 == len(case.data))
    assert decoder.finished
    assert [f.frame_number for f in frames] == [f.number for f in case.frames]
    for got, want in zip(frames, case.frames, strict=True):
        assert {int(k) + 1: int(got.values[k]) for k in np.flatnonzero(got.mask[2:]) + 2} \
            == want.faps
        assert (got.viseme and got.viseme.as_tuple()) == want.viseme
        assert (got.expression and got.expression.as_tuple()) == want.expression


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_decode_and_inspect_commands(case, tmp_path, capsys):
    stream = tmp_path / f"{case.name}.fba"
    stream.write_bytes(case.data)
    out = tmp_path / f"{case.name}.fap"
    assert main(["decode", str(stream), "-o", str(out)]) == 0
    _check_sequence(read_fap(out), case)
    capsys.readouterr()
    assert main(["inspect", str(stream), "--json", "--show-frames"]) == 0
    info = json.loads(capsys.readouterr().out)
    frames = info["frames"]
    assert [f["type"] for f in frames] == ["I" if f.intra else "P" for f in case.frames]
    assert [f["start_code"] for f in frames] == [f.start_code for f in case.frames]
    assert [f.get("time_code") for f in frames] == [
        None if f.time_code is None else list(f.time_code) for f in case.frames]
    gaps = np.diff([f.number for f in case.frames]) - 1
    assert [f["skip"] for f in frames] == [*gaps.tolist(), 0]


def test_start_code_after_a_short_frame_hides_it():
    """Why SHORT_P_FRAME's intra frame 2 has no start code: with one, the decoder's look-ahead
    before frame 1 (at the aligned bit 248 it peeks one byte on, at 256) finds it, takes it
    for frame 1's own, and frame 1 is lost — as in the reference decoder (§1.2, §1.3)."""
    fields = list(SHORT_P_FRAME.fields)
    second_intra = [i for i, f in enumerate(fields) if f == INTRA][1]
    fields[second_intra:second_intra] = [("next_start_code stuffing: 2 bits left", "01"),
                                         PLANE_START]
    # frame 2 now starts at bit 288 instead of 254: the end moves by 34 bits
    fields[-2] = ("next_start_code stuffing: 5 bits left", "01111")
    variant = HandBuilt("variant", fields, [], [], "", {}, [])
    result = decode_fba(variant.data)
    assert list(result.sequence.values[:, 5]) == [160, 150, 170]  # frame 1 is gone
    assert list(result.start_code) == [True, True, False]


def _replace(case: HandBuilt, old: tuple, new: tuple) -> HandBuilt:
    """``case`` with every ``old`` field replaced by ``new`` (same length)."""
    assert len(old[1].replace(" ", "")) == len(new[1].replace(" ", ""))
    fields = [new if f == old else f for f in case.fields]
    assert fields != case.fields
    return HandBuilt(case.name, fields, case.frames, case.mask_types, case.source,
                     case.options, case.cli, case.minmax_sent)


def test_old_start_codes_decode_alike():
    """Decoder only: the old object and plane start codes 0x00000101 / 0x00000103 (§1.1,
    accepted by V-DEC; our encoder writes the current ones)."""
    old = _replace(_replace(MASK_CHANGE, OBJECT_START, (
        "old fba_object_start_code 0x00000101", "00000000 00000000 00000001 00000001")),
        PLANE_START, ("old fba_object_plane_start_code 0x00000103",
                      "00000000 00000000 00000001 00000011"))
    assert old.data != MASK_CHANGE.data
    result = decode_fba(old.data)
    _check_sequence(result.sequence, MASK_CHANGE)
    assert list(result.start_code) == [f.start_code for f in MASK_CHANGE.frames]


@pytest.mark.parametrize("bits, fps", [
    ("1 00011110 0000 1", 30000 / 1001),  # frame_rate 30, frequency_offset 1: ·1000/1001
    ("1 00001100 1000 0", 12.5),  # frame_rate 12, seconds 8/16
])
def test_frame_rate_fields(bits, fps):
    """The frame-rate fields the reference streams never use (they are at 25, 10 and 2 fps):
    1/16 fps and frequency_offset (§2; 1000/1001 in floating point is our choice, V-DEC
    computes 0). FACTS_EXAMPLE with its rate field replaced."""
    case = _replace(FACTS_EXAMPLE, RATE_25, (f"is_frame_rate = 1, rate fields for {fps}", bits))
    result = decode_fba(case.data)
    assert result.frame_rate == pytest.approx(fps, abs=1e-9)
    assert list(result.pts) == pytest.approx([0.0, 1 / fps])
    options = {**FACTS_EXAMPLE.options, "frame_rate": fps}
    assert FbaEncoder(FbaEncoderOptions(**options)).encode(loads_fap(FACTS_EXAMPLE.source)
                                                           ).data == case.data


# -- (b) our encoder writes the same bits ---------------------------------------------------

@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_encoder_writes_the_hand_built_bits(case):
    seq = loads_fap(case.source)
    result = FbaEncoder(FbaEncoderOptions(**case.options)).encode(seq)
    assert result.data == case.data
    _check_sequence(result.reconstruction, case)
    assert result.adjusted == []


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_encode_command_writes_the_hand_built_bits(case, tmp_path):
    source = tmp_path / f"{case.name}.fap"
    source.write_text(case.source)
    out = tmp_path / "out.fba"
    assert main(["encode", str(source), "-o", str(out), *case.cli]) == 0
    assert out.read_bytes() == case.data


def test_p_start_code_stream_is_the_packetised_layout():
    """A start code before every plane is what a container's access units give back when
    joined (docs/formats/fba.md, Packetisation): the packets our encoder makes for
    P_START_CODES's source are slices of the hand-built stream, and decode one by one."""
    config, packets = encode_fba_packets(loads_fap(P_START_CODES.source),
                                         FbaEncoderOptions(quant=1))
    end = bytes.fromhex("000001B1")
    assert config + b"".join(packets) + end == P_START_CODES.data
    decoder = FbaStreamDecoder()
    assert decoder.decode_packet(config) is None
    values = [decoder.decode_packet(p).values[5:7].tolist() for p in packets]
    assert values == [[f.faps[6], f.faps[7]] for f in P_START_CODES.frames]


@pytest.mark.parametrize("args, message", [
    (["--mask-type", "3"], "explicit_mask_type must be 1 or 2"),
    (["--mask-type", "1,2"], "one type per group"),
    (["--mask-type", "x"], "not mask types"),
    (["--time-code-start", "1:2:3:4"], "not a time"),
    (["--time-code-start", "40:00:00"], "time_code_start"),
    (["--p-start-codes", "--mode", "raw"], "--p-start-codes needs --mode arith"),
])
def test_encode_command_refuses_bad_feature_options(args, message, tmp_path, capsys):
    source = tmp_path / "src.fap"
    source.write_text(SKIP_FRAMES.source)
    try:
        code = main(["encode", str(source), "-o", str(tmp_path / "o.fba"), *args])
    except SystemExit as exc:  # argparse refuses the value itself
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_dct_mode_takes_the_same_feature_options(tmp_path):
    """The options above are FbaEncoderOptions fields, which the DCT mode inherits: it
    honours them too (the hand-built bits are for the predictive mode only)."""
    source = tmp_path / "src.fap"
    source.write_text(MASK_CHANGE.source)
    out = tmp_path / "out.fba"
    assert main(["encode", str(source), "-o", str(out), "--mode", "dct", "--p-start-codes",
                 "--time-codes", "--time-code-start", "1:00:00", "--mask-type", "2"]) == 0
    result = decode_fba(out.read_bytes())
    assert {h.coding_type for h in result.intra_headers} == {1}
    # every plane has its start code (a DCT segment's plane also stands for the frames
    # its data fills, which have no plane, hence no bits, of their own)
    planes = result.bits > 0
    assert result.start_code[planes].all() and not result.start_code[~planes].any()
    assert result.time_codes[0] == (1, 0, 1, 0)
    assert [h.mask_types for h in result.intra_headers] == [(0, 2, 0, 0, 0, 0, 2, 0, 0, 0)] * 2


def test_minmax_needed_round_trips_a_longer_sequence():
    """``minmax="needed"`` over several intra periods: what it sends table by table is what
    the decoder uses (the decode equals the encoder's reconstruction)."""
    from mpeg4fa.fap.sequence import FapSequence

    seq = FapSequence.empty(150)
    seq.mask[:, [2, 47]] = True  # open_jaw, head_pitch
    t = np.arange(150) / 25
    seq.values[:, 2] = np.rint(4400 + 300 * np.sin(2 * np.pi * t))  # beyond the I max only
    seq.values[:, 47] = np.rint(30000 * np.sin(3 * t))  # within every default range
    result = FbaEncoder(FbaEncoderOptions(quant=1, minmax="needed", intra_period=30)).encode(seq)
    decoded = decode_fba(result.data)
    assert decoded.sequence.equals(result.reconstruction)
    sent = decoded.minmax_sent
    assert len(sent) == 5 and sent[0] == (True, False, False, False)
    # later periods send the I max table again only where the last one no longer holds
    assert {s[1:] for s in sent} == {(False, False, False)}
