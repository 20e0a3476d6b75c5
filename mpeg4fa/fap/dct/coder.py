"""The DCT face coder (``coding_type`` 1) inside the ``fba_object`` stream.

Registered with :func:`mpeg4fa.fap.fba.syntax.register_face_coder`. Stream structure (our
choice, facts §5 is silent on how planes relate to segments; ``docs/formats/fap-dct.md``
§2): a plane stands for its own frame and the slots its ``number_of_frames_to_skip``
skips, as far as its segment's values go (the PTS rule of facts §2 times them), and

* the plane of a segment's first frame carries the whole segment: an intra plane
  (``coding_type`` = 1) an intra segment, a P plane an inter segment;
* by default that plane skips the segment's other frames (and the gap after it), so a
  segment is one plane; with ``plane_per_frame`` the other frames get planes of their own
  with no face data (header only) — both decode by the same rule;
* segments end at gaps in the frame numbers, at 16 frames and before intra planes;
* intra segments start at intra planes only, so a decoder can start (seek, resync) at any
  intra plane; a mask change starts an intra plane, hence an intra segment.

The encoder therefore needs a look-ahead of one segment (16 frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from mpeg4fa.errors import FbaStreamError, ParameterError
from mpeg4fa.fap.bitio import BitReader, BitWriter
from mpeg4fa.fap.codecs import DCT
from mpeg4fa.fap.dct.codec import SegmentBits, read_segment, write_segment
from mpeg4fa.fap.dct.model import (
    DctSegment,
    DecodedSegment,
    SegmentContext,
    decode_values,
    plan_segments,
    quant_scale,
    rms_error,
)
from mpeg4fa.fap.dct.transform import AC_DIVISOR, SEGMENT_LENGTH
from mpeg4fa.fap.fba.encoder import (
    FbaEncodeResult,
    FbaEncoderOptions,
    FbaWriter,
    frame_rate_fields,
    time_code_fields,
)
from mpeg4fa.fap.fba.syntax import (
    DCT_CODING,
    DEFAULT_FRAME_RATE,
    FaceCoder,
    FaceFrame,
    IntraHeader,
    PlaneHeader,
    mask_types_for,
    register_face_coder,
)
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import QP
from mpeg4fa.packet import Packet

__all__ = ["DctDecoder", "DctDecoderState", "DctEncoder", "DctEncoderOptions", "DctFbaEncoder",
           "SegmentRecord", "encode_dct_fba", "encode_dct_fba_packets"]


@dataclass(frozen=True)
class SegmentRecord:
    """One decoded segment, for ``inspect --show-frames``: where it starts (frame index
    and bit offset), its length, type, quantised coefficients and bits."""

    frame: int
    bit_offset: int
    segment: DctSegment
    bits: SegmentBits

    def as_dict(self) -> dict:
        """The segment's fields (events as ``frame:(fields)`` text)."""
        seg, bits = self.segment, self.bits

        def events(evs) -> str:
            return " ".join(f"{f}:({','.join(map(str, st))})" for f, st in evs)

        return {"frame": self.frame, "type": "I" if seg.intra else "P",
                "length": seg.length, "fap_quant": seg.fap_quant,
                "bit_offset": self.bit_offset, "bits": bits.total,
                "header_bits": bits.header_bits,
                "viseme_events": events(seg.viseme_events),
                "expression_events": events(seg.expression_events)}

    def track_rows(self) -> list[dict]:
        """One row per track: DC step, DC level, AC levels up to the last non-zero one (as
        text), and their bits."""
        seg, bits = self.segment, self.bits
        rows = []
        for tb, step, levels in zip(bits.tracks, seg.steps, seg.levels, strict=True):
            nz = np.flatnonzero(levels[1:])
            ac = levels[1:nz[-1] + 2] if nz.size else levels[:0]
            rows.append({"frame": self.frame, "track": tb.name, "step": int(step),
                         "dc": int(levels[0]), "ac": " ".join(map(str, ac.tolist())),
                         "dc_bits": tb.dc_bits, "ac_bits": tb.ac_bits})
        return rows


def _frames(dec: DecodedSegment) -> list[FaceFrame]:
    return [FaceFrame(dec.values[n].astype(np.int64), dec.viseme[n].astype(np.int64),
                      dec.expression[n].astype(np.int64)) for n in range(len(dec.values))]


@dataclass
class DctDecoderState:
    """What the decoder carries between planes: the governing intra header, the prediction
    context of the last segment, and the decoded frames of the current segment still to be
    handed out (one per plane)."""

    header: IntraHeader | None = None
    context: SegmentContext | None = None
    pending: list[FaceFrame] = field(default_factory=list)

    def copy(self) -> DctDecoderState:
        return DctDecoderState(self.header, self.context, list(self.pending))


