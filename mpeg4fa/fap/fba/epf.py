"""Encoder parameter files (``.epf``) and the encoder they drive, which reproduces the
reference encoder's (VisageSDK ``CFBAEncoder``, EPF path) streams bit for bit.

Facts: ``mpeg4-fba-facts.md`` §10.2 (tags), §4.7 (the reference encoder's range rules:
FIX/FIN/FPX/FPN are converted with the ``fap_quant`` in force when the tag is read;
``FQU`` sets the blend/intensity ranges to ``63/q``; a frame finished while FAP 4's P
min/max codes are both 0 takes the encoder defaults ±1000 → code 17 for every FAP and the
``(63 + q/2)/q`` blend ranges), §10.1 (how FAP-file records are matched to ``FFR``).
``shared/data/fba/visage-ref/README.md`` lists the reference behaviour this follows.

Where the reference encoder would exit, abort or write garbage we raise: :class:`EpfError`
for a malformed file or body (BAP) tags, :class:`~mpeg4fa.errors.FapRangeError` naming frame
and FAP for a value outside the ranges the EPF fixes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mpeg4fa._bytes import read_text
from mpeg4fa.errors import EpfError, FapRangeError
from mpeg4fa.fap.fba.encoder import FbaWriter
from mpeg4fa.fap.fba.syntax import (
    MAX_RANGE_CODE,
    PREDICTIVE_CODING,
    RANGE_DELTA,
    FaceFrame,
    IntraHeader,
    PlaneHeader,
    Ranges,
    cdiv,
)
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import GROUP_BOUNDS, NUM_FAPS, NUM_GROUPS

__all__ = ["BODY_TAGS", "ENCODER_DEFAULT", "FACE_TAGS", "FIXED_TAGS", "EpfEntry", "EpfFile",
           "encode_with_epf", "parse_epf", "read_epf"]

#: The face tags of fixed argument count, and their counts.
FIXED_TAGS: dict[str, int] = {"FBM": 1, "FFR": 1, "ISI": 1, "FRR": 3, "TC": 4, "SKN": 1,
                              "FQU": 1, "FIX": 66, "FIN": 66, "FPX": 66, "FPN": 66}
#: Every face tag: the fixed ones and FMT (mask types, then mask bits for types 1 and 2).
FACE_TAGS = (*FIXED_TAGS, "FMT")
BODY_TAGS = ("BFR", "BRR", "BTC", "BSK", "BMT", "BQU", "BIX", "BIN", "BPX", "BPN")
#: The reference encoder's untransmitted default range (±1000 → code 17).
ENCODER_DEFAULT = 1000


@dataclass(frozen=True)
class EpfEntry:
    """One tag with its integer arguments and the 1-based line it starts on."""

    tag: str
    args: tuple[int, ...]
    line: int


@dataclass
class EpfFile:
    entries: list[EpfEntry] = field(default_factory=list)
    path: str = "<epf>"

    @property
    def frame_count(self) -> int:
        return sum(e.tag == "FBM" for e in self.entries)


def parse_epf(text: str, path: str = "<epf>") -> EpfFile:
    """Parse EPF text: ``#`` comment lines, then tags each followed by integers."""
    tokens: list[tuple[str, int]] = []
    for lineno, text_line in enumerate(text.splitlines(), 1):
        stripped = text_line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        tokens.extend((tok, lineno) for tok in stripped.split())
    epf = EpfFile(path=path)
    k = 0

    def ints(count: int, tag: str, line: int) -> tuple[int, ...]:
        nonlocal k
        out = []
        for _ in range(count):
            if k >= len(tokens):
                raise EpfError(f"{tag}: expected {count} integers, file ends", path=path,
                               line=line)
            tok, tl = tokens[k]
            try:
                out.append(int(tok))
            except ValueError:
                raise EpfError(f"{tag}: expected an integer, got {tok!r}", path=path,
                               line=tl) from None
            k += 1
        return tuple(out)

    while k < len(tokens):
        tag, line = tokens[k]
        k += 1
        if tag in BODY_TAGS:
            raise EpfError(f"body tag {tag}: BAP coding is not supported (face only)",
                           path=path, line=line)
        if tag not in FACE_TAGS:
            raise EpfError(f"unknown tag {tag!r}", path=path, line=line)
        if tag == "FMT":
            args: list[int] = []
            for g in range(NUM_GROUPS):
                (t,) = ints(1, tag, line)
                if not 0 <= t <= 3:
                    raise EpfError(f"FMT: mask type {t} of group {g + 1} outside 0..3",
                                   path=path, line=line)
                args.append(t)
                if t in (1, 2):
                    bits = ints(GROUP_BOUNDS[g + 1] - GROUP_BOUNDS[g], tag, line)
                    if any(b not in (0, 1) for b in bits):
                        raise EpfError(f"FMT: mask bits of group {g + 1} must be 0 or 1",
                                       path=path, line=line)
                    args.extend(bits)
            epf.entries.append(EpfEntry(tag, tuple(args), line))
        else:
            epf.entries.append(EpfEntry(tag, ints(FIXED_TAGS[tag], tag, line), line))
    _check_ranges(epf)
    return epf


