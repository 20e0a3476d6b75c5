"""FapSequence → FBA face bitstream (predictive coding), as a whole ``.fba`` stream or as
one packet per frame.

:class:`FbaWriter` lays out the stream (object start code, planes, stuffing, end code) and
drives the face coder; :class:`FbaEncoder` decides, from :class:`FbaEncoderOptions` and the
data, where intra frames go, which ``fap_quant`` and which min/max ranges each intra period
uses, so that every valid sequence encodes (no value is ever out of range: a change too
large for the widest P range starts an intra frame there; a value too large for the I range
at the requested ``fap_quant`` raises ``fap_quant`` for that intra period). The EPF-driven
encoder that reproduces the reference encoder is :mod:`mpeg4fa.fap.fba.epf`.

Facts: ``mpeg4-fba-facts.md`` §1–§4, §12 (send min/max on every intra frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpeg4fa.errors import FapRangeError, ParameterError
from mpeg4fa.fap.bitio import BitWriter
from mpeg4fa.fap.fba.arithmetic import LOOKAHEAD_BITS, SWITCH, ZERO_RUN_LIMIT
from mpeg4fa.fap.fba.predictive import VE_QUANTISED, dequantize, quantize
from mpeg4fa.fap.fba.syntax import (
    DEFAULT_FRAME_RATE,
    FBA_OBJECT_END_CODE,
    FBA_OBJECT_PLANE_START_CODE,
    FBA_OBJECT_START_CODE,
    MAX_RANGE_CODE,
    PREDICTIVE_CODING,
    RANGE_DELTA,
    VE_SCALED,
    FaceEncoder,
    FaceFrame,
    IntraHeader,
    PlaneHeader,
    Ranges,
    face_coder,
    frame_rate_value,
    mask_types_for,
    ve_scaled_max,
    write_intra_header,
    write_plane_header,
)
from mpeg4fa.fap.sequence import ClampReport, FapSequence
from mpeg4fa.fap.tables import NUM_FAPS, NUM_GROUPS, QP

__all__ = ["MINMAX_MODES", "QP64", "FbaEncodeResult", "FbaEncoder", "FbaEncoderOptions",
           "FbaWriter", "check_frame_rate", "coded_symbols", "encode_fba", "encode_fba_packets",
           "frame_rate_fields", "time_code_fields"]

QP64 = QP.astype(np.int64)
MINMAX_MODES = ("always", "auto", "needed")


@dataclass
class FbaEncoderOptions:
    """How :class:`FbaEncoder` codes a sequence.

    * ``quant`` — ``fap_quant`` 0..31 (0 = no quantisation; step = QP · fap_quant);
    * ``intra_period`` — an intra frame every N frames (0: only the first); intra frames
      are also sent whenever the mask changes, and where a change overflows the P range;
    * ``minmax`` — ``"always"``: send all four min/max tables in every intra frame (what
      §12 recommends; the ranges are the tightest that hold the intra period's data);
      ``"auto"``: rely on the decoder's current ranges and send the tables only when they
      do not hold the data; ``"needed"``: the same, table by table (the four flags are
      independent, §3.2);
    * ``frame_rate`` — fps written in the intra frames (None: the sequence's rate);
    * ``repeat_frame_rate`` — write it in every intra frame; False: in every one when it is
      not the decoder's default of 30 fps, in none when it is (a decoder that never read a
      rate assumes 30 fps, §2 ``DEF_FRAME_RATE``, whether it starts at the first intra frame
      or at a later one; our choice);
    * ``time_codes`` — write a time code (h:m:s of the frame's time) in intra frames;
    * ``time_code_start`` — the clock time (seconds) of the first frame, which the time
      codes count from;
    * ``start_codes`` — plane start code (after ``next_start_code`` stuffing) before every
      intra frame, the resynchronisation points;
    * ``p_start_codes`` — a plane start code before every P frame as well (one access unit
      per plane, as in a packetised stream);
    * ``skip_frames`` — code gaps in the sequence's frame numbers as ``skip_frames``;
    * ``explicit_mask_type`` — 1 or 2 for groups that are partly coded (§3.3): one value
      for all groups, or a tuple of 10, one per group;
    * ``clamp`` — move values no FBA stream can carry into the codable range
      (:meth:`FapSequence.clamped`) instead of refusing them; ``FbaEncodeResult.clamped``
      lists every value moved.
    """

    quant: int = 2
    intra_period: int = 25
    minmax: str = "always"
    frame_rate: float | None = None
    repeat_frame_rate: bool = True
    time_codes: bool = False
    time_code_start: float = 0.0
    start_codes: bool = True
    p_start_codes: bool = False
    skip_frames: bool = True
    explicit_mask_type: int | tuple[int, ...] = 1
    clamp: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.quant <= 31:
            raise ParameterError(f"fap_quant {self.quant} outside 0..31")
        if self.intra_period < 0:
            raise ParameterError("intra_period must be >= 0")
        if self.minmax not in MINMAX_MODES:
            raise ParameterError(f"minmax must be one of {MINMAX_MODES}")
        types = self.explicit_mask_type
        if isinstance(types, int):
            types = (types,)
        elif len(types) != NUM_GROUPS:
            raise ParameterError(f"explicit_mask_type needs one type per group ({NUM_GROUPS})")
        if any(t not in (1, 2) for t in types):
            raise ParameterError("explicit_mask_type must be 1 or 2")
        if not 0 <= self.time_code_start < 32 * 3600:
            raise ParameterError("time_code_start must be 0 s up to 32 h (5-bit hours)")


def check_frame_rate(rate: float, what: str = "frame rate") -> float:
    """``rate`` (fps) if the FBA header can code it: an 8-bit whole part (§2), so
    0 < rate < 256; ``what`` names it in the error (e.g. the option ``--fps``)."""
    if not 0 < rate < 256:
        raise FapRangeError(f"{what} {rate:g} outside what the FBA header codes (0 < fps < 256)")
    return rate


def frame_rate_fields(rate: float) -> tuple[int, int, int]:
    """(frame_rate, seconds, frequency_offset) coding ``rate`` fps exactly if possible,
    else the nearest 1/16 fps (§2)."""
    check_frame_rate(rate)
    for offset, value in ((0, rate), (1, rate * 1001.0 / 1000.0)):
        whole = int(value)
        sixteenths = round((value - whole) * 16)
        if sixteenths == 16:
            whole, sixteenths = whole + 1, 0
        coded = (whole + sixteenths / 16) * (1000.0 / 1001.0 if offset else 1.0)
        if abs(coded - rate) < 1e-6 and whole <= 255:
            return whole, sixteenths, offset
    whole = int(rate)
    return whole, min(15, round((rate - whole) * 16)), 0


def time_code_fields(seconds: float) -> tuple[int, int, int, int]:
    """(hours, minutes, marker_bit, seconds) of the time code for a clock time (§2); hours
    are 5 bits (at most 31)."""
    secs = int(seconds)
    return min(secs // 3600, 31), (secs // 60) % 60, 1, secs % 60


def _target(seq_values: np.ndarray, viseme: np.ndarray, expression: np.ndarray,
            i: int) -> FaceFrame:
    return FaceFrame(seq_values[i], viseme[i].astype(np.int64), expression[i].astype(np.int64))


class FbaWriter:
    """Writes one FBA face stream frame by frame.

    With ``packetised`` every plane starts with a plane start code and ends with
    ``next_start_code`` stuffing, so that each frame's bytes form one access unit
    (:attr:`packets`); the stream stays a valid V-DEC stream (docs/formats/fba.md).
    """

    def __init__(self, packetised: bool = False) -> None:
        self.w = BitWriter()
        self.w.write(32, FBA_OBJECT_START_CODE)
        self.packetised = packetised
        self.coder: FaceEncoder | None = None
        self.coding_type: int | None = None
        self.spans: list[tuple[int, int]] = []  # (start bit, end bit) per frame
        self._packet_spans: list[tuple[int, int]] = []

    def mark(self) -> tuple[int, int, int, int]:
        """A point :meth:`rewind` can return to (the next frame must be intra)."""
        segments = len(getattr(self.coder, "segments", ()))
        return self.w.pos, len(self.spans), len(self._packet_spans), segments

    def rewind(self, mark: tuple[int, int, int, int]) -> None:
        pos, spans, packets, segments = mark
        self.w.pos = pos
        del self.spans[spans:]
        del self._packet_spans[packets:]
        log = getattr(self.coder, "segments", None)
        if log is not None:
            del log[segments:]

    def find_hazard(self, mark: tuple[int, int, int, int], next_intra: bool,
                    start_code: bool) -> tuple[int, int] | None:
        """The first (frame, segment) written since ``mark`` whose end trips the decoder's
        look-ahead: it reads 14 bits past a segment through the 22-zero filter (§3.6), so
        a segment ending in z ≥ 9 zeros followed by 22 − z more zeros desynchronises it.
        ``next_intra``/``start_code`` say what will follow the last frame."""
        bits = self.w.bits
        follow = BitWriter(64)
        follow.pos = self.w.pos & 7  # same bit phase, for the stuffing length
        if next_intra and not (start_code or self.packetised):
            follow.write_flag(1)
        else:
            follow.next_start_code()
            follow.write(32, FBA_OBJECT_PLANE_START_CODE if next_intra else FBA_OBJECT_END_CODE)
        tail = follow.bits[self.w.pos & 7:follow.pos]
        for frame, seg, start, end in getattr(self.coder, "segments", ())[mark[3]:]:
            z = 0
            while z < end - start and bits[end - 1 - z] == 0:
                z += 1
            if z < ZERO_RUN_LIMIT - LOOKAHEAD_BITS + 1:
                continue
            window = bits[end:min(end + LOOKAHEAD_BITS, self.w.pos)]
            if window.shape[0] < LOOKAHEAD_BITS:
                window = np.concatenate([window, tail])[:LOOKAHEAD_BITS]
            run = z
            for b in window:
                if run == ZERO_RUN_LIMIT:
                    return frame, seg
                run = 0 if b else run + 1
        return None

    def _begin(self, header: PlaneHeader) -> int:
        start = self.w.pos
        if self.packetised:
            self.w.next_start_code()
            header = PlaneHeader(header.is_intra, header.paramset, header.frame_rate,
                                 header.time_code, header.skip, start_code=False)
            self._packet_spans.append((self.w.pos, -1))
            self.w.write(32, FBA_OBJECT_PLANE_START_CODE)
        write_plane_header(self.w, header)
        return start

    def _end(self, start: int) -> None:
        self.spans.append((start, self.w.pos))
        if self.packetised:
            begin, _ = self._packet_spans[-1]
            end = self.w.pos + self.w.free_in_byte
            self._packet_spans[-1] = (begin, end)

    def intra(self, header: PlaneHeader, intra: IntraHeader, target: FaceFrame, frame: int,
              **coder_args: Any) -> FaceFrame:
        """Write an intra frame; ``coder_args`` go to the coder's ``encode_intra`` (the
        predictive coder's ranges, min/max flags and tables, the DCT coder's segments)."""
        if self.coder is None or intra.coding_type != self.coding_type:
            self.coder = face_coder(intra.coding_type).encoder()
            self.coding_type = intra.coding_type
        start = self._begin(header)
        write_intra_header(self.w, intra)
        recon = self.coder.encode_intra(self.w, intra, target, frame, **coder_args)
        self._end(start)
        return recon

    def predictive(self, header: PlaneHeader, target: FaceFrame, frame: int) -> FaceFrame:
        if self.coder is None:
            raise ParameterError(f"P frame {frame} before the first intra frame")
        start = self._begin(header)
        recon = self.coder.encode_predictive(self.w, target, frame)
        self._end(start)
        return recon

    def finish(self) -> bytes:
        """Stuffing and the end code; the whole stream's bytes."""
        self.w.next_start_code()
        self.w.write(32, FBA_OBJECT_END_CODE)
        return self.w.to_bytes()

    def packets(self, data: bytes) -> list[bytes]:
        """Each frame's access unit, sliced out of the finished stream ``data``."""
        return [data[b // 8:e // 8] for b, e in self._packet_spans]


@dataclass
class FbaEncodeResult:
    """What :meth:`FbaEncoder.encode` produced: bytes, the decoder's reconstruction, and
    per-frame facts."""

    data: bytes
    reconstruction: FapSequence
    intra_frames: list[int]
    quants: list[int]
    frame_bits: np.ndarray
    packets: list[bytes] = field(default_factory=list)
    #: (frame, segment) whose last quantised level was moved one step to dodge the
    #: decoder's look-ahead hazard (segment 0 = FAP 1, 1 = FAP 2, 2 = low-level FAPs)
    adjusted: list[tuple[int, int]] = field(default_factory=list)
    #: values moved into the codable range (``FbaEncoderOptions.clamp``)
    clamped: ClampReport = field(default_factory=ClampReport)


def _levels_fit(levels: np.ndarray, quant: int) -> np.ndarray:
    """Which quantised levels a 5-bit range code can hold at ``quant`` (range = 31·60/q)."""
    limit = MAX_RANGE_CODE * RANGE_DELTA // (quant or 1)
    return np.abs(levels) <= limit


def coded_symbols(mask: np.ndarray) -> int:
    """Arithmetic-coded symbols of a stream whose frames have the FAP ``mask`` rows (one per
    masked FAP 3..68, three for FAP 1, four for FAP 2: §3.5): the size of an encoding job."""
    mask = np.asarray(mask, dtype=bool)
    return int(mask[:, 2:].sum() + 3 * mask[:, 0].sum() + 4 * mask[:, 1].sum())


def _codes_for(levels_max: np.ndarray, quant: int) -> np.ndarray:
    """Smallest codes whose range (code·60/q, truncated) covers ``levels_max`` ≥ 0."""
    return -(-(levels_max * (quant or 1)) // RANGE_DELTA)


class FbaEncoder:
    """Our encoder: plans intra periods, quantisers and ranges, then writes the stream."""

    def __init__(self, options: FbaEncoderOptions | None = None) -> None:
        self.options = options or FbaEncoderOptions()

    def encode(self, seq: FapSequence, packetised: bool = False) -> FbaEncodeResult:
        opt = self.options
        clamped = ClampReport()
        if opt.clamp:
            seq, clamped = seq.clamped()
        seq.validate()
        SWITCH.expect(coded_symbols(seq.mask))
        n = len(seq)
        values = np.rint(seq.values).astype(np.int64) if seq.is_decimal else \
            seq.values.astype(np.int64)
        self._values = np.where(seq.mask, values, 0)
        self._seq = seq
        rate = opt.frame_rate or seq.frame_rate
        self._rate_fields = frame_rate_fields(rate)
        fn = seq.frame_numbers
        self._skips = np.zeros(n, dtype=np.int64)
        if opt.skip_frames and n > 1:
            self._skips[:-1] = np.diff(fn) - 1
        writer = FbaWriter(packetised)
        self._start_code = self._start_code_at(0)  # plane start code before the next intra
        self._adjusted: list[tuple[int, int]] = []
        decoder_ranges = Ranges()  # the decoder's view, to mirror its default rules
        recon = FapSequence.empty(n, rate, name=seq.name)
        recon.mask[:] = seq.mask
        recon.frame_numbers[:] = fn - (fn[0] if n else 0)
        intra_frames: list[int] = []
        quants: list[int] = []
        i = 0
        while i < n:
            end = self._period_end(seq, i)
            quant = self._period_quant(i)
            end, codes = self._plan(self._values, seq, i, end, quant)
            mask = seq.mask[i]
            ranges = decoder_ranges.copy()
            ranges.install_defaults_if_unset(quant)
            flags, codes = self._minmax(ranges, codes, i, end, quant)
            ranges.apply_codes(np.where(np.array(flags)[:, None] & mask[None, :], codes, -1),
                               quant)
            ranges.set_ve_scaled(quant)
            tc = time_code_fields(opt.time_code_start + (fn[i] - fn[0]) / rate) \
                if opt.time_codes else None
            faces = self._write_period(writer, i, end, quant, ranges, flags, codes, tc)
            while faces is None:
                # the last frame must become an intra frame of its own (see _write_period;
                # the shortened period no longer ends the stream, so this runs once)
                end -= 1
                faces = self._write_period(writer, i, end, quant, ranges, flags, codes, tc)
            for k, face in enumerate(faces, start=i):
                self._store(recon, k, face)
            decoder_ranges = ranges
            intra_frames.append(i)
            quants.append(quant)
            i = end
        data = writer.finish()
        bits = np.array([e - b for b, e in writer.spans], dtype=np.int64)
        return FbaEncodeResult(data, recon, intra_frames, quants, bits,
                               writer.packets(data) if packetised else [], self._adjusted,
                               clamped)

    #: Re-encodings of one intra period allowed to dodge look-ahead hazards.
    MAX_ATTEMPTS = 64

    def _write_period(self, writer: FbaWriter, start: int, end: int, quant: int,
                      ranges: Ranges, flags: tuple[bool, ...], codes: np.ndarray,
                      tc: tuple[int, int, int, int] | None) -> list[FaceFrame] | None:
        """Write frames ``start..end-1`` (one intra period); re-encode it with one-step
        level changes until no segment trips the decoder's look-ahead (docs/formats/fba.md).

        Returns None (nothing written) when the period is the last one and its last frame
        ends in the byte it starts in: the decoder's end-code look-ahead from that frame's
        start would find the end code and drop the frame (§1.2); the caller then codes that
        frame as an intra period of its own.
        """
        opt, seq, n = self.options, self._seq, len(self._seq)
        skips = self._skips
        mask = seq.mask[start]
        intra = IntraHeader(quant, mask_types_for(mask, opt.explicit_mask_type), mask.copy(), 0,
                            PREDICTIVE_CODING)
        tweaks: dict[tuple[int, int], tuple[int, int]] = {}
        tried: dict[tuple[int, int], int] = {}
        mark = writer.mark()
        hazard: tuple[int, int] | None = None
        for _ in range(self.MAX_ATTEMPTS):
            try:
                header = PlaneHeader(True, 1, self._intra_rate(start), tc,
                                     int(skips[start]) if skips[start] else None,
                                     start_code=self._start_code and not writer.packetised)
                # our encoder keeps reconstructions within the valid ranges (the EPF path
                # does not) and hands the coder the level changes that dodge the hazard
                faces = [writer.intra(header, intra, self._frame(start), start,
                                      ranges=ranges.copy(), flags=flags, codes=codes,
                                      tweaks=tweaks, limit_reconstruction=True)]
                for k in range(start + 1, end):
                    # a P frame with a start code of its own is never short (below)
                    header = PlaneHeader(False, 1, skip=int(skips[k]) if skips[k] else None,
                                         start_code=opt.p_start_codes and not writer.packetised)
                    faces.append(writer.predictive(header, self._frame(k), k))
            except FapRangeError:
                if hazard is None:
                    raise
                # the level change tried for ``hazard`` left its range: try the next one
            else:
                first, last = writer.spans[-1]
                # A start code right after a frame that ends in its first byte would be seen
                # by the decoder's look-ahead from that frame's start, which then skips it.
                # (A frame with a start code of its own starts before that code: never short.)
                short = first >> 3 == last >> 3 and not writer.packetised
                if short and end == n:
                    writer.rewind(mark)
                    return None
                next_code = end < n and self._start_code_at(end) and not short
                found = writer.find_hazard(mark, next_intra=end < n, start_code=next_code)
                if found is None:
                    self._adjusted.extend(sorted(tweaks))
                    self._start_code = next_code
                    return faces
                hazard = found
            writer.rewind(mark)
            tweaks[hazard] = self._next_tweak(hazard, tried)
        raise FapRangeError("could not avoid the decoder look-ahead hazard", frame=start)

    def _start_code_at(self, start: int) -> bool:
        """Does the intra frame at ``start`` get a plane start code (a resynchronisation
        point)? Every one with ``start_codes``."""
        return self.options.start_codes

    def _intra_rate(self, start: int) -> tuple[int, int, int] | None:
        """The frame-rate fields of the intra frame at ``start`` (None: not sent)."""
        if (self.options.repeat_frame_rate
                or frame_rate_value(self._rate_fields) != DEFAULT_FRAME_RATE):
            return self._rate_fields
        return None

    def _frame(self, i: int) -> FaceFrame:
        return _target(self._values, self._seq.viseme, self._seq.expression, i)

    def _next_tweak(self, hazard: tuple[int, int], tried: dict[tuple[int, int], int]
                    ) -> tuple[int, int]:
        """The next (symbol index, ±1) to try for segment ``hazard`` = (frame, segment):
        the quantised fields only (blend/intensities for FAP 1/2), last symbol first."""
        frame, seg = hazard
        if seg == 0:
            candidates = [2]
        elif seg == 1:
            candidates = [3, 1]
        else:
            count = int(self._seq.mask[frame, 2:].sum()) if self._seq.mask[frame, 2:].any() else 0
            candidates = list(range(count - 1, max(count - 8, 0) - 1, -1))
        options = [(idx, d) for idx in candidates for d in (-1, 1)]
        k = tried.get(hazard, 0)
        if k >= len(options):
            raise FapRangeError("no level change avoids the decoder look-ahead hazard",
                                frame=frame)
        tried[hazard] = k + 1
        return options[k]

    @staticmethod
    def _store(recon: FapSequence, i: int, face: FaceFrame) -> None:
        recon.values[i] = np.where(recon.mask[i], face.values, 0)
        recon.viseme[i] = face.viseme if recon.mask[i, 0] else 0
        recon.expression[i] = face.expression if recon.mask[i, 1] else 0

    def _period_end(self, seq: FapSequence, start: int) -> int:
        """First frame after ``start`` that must be intra (period or mask change)."""
        n = len(seq)
        stop = n if not self.options.intra_period else min(n, start + self.options.intra_period)
        changed = np.flatnonzero(np.any(seq.mask[start + 1:stop] != seq.mask[start], axis=1))
        return start + 1 + int(changed[0]) if changed.size else stop

    def _period_quant(self, start: int) -> int:
        """fap_quant of the intra period that starts at frame ``start``."""
        return self._intra_quant(self._values[start], self._seq.mask[start], self.options.quant,
                                 self._ve(self._seq, start))

    @staticmethod
    def _intra_quant(x: np.ndarray, mask: np.ndarray, quant: int, ve: np.ndarray) -> int:
        """``quant``, raised until every intra level fits the widest I range, and every
        blend/intensity its I range 0..(63 + q/2)/q (a decoded blend of 64 needs q ≥ 2)."""
        low = np.flatnonzero(mask[2:]) + 2
        scaled = np.array([k in VE_SCALED for k in range(7)]) & np.concatenate(
            [mask[0].repeat(3), mask[1].repeat(4)])
        for q in range(quant, 32):
            if np.any(quantize(ve[scaled], q) > ve_scaled_max(q)):
                continue
            if q == 0 and np.all(np.abs(x[low]) <= MAX_RANGE_CODE * RANGE_DELTA):
                return 0
            if q and np.all(_levels_fit(quantize(x[low], QP64[low] * q), q)):
                return q
        raise FapRangeError("value too large for any fap_quant")  # validate() prevents this

    def _plan(self, values: np.ndarray, seq: FapSequence, start: int, end: int,
              quant: int) -> tuple[int, np.ndarray]:
        """Simulate the closed loop over frames ``start..end-1``; cut the period at the first
        frame whose change overflows the widest P range. Returns (end, codes (4, 68))."""
        mask = seq.mask[start]
        low = np.flatnonzero(mask[2:]) + 2
        steps = QP64[low] * quant
        level = quantize(values[start, low], steps)
        prev = dequantize(level, steps)
        codes = np.zeros((4, NUM_FAPS), dtype=np.int64)
        codes[0, low] = _codes_for(np.maximum(level, 0), quant)
        codes[1, low] = _codes_for(np.maximum(-level, 0), quant)
        ve_max = Ranges()
        ve_max.set_ve_scaled(quant)
        vq = VE_QUANTISED
        ve_prev = self._ve(seq, start)
        ve_prev = np.where(vq, dequantize(np.where(vq, quantize(ve_prev, quant), ve_prev),
                                          quant), ve_prev)
        pmax = np.zeros(low.shape[0], dtype=np.int64)
        pmin = np.zeros(low.shape[0], dtype=np.int64)
        for k in range(start + 1, end):
            d = quantize(values[k, low] - prev, steps)
            ve = self._ve(seq, k)
            dv = np.where(vq, quantize(ve - ve_prev, quant), ve - ve_prev)
            coded = np.concatenate([mask[0].repeat(3), mask[1].repeat(4)])
            if not np.all(_levels_fit(d, quant)) or np.any(
                    coded & ((dv < ve_max.ve_p_min) | (dv > ve_max.ve_p_max))):
                end = k
                break
            prev = prev + dequantize(d, steps)
            ve_prev = ve_prev + np.where(vq, dequantize(dv, quant), dv)
            np.maximum(pmax, d, out=pmax)
            np.minimum(pmin, d, out=pmin)
        codes[2, low] = _codes_for(pmax, quant)
        codes[3, low] = _codes_for(-pmin, quant)
        return end, codes

    def _minmax(self, ranges: Ranges, codes: np.ndarray, start: int, end: int,
                quant: int) -> tuple[tuple[bool, ...], np.ndarray]:
        """Which of the four min/max tables (I max, I min, P max, P min) the intra frame
        at ``start`` sends (``options.minmax``) and their codes, given the decoder's current
        ``ranges`` and the tightest ``codes`` for frames ``start..end-1``."""
        if self.options.minmax == "always":
            return (True,) * 4, codes
        held = self._held(ranges, codes, self._seq.mask[start], quant)
        if self.options.minmax == "needed":
            return tuple(not h for h in held), codes
        return (not all(held),) * 4, codes

    @staticmethod
    def _ve(seq: FapSequence, i: int) -> np.ndarray:
        return np.concatenate([seq.viseme[i, :3], seq.expression[i, :4]]).astype(np.int64)

    @staticmethod
    def _held(r: Ranges, codes: np.ndarray, mask: np.ndarray, quant: int) -> tuple[bool, ...]:
        """Per table (I max, I min, P max, P min): do the decoder's current ranges hold what
        ``codes`` describe for ``mask``?"""
        low = np.flatnonzero(mask[2:]) + 2
        need = codes[:, low] * RANGE_DELTA // (quant or 1)
        return (bool(np.all(r.i_max[low] >= need[0])), bool(np.all(-r.i_min[low] >= need[1])),
                bool(np.all(r.p_max[low] >= need[2])), bool(np.all(-r.p_min[low] >= need[3])))


def encode_fba(seq: FapSequence, options: FbaEncoderOptions | None = None) -> bytes:
    """Encode ``seq`` as a complete FBA face stream (``.fba`` bytes)."""
    return FbaEncoder(options).encode(seq).data


def encode_fba_packets(seq: FapSequence,
                       options: FbaEncoderOptions | None = None) -> tuple[bytes, list[bytes]]:
    """Encode ``seq`` as one access unit per frame, for containers.

    Returns ``(config, packets)``: ``config`` is the 5-byte decoder configuration (the
    fba_object_start_code and one stuffing byte) and ``packets[i]`` holds frame i (plane
    start code, plane, stuffing to a byte boundary). ``config + b"".join(packets)`` plus the
    end code is a valid ``.fba`` stream; :meth:`FbaStreamDecoder.decode_packet` decodes each
    packet. See docs/formats/fba.md.
    """
    result = FbaEncoder(options).encode(seq, packetised=True)
    return result.data[:5], result.packets