class DctDecoder:
    """The :class:`~mpeg4fa.fap.fba.syntax.FaceDecoder` of ``coding_type`` 1. ``segments``
    logs every segment decoded (for inspection)."""

    def __init__(self) -> None:
        self.state = DctDecoderState()
        self.segments: list[SegmentRecord] = []

    def _segment(self, r: BitReader, header: IntraHeader, intra: bool,
                 frame: int) -> FaceFrame:
        """Decode the segment starting at ``frame`` in the intra period ``header`` opened."""
        s = self.state
        at = r.pos
        seg, bits = read_segment(r, intra=intra, mask=header.mask, fap_quant=header.quant,
                                 previous=s.context, start=frame)
        decoded = decode_values(seg, s.context)
        s.context = SegmentContext.after(seg, s.context)
        s.pending = _frames(decoded)
        while self.segments and self.segments[-1].frame >= frame:
            self.segments.pop()  # a streaming decoder retried this segment with more bytes
        self.segments.append(SegmentRecord(frame, at, seg, bits))
        return s.pending.pop(0)

    def inspect_details(self) -> dict:
        """What ``mpeg4fa inspect --show-frames`` adds for DCT streams: every segment
        (``segments``) and every track of every segment with its DC/AC levels and bits
        (``segment_tracks``); ``frame`` links the two."""
        return {"segments": [rec.as_dict() for rec in self.segments],
                "segment_tracks": [row for rec in self.segments for row in rec.track_rows()]}

    def decode_intra(self, r: BitReader, header: IntraHeader, frame: int) -> FaceFrame:
        # An intra plane always starts an intra segment; frames left of a segment cut short
        # (after a resync) are dropped.
        self.state = DctDecoderState(header)
        return self._segment(r, header, True, frame)

    def fill_skipped(self, count: int) -> list[FaceFrame]:
        """The frames of up to ``count`` slots the plane just decoded skips: the current
        segment's next values (a segment's plane stands for its frames, §2)."""
        s = self.state
        taken, s.pending = s.pending[:count], s.pending[count:]
        return taken

    def decode_predictive(self, r: BitReader, frame: int) -> FaceFrame:
        s = self.state
        if s.pending:
            return s.pending.pop(0)
        if s.header is None:
            raise FbaStreamError("DCT P plane before an intra plane", bit_offset=r.pos,
                                 frame=frame)
        return self._segment(r, s.header, False, frame)


# -- encoding -------------------------------------------------------------------------------
class DctEncoder:
    """The :class:`~mpeg4fa.fap.fba.syntax.FaceEncoder` of ``coding_type`` 1.

    Segments are planned ahead from the whole sequence (the 16-frame look-ahead):
    :meth:`encode_intra` receives the segments of the intra period it opens and writes each
    one at the plane of its first frame (:meth:`fill_skipped` gives the reconstruction of
    the frames the plane skips); planes of the segment's other frames (per-frame layout)
    get no face data. ``targets`` are
    therefore not used. ``segment_bits`` logs the bits of every segment written.
    """

    def __init__(self) -> None:
        self.context: SegmentContext | None = None
        self.queue: dict[int, DctSegment] = {}
        self.pending: list[FaceFrame] = []
        self.segment_bits: list[tuple[int, SegmentBits]] = []

    def _emit(self, w: BitWriter, frame: int) -> FaceFrame:
        seg = self.queue.pop(frame, None)
        if seg is None:
            raise ParameterError(f"no DCT segment planned to start at frame {frame}")
        self.segment_bits.append((frame, write_segment(w, seg, self.context)))
        decoded = decode_values(seg, self.context)
        self.context = SegmentContext.after(seg, self.context)
        self.pending = _frames(decoded)
        return self.pending.pop(0)

    def fill_skipped(self, count: int) -> list[FaceFrame]:
        """The decoder's frames of the ``count`` slots the plane just written skips (the
        mirror image of :meth:`DctDecoder.fill_skipped`)."""
        taken, self.pending = self.pending[:count], self.pending[count:]
        return taken

    def encode_intra(self, w: BitWriter, header: IntraHeader, target: FaceFrame, frame: int,
                     *, segments: list[DctSegment]) -> FaceFrame:
        if not segments or not segments[0].intra or segments[0].start != frame:
            raise ParameterError(f"the segments of an intra period must start with an intra "
                             f"segment at frame {frame}")
        self.context = None
        self.queue = {seg.start: seg for seg in segments}
        return self._emit(w, frame)

    def encode_predictive(self, w: BitWriter, target: FaceFrame, frame: int) -> FaceFrame:
        if self.pending:
            return self.pending.pop(0)
        return self._emit(w, frame)