_LIMITS = {"FBM": [(0, 3)], "ISI": [(0, 1)], "FRR": [(0, 255), (0, 15), (0, 1)],
           "TC": [(0, 31), (0, 63), (0, 1), (0, 63)], "SKN": [(0, 1 << 20)], "FQU": [(0, 31)],
           "FFR": [(0, 1 << 31)]}


def _check_ranges(epf: EpfFile) -> None:
    for e in epf.entries:
        for value, (lo, hi) in zip(e.args, _LIMITS.get(e.tag, ()), strict=False):
            if not lo <= value <= hi:
                raise EpfError(f"{e.tag}: value {value} outside {lo}..{hi}", path=epf.path,
                               line=e.line)
        if e.tag == "FBM" and e.args[0] != 1:
            raise EpfError(f"FBM {e.args[0]}: only face data (paramset 1) is supported",
                           path=epf.path, line=e.line)
        if e.tag in ("FIX", "FPX") and any(v > MAX_RANGE_CODE * RANGE_DELTA for v in e.args):
            raise EpfError(f"{e.tag}: a maximum above {MAX_RANGE_CODE * RANGE_DELTA} does not "
                           "fit the 5-bit range code", path=epf.path, line=e.line)
        if e.tag in ("FIN", "FPN") and any(v < -MAX_RANGE_CODE * RANGE_DELTA for v in e.args):
            raise EpfError(f"{e.tag}: a minimum below {-MAX_RANGE_CODE * RANGE_DELTA} does not "
                           "fit the 5-bit range code", path=epf.path, line=e.line)


def read_epf(path: str | Path) -> EpfFile:
    return parse_epf(read_text(path, EpfError, "latin-1"), str(path))