@dataclass
class DctEncoderOptions(FbaEncoderOptions):
    """:class:`~mpeg4fa.fap.fba.encoder.FbaEncoderOptions` for the DCT mode (the encoder's
    choices, none normative; docs/formats/fap-dct.md §5).

    * ``quant`` — ``fap_quant`` (DC step ``QP · fap_quant``, AC step a third of it; 0 acts
      as 1); with ``max_rms`` the largest one tried;
    * ``intra_period`` — an intra segment every ``intra_period`` frames (the segment before
      it cut short if needed); 0: every ``intra_seconds`` instead (the largest multiple of
      16 frames within it at the sequence's frame rate), the first only if that is None;
      and at every mask change;
    * ``rd_lambda`` — λ of the low-level FAPs' rate–distortion choice of levels (``dct.rdo``),
      per bit, in units of the square of the coarsest AC step among them (``QP · s / 3``
      of the masked FAP with the largest QP): one λ for all of them minimises the bits at
      their RMS error (FAPU), whatever their QP; 0: plain rounding;
    * ``rd_lambda_high``, ``max_error_high`` — λ of blend and intensities in units of the
      square of their AC step (``s / 3``), and the largest error (units) that choice may
      leave in them;
    * ``max_error`` — the largest error (QP steps) the choice may leave in a low-level FAP
      (inf: RMS alone decides);
    * ``masks`` — per-period masks: an intra period leaves out the FAPs that are still at
      the value shown before and at 0 (``model.held_mask``; a decoder holds them);
    * ``max_rms`` — rate control: ``rd_lambda`` is replaced by the largest λ whose RMS
      error over the low-level FAPs (FAPU, as ``benchmarks/fap_rd.py`` measures it) stays
      within ``max_rms``, at the fap_quant ≤ ``quant`` that then needs the fewest bits
      (:meth:`DctFbaEncoder.plan`); a ``ParameterError`` if even plain rounding at
      fap_quant 1 misses it;
    * ``plane_per_frame`` — a plane for every frame (the segment's first carries its data,
      the others only a header) instead of one plane per segment that skips the slots of
      the segment's other frames (§2; both decode alike, the default saves ~52 bits a
      segment).

    ``minmax`` does not apply. Defaults: the best measured on the 20 s talking head
    (``benchmarks/fap_rd.py``; docs/benchmarks.md).
    """

    quant: int = 5
    intra_period: int = 0
    repeat_frame_rate: bool = False
    intra_seconds: float | None = 2.0
    rd_lambda: float = 0.12
    rd_lambda_high: float = 4.0
    max_error: float = float("inf")
    max_error_high: float = 2.0
    masks: bool = True
    max_rms: float | None = None
    plane_per_frame: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.intra_seconds is not None and not self.intra_seconds > 0:
            raise ParameterError(f"intra_seconds {self.intra_seconds} must be > 0")
        if self.max_rms is not None and not self.max_rms >= 0:
            raise ParameterError(f"max_rms {self.max_rms} must be >= 0")
        if min(self.rd_lambda, self.rd_lambda_high, self.max_error, self.max_error_high) < 0:
            raise ParameterError("rd_lambda, rd_lambda_high, max_error and max_error_high "
                                 "must be >= 0")

    def period(self, frame_rate: float) -> int:
        """Frames from one intra segment to the next (0: the first only)."""
        if self.intra_period or self.intra_seconds is None:
            return self.intra_period
        frames = max(int(self.intra_seconds * frame_rate + 1e-9), 1)
        return frames - frames % SEGMENT_LENGTH if frames >= SEGMENT_LENGTH else frames


#: The rate control's λ search: bisection steps on a log scale between _LAMBDA_MIN and
#: _LAMBDA_MAX (relative λ, as ``rd_lambda``; 10 steps: λ within 1.4 %).
_SEARCH_STEPS, _LAMBDA_MIN, _LAMBDA_MAX = 10, 1e-4, 100.0


def _segment_bits(segments: list[DctSegment]) -> int:
    """Bits of the segments' data (the planes around them cost the same at any λ)."""
    w, ctx = BitWriter(), None
    for seg in segments:
        write_segment(w, seg, ctx)
        ctx = SegmentContext.after(seg, ctx)
    return w.pos


class DctFbaEncoder:
    """FapSequence → FBA face stream in the DCT mode (the *mpeg4fa DCT profile*)."""

    def __init__(self, options: DctEncoderOptions | None = None) -> None:
        self.options = options or DctEncoderOptions()

    def _plan(self, seq: FapSequence, quant: int, lam: float) -> list[DctSegment]:
        """Segments at ``quant`` with λ = ``lam`` (relative, as ``rd_lambda``)."""
        opt = self.options
        s = quant_scale(quant)
        low = seq.faps_used()
        coarsest = max((int(QP[f - 1]) for f in low if f > 2), default=1) * s / AC_DIVISOR
        return plan_segments(seq, quant, intra_frames=opt.period(seq.frame_rate),
                             rd_lambda=lam * coarsest ** 2,
                             rd_lambda_high=opt.rd_lambda_high * (s / AC_DIVISOR) ** 2,
                             max_error=opt.max_error, max_error_high=opt.max_error_high,
                             hold=opt.masks, gaps=opt.skip_frames)

    def plan(self, seq: FapSequence) -> list[DctSegment]:
        """The segments the stream will carry (validated input).

        With ``max_rms``: for every fap_quant from the largest up to ``quant`` whose plain
        rounding keeps the RMS within the budget down to 1, the largest λ that still does
        (bisection on a log scale; the RMS grows with λ); the fewest bits of them. (The
        bits are not unimodal in fap_quant, and the largest one can be far from the best:
        when its rounding only just meets the budget, λ has no room left.)"""
        opt = self.options
        if opt.max_rms is None:
            return self._plan(seq, opt.quant, opt.rd_lambda)
        quant = opt.quant
        rounded = self._plan(seq, quant, 0.0)
        while rms_error(seq, rounded) > opt.max_rms:
            if quant <= 1:
                raise ParameterError(f"RMS error {rms_error(seq, rounded):.2f} FAPU even at "
                                     f"fap_quant {quant} exceeds max_rms {opt.max_rms:g}")
            quant -= 1
            rounded = self._plan(seq, quant, 0.0)
        choices = [self._search(seq, q, opt.max_rms) for q in range(quant, 0, -1) or [0]]
        return min((c for c in choices if c is not None), key=_segment_bits)

    def _search(self, seq: FapSequence, quant: int, max_rms: float,
                ) -> list[DctSegment] | None:
        """The segments of the largest λ within ``max_rms`` at ``quant`` (None if not even
        plain rounding is)."""
        best = self._plan(seq, quant, 0.0)
        if rms_error(seq, best) > max_rms:
            return None
        lo, hi = math.log(_LAMBDA_MIN), math.log(_LAMBDA_MAX)
        for _ in range(_SEARCH_STEPS):
            mid = (lo + hi) / 2
            segments = self._plan(seq, quant, math.exp(mid))
            if rms_error(seq, segments) <= max_rms:
                lo, best = mid, segments
            else:
                hi = mid
        return best

    def encode(self, seq: FapSequence, packetised: bool = False) -> FbaEncodeResult:
        opt = self.options
        seq.validate()
        n = len(seq)
        segments = self.plan(seq)
        rate = opt.frame_rate or seq.frame_rate
        rate_fields = frame_rate_fields(rate)
        fn = seq.frame_numbers
        skips = np.zeros(n, dtype=np.int64)
        if opt.skip_frames and n > 1:
            skips[:-1] = np.diff(fn) - 1
        writer = FbaWriter(packetised)
        recon = FapSequence.empty(n, rate, name=seq.name)
        recon.frame_numbers[:] = fn - (fn[0] if n else 0)
        periods: list[list[DctSegment]] = []
        for seg in segments:
            if seg.intra:
                periods.append([])
            periods[-1].append(seg)
        empty = FaceFrame(np.zeros(68, dtype=np.int64), np.zeros(4, dtype=np.int64),
                          np.zeros(6, dtype=np.int64))
        plane_at: list[int] = []  # the frame of every plane written
        for p, period in enumerate(periods):
            first = period[0].start
            stop = period[-1].start + period[-1].length
            mask = period[0].mask  # with masks, smaller than the source's (held FAPs)
            recon.mask[first:stop] = mask
            tc = time_code_fields(opt.time_code_start + (fn[first] - fn[0]) / rate) \
                if opt.time_codes else None
            send_rate = opt.repeat_frame_rate or p == 0 or rate != DEFAULT_FRAME_RATE
            intra = IntraHeader(period[0].fap_quant,
                                mask_types_for(mask, opt.explicit_mask_type),
                                mask.copy(), 0, DCT_CODING)
            faces: list[FaceFrame] = []
            planes = self._planes(period, skips, packetised,
                                  packetised or p + 1 == len(periods) or opt.start_codes)
            for j, (k, skip) in enumerate(planes):
                if j == 0:
                    header = PlaneHeader(True, 1, rate_fields if send_rate else None, tc, skip,
                                         start_code=opt.start_codes and not packetised)
                    face = writer.intra(header, intra, empty, k, segments=period)
                else:
                    header = PlaneHeader(False, 1, skip=skip,
                                         start_code=opt.p_start_codes and not packetised)
                    face = writer.predictive(header, empty, k)
                coder = cast(DctEncoder, writer.coder)
                faces += [face, *coder.fill_skipped(skip or 0)]
                plane_at.append(k)
            for k, face in enumerate(faces, start=first):
                recon.values[k] = np.where(mask, face.values, 0)
                recon.viseme[k] = face.viseme if mask[0] else 0
                recon.expression[k] = face.expression if mask[1] else 0
        data = writer.finish()
        bits = np.zeros(n, dtype=np.int64)  # a frame its plane fills has no bits of its own
        bits[plane_at] = [e - b for b, e in writer.spans]
        return FbaEncodeResult(data, recon, [p[0].start for p in periods],
                               [p[0].fap_quant for p in periods], bits,
                               writer.packets(data) if packetised else [])


    def _planes(self, period: list[DctSegment], skips: np.ndarray, packetised: bool,
                before_code: bool) -> list[tuple[int, int | None]]:
        """``(frame, number_of_frames_to_skip or None)`` of every plane of an intra period.

        Default: one plane per segment, at its first frame, skipping the segment's other
        frames (and the gap after its last one): the plane stands for the segment's frames
        (§2). ``plane_per_frame``: a plane for every frame, as before, the frames after a
        segment's first carrying no data; ``before_code`` says the period is followed by a
        start code or the end code (see :func:`_skip_field`)."""
        opt = self.options
        if not opt.plane_per_frame:
            return [(seg.start, (seg.length - 1 + int(skips[seg.start + seg.length - 1]))
                     or None) for seg in period]
        first, stop = period[0].start, period[-1].start + period[-1].length
        # with p_start_codes every plane is followed by a start code, as when packetised
        every = packetised or opt.p_start_codes
        return [(first, int(skips[first]) or None)] + [
            (k, _skip_field(int(skips[k]), every or (k + 1 == stop and before_code)))
            for k in range(first + 1, stop)]