class _EpfEncoderState:
    """The reference encoder's state (``fop``) that EPF tags modify."""

    def __init__(self) -> None:
        self.quant = 1
        self.is_intra = True
        self.marker_bit = 1
        self.time_code: tuple[int, int, int] | None = None  # hours, minutes, seconds
        self.frame_rate = (0, 0, 0)  # FRR: the plane header's three rate fields
        self.skip = 0
        self.frame_num = 0
        self.mask_types = [0] * NUM_GROUPS
        self.mask = np.zeros(NUM_FAPS, dtype=bool)
        self.ranges = Ranges()
        # encoder's own ranges start at 0 (V-ENC initialize); ve ranges per set_ve_ranges
        self.codes = np.zeros((4, NUM_FAPS), dtype=np.int64)  # i_max, i_min, p_max, p_min
        self.init_face = 0
        self.reset_frame()

    def reset_frame(self) -> None:
        self.send_rate = False
        self.send_skip = False
        self.minmax_flags = [False] * 4

    def set_range(self, table: int, values: tuple[int, ...]) -> None:
        """FIX/FIN/FPX/FPN: code = ceil(|v|/60) with C rules, range = ±code·60 / quant."""
        names = ("i_max", "i_min", "p_max", "p_min")
        for i, v in enumerate(values, start=2):
            if table in (0, 2):
                code = cdiv(v + RANGE_DELTA - 1, RANGE_DELTA)
                rng = code * RANGE_DELTA
            else:
                code = -cdiv(v - RANGE_DELTA + 1, RANGE_DELTA)
                rng = -code * RANGE_DELTA
            self.codes[table, i] = code
            getattr(self.ranges, names[table])[i] = cdiv(rng, self.quant) if self.quant else rng
        self.minmax_flags[table] = True

    def defaults_if_unset(self) -> None:
        """``finish_frame``'s branch taken while FAP 4's P codes are 0/0."""
        if self.codes[2, 3] or self.codes[3, 3]:
            return
        q = self.quant
        if q:
            m = (63 + q // 2) // q
            for k in (2, 4, 6):
                self.ranges.ve_i_max[k] = m
                self.ranges.ve_p_max[k] = m
                self.ranges.ve_p_min[k] = -m
        code = cdiv(ENCODER_DEFAULT + RANGE_DELTA - 1, RANGE_DELTA)
        rng = code * RANGE_DELTA
        self.codes[:, 2:] = code
        for name, sign in (("i_max", 1), ("i_min", -1), ("p_max", 1), ("p_min", -1)):
            getattr(self.ranges, name)[2:] = cdiv(sign * rng, q) if q else sign * rng


def encode_with_epf(epf: EpfFile, seq: FapSequence) -> bytes:
    """Encode ``seq`` (the FAP file the EPF refers to) exactly as the EPF prescribes."""
    if seq.is_decimal:
        raise EpfError("the EPF path codes integer FAP files only (the reference encoder "
                       "reads values with %d)", path=epf.path)
    st = _EpfEncoderState()
    writer = FbaWriter()
    records = _RecordReader(seq, epf.path)
    frame = -1
    for e in epf.entries:
        a = e.args
        if e.tag == "FBM":
            if frame >= 0:
                _finish(st, writer, records, frame, e.line)
            st.reset_frame()
            frame += 1
        elif frame < 0:
            raise EpfError(f"{e.tag} before the first FBM", path=epf.path, line=e.line)
        elif e.tag == "FFR":
            st.frame_num = a[0]
        elif e.tag == "ISI":
            st.is_intra = bool(a[0])
        elif e.tag == "FRR":
            st.send_rate, st.frame_rate = True, (a[0], a[1], a[2])
        elif e.tag == "TC":
            st.time_code, st.marker_bit = (a[0], a[1], a[3]), a[2]
        elif e.tag == "SKN":
            st.send_skip, st.skip = True, a[0]
        elif e.tag == "FMT":
            _apply_fmt(st, a)
        elif e.tag == "FQU":
            st.quant = a[0]
            if st.quant:
                m = 63 // st.quant
                for k in (2, 4, 6):
                    st.ranges.ve_i_max[k] = m
                    st.ranges.ve_p_max[k] = m
                    st.ranges.ve_p_min[k] = -m
        else:
            st.set_range(("FIX", "FIN", "FPX", "FPN").index(e.tag), a)
    if frame >= 0:
        _finish(st, writer, records, frame, None)
    return writer.finish()


def _apply_fmt(st: _EpfEncoderState, args: tuple[int, ...]) -> None:
    k = 0
    for g in range(NUM_GROUPS):
        t = args[k]
        k += 1
        st.mask_types[g] = t
        lo, hi = GROUP_BOUNDS[g], GROUP_BOUNDS[g + 1]
        if t in (1, 2):
            st.mask[lo:hi] = np.array(args[k:k + hi - lo], dtype=bool)
            k += hi - lo
        else:
            st.mask[lo:hi] = t == 3


class _RecordReader:
    """Reads FAP-file records the way the reference encoder does: at least one record per
    frame, until the record's frame number reaches the EPF's FFR."""

    def __init__(self, seq: FapSequence, path: str) -> None:
        self.seq, self.path, self.next = seq, path, 0
        self.init_face = 0

    def read(self, frame_num: int, line: int | None) -> FaceFrame:
        seq = self.seq
        while True:
            if self.next >= len(seq):
                raise EpfError(f"FAP file ends before frame {frame_num} requested by FFR",
                               path=self.path, line=line)
            k = self.next
            self.next += 1
            if seq.frame_numbers[k] >= frame_num:
                break
        mask = seq.mask[k]
        values = np.where(mask, seq.values[k], 0).astype(np.int64)
        viseme = seq.viseme[k].astype(np.int64) if mask[0] else np.zeros(4, dtype=np.int64)
        if mask[1]:
            expression = seq.expression[k].astype(np.int64)
            self.init_face = int(expression[4])
        else:
            # the reference clears every field but init_face, which keeps its last value
            expression = np.array([0, 0, 0, 0, self.init_face, 0], dtype=np.int64)
        return FaceFrame(values, viseme, expression)


def _finish(st: _EpfEncoderState, writer: FbaWriter, records: _RecordReader, frame: int,
            line: int | None) -> None:
    st.defaults_if_unset()
    tc = None if st.time_code is None else (st.time_code[0], st.time_code[1], st.marker_bit,
                                            st.time_code[2])
    header = PlaneHeader(st.is_intra, 1, st.frame_rate if st.send_rate else None, tc,
                         st.skip if st.send_skip else None)
    target = records.read(st.frame_num, line)
    try:
        if st.is_intra:
            intra = IntraHeader(st.quant, tuple(st.mask_types), st.mask.copy(), 0,
                                PREDICTIVE_CODING)
            writer.intra(header, intra, target, frame, ranges=st.ranges.copy(),
                         flags=tuple(st.minmax_flags), codes=st.codes.copy())
        else:
            if writer.coder is None:
                raise EpfError("P frame (ISI 0) before the first intra frame",
                               path=records.path, line=line)
            if not np.array_equal(writer.coder.state.mask, st.mask):
                raise EpfError("FMT changed the mask in a P frame (ISI 0); the mask is sent "
                               "only in intra frames", path=records.path, line=line)
            writer.coder.state.quant = st.quant
            writer.predictive(header, target, frame)
    except FapRangeError as exc:
        raise FapRangeError(f"{exc}; the EPF's ranges (FIX/FIN/FPX/FPN) or FQU do not hold "
                            "this value", frame=frame) from None