def _skip_field(skip: int, pad: bool) -> int | None:
    """``number_of_frames_to_skip`` for a P plane header (None: ``skip_frames`` = 0).

    A continuation plane is only its 4-bit header (a one-frame segment can be short too).
    Just before stuffing and a start code (or the end code) such a plane can sit inside the
    byte the stuffing completes, and a decoder following the V-DEC rule of §1.3 (peek the
    32 bits after the stuffing) takes it for stuffing and loses the frame. ``pad`` then
    sends ``skip_frames`` = 1 with ``number_of_frames_to_skip`` = 0 (4 more bits, same
    meaning), which makes the plane at least 8 bits long: it always reaches the next byte
    boundary. Our choice (docs/formats/fap-dct.md §2).
    """
    if skip:
        return skip
    return 0 if pad else None


def encode_dct_fba(seq: FapSequence, options: DctEncoderOptions | None = None) -> bytes:
    """Encode ``seq`` as a complete FBA face stream in the DCT mode."""
    return DctFbaEncoder(options).encode(seq).data


def encode_dct_fba_packets(seq: FapSequence, options: DctEncoderOptions | None = None,
                           ) -> tuple[bytes, list[Packet]]:
    """``(config, units)`` of ``seq`` in the DCT mode, one access unit per plane, as
    :func:`mpeg4fa.fap.fba.encoder.encode_fba_packets` makes them for the predictive mode;
    ``Packet.index`` is the plane's frame number (minus the first one's). By default a
    plane, hence a unit, stands for a whole segment (up to 16 frames: it lasts until the
    next unit's index); with ``plane_per_frame`` a segment's units after the first carry
    only a padded plane header."""
    result = DctFbaEncoder(options).encode(seq, packetised=True)
    fn = seq.frame_numbers
    planes = np.flatnonzero(result.frame_bits)
    return result.data[:5], [Packet(int(fn[k] - fn[0]), data)
                             for k, data in zip(planes, result.packets, strict=True)]


register_face_coder(FaceCoder(DCT_CODING, DCT, DctDecoder, DctEncoder))
