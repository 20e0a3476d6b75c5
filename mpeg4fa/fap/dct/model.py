"""The segment model of the FAP DCT mode: what one segment carries, before any bits.

A :class:`DctSegment` covers up to 16 consecutive frames with one mask. It holds

* the continuous *tracks*, each DCT coded: ``viseme_blend`` when FAP 1 is masked,
  ``expression_intensity1``/``expression_intensity2`` when FAP 2 is masked, then every
  masked low-level FAP 3..68 in ascending order; row ``t`` of ``levels`` holds the 16
  quantised coefficients of track ``t`` (DC first) and ``steps[t]`` its DC step Q;
* the categorical FAP 1/2 fields (selects and flags), sent as *change events* — a DCT of a
  viseme number means nothing (our choice; facts §5 is silent on FAP 1/2).

Steps (facts §5 gives only "Q for DC, Q/3 for AC"; the per-FAP scaling is our choice, the
same as the predictive mode's §4.6): low-level FAP i uses ``Q = QP[i] · s``, blend and
intensities ``Q = s``, with ``s = fap_quant`` or 1 when ``fap_quant`` is 0.

Run-length form (:func:`ac_runs`): the 15 AC levels become ``(run, level)`` pairs, ``run`` =
zeros before a non-zero level, ending at the last non-zero level (the end of block is
signalled by the syntax, see ``dct.codec``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from mpeg4fa.fap.dct.rdo import choose_track
from mpeg4fa.fap.dct.transform import (
    SEGMENT_LENGTH,
    forward,
    pad_segment,
    quantise,
    reconstruct,
)
from mpeg4fa.fap.sequence import CODABLE_MAX
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, QP

__all__ = ["EXPRESSION_STATE_COLUMNS", "EXPRESSION_TRACKS", "VISEME_STATE_COLUMNS",
           "VISEME_TRACKS", "DctSegment", "DecodedSegment", "SegmentContext",
           "Shown", "ac_runs", "decode_values", "from_runs", "held_mask", "make_segment",
           "plan_segments", "quant_scale", "rms_error", "segment_bounds", "track_names",
           "track_steps", "track_values"]

#: Names of the DCT-coded FAP 1/2 sub-fields, in track order.
VISEME_TRACKS: tuple[str, ...] = ("viseme_blend",)
EXPRESSION_TRACKS: tuple[str, ...] = ("expression_intensity1", "expression_intensity2")
#: Column of each high-level track in FapSequence.viseme / FapSequence.expression.
_VISEME_COLUMN = {"viseme_blend": 2}
_EXPRESSION_COLUMN = {"expression_intensity1": 1, "expression_intensity2": 3}
#: Columns of the categorical state in FapSequence.viseme: select1, select2, viseme_def.
VISEME_STATE_COLUMNS: tuple[int, ...] = (0, 1, 3)
#: Columns of the categorical state in FapSequence.expression: select1, select2, init_face,
#: expression_def.
EXPRESSION_STATE_COLUMNS: tuple[int, ...] = (0, 2, 4, 5)


def quant_scale(fap_quant: int) -> int:
    """The scale s of the steps: ``fap_quant``, or 1 when it is 0 (a DCT cannot be lossless;
    same rule as the range scaling of facts §3.4)."""
    return fap_quant if fap_quant > 0 else 1


def track_names(mask: np.ndarray) -> tuple[str, ...]:
    """Track names for a 68-entry mask: high-level sub-fields, then ``"fap<n>"``."""
    names: list[str] = []
    if mask[0]:
        names += VISEME_TRACKS
    if mask[1]:
        names += EXPRESSION_TRACKS
    names += [f"fap{k + 1}" for k in np.flatnonzero(mask[2:]) + 2]
    return tuple(names)


def track_steps(names: tuple[str, ...], fap_quant: int) -> np.ndarray:
    """The DC step Q of every track (int64)."""
    s = quant_scale(fap_quant)
    return np.array([int(QP[int(n[3:]) - 1]) * s if n.startswith("fap") else s for n in names],
                    dtype=np.int64)


@dataclass
class DctSegment:
    """One segment: ``length`` frames (1..16) starting at sequence frame ``start``."""

    intra: bool
    start: int
    length: int
    mask: np.ndarray
    fap_quant: int
    levels: np.ndarray
    viseme_events: list[tuple[int, tuple[int, ...]]] = field(default_factory=list)
    expression_events: list[tuple[int, tuple[int, ...]]] = field(default_factory=list)

    @property
    def tracks(self) -> tuple[str, ...]:
        return track_names(self.mask)

    @property
    def steps(self) -> np.ndarray:
        return track_steps(self.tracks, self.fap_quant)


@dataclass
class SegmentContext:
    """What an inter segment is predicted from: the previous segment's DC levels (one per
    track) and the categorical FAP 1/2 states at its last frame (None if not masked)."""

    dc: np.ndarray
    viseme: tuple[int, ...] | None
    expression: tuple[int, ...] | None

    @classmethod
    def after(cls, seg: DctSegment, before: SegmentContext | None) -> SegmentContext:
        """The context following ``seg`` (``before``: the one ``seg`` was coded with)."""
        ctx = None if seg.intra else before
        viseme = (seg.viseme_events[-1][1] if seg.viseme_events
                  else None if ctx is None else ctx.viseme)
        expression = (seg.expression_events[-1][1] if seg.expression_events
                      else None if ctx is None else ctx.expression)
        return cls(seg.levels[:, 0].copy(), viseme, expression)


def _events(states: np.ndarray, previous: tuple[int, ...] | None) -> list:
    """Change events of a categorical state over a segment: ``(frame, state)`` wherever the
    state differs from the frame before (or from ``previous`` at frame 0; an intra segment
    passes None and always gets an event at frame 0, its directly coded initial state)."""
    events = []
    last = previous
    for n, row in enumerate(states):
        state = tuple(int(v) for v in row)
        if state != last:
            events.append((n, state))
            last = state
    return events


def track_values(seq, names: tuple[str, ...], frames: slice) -> np.ndarray:
    """``(tracks, frames)`` float64 values of the named tracks over ``frames`` of ``seq``."""
    rows = []
    for name in names:
        if name.startswith("fap"):
            rows.append(seq.values[frames, int(name[3:]) - 1])
        elif name in _VISEME_COLUMN:
            rows.append(seq.viseme[frames, _VISEME_COLUMN[name]])
        else:
            rows.append(seq.expression[frames, _EXPRESSION_COLUMN[name]])
    return np.array(rows, dtype=np.float64).reshape(len(names), frames.stop - frames.start)


def make_segment(seq, start: int, length: int, *, intra: bool, fap_quant: int,
                 previous: SegmentContext | None = None, ac_dead_zone: float = 0.0,
                 rd_lambda: float = 0.0, rd_lambda_high: float = 0.0,
                 max_error: float = np.inf, max_error_high: float = np.inf) -> DctSegment:
    """Quantise frames ``start .. start+length-1`` of ``seq`` (a FapSequence whose mask is
    constant over them) into a segment; ``previous`` is the context after the previous
    segment (ignored for an intra segment). With ``rd_lambda`` > 0 (FAPU² per bit) the
    levels of the low-level FAP tracks are chosen by rate and distortion (``dct.rdo``), with
    ``rd_lambda_high`` > 0 (units² per bit) those of blend and intensities; otherwise they
    are rounded (AC with ``ac_dead_zone``)."""
    mask = seq.mask[start].copy()
    frames = slice(start, start + length)
    names = track_names(mask)
    steps = track_steps(names, fap_quant)
    values = pad_segment(track_values(seq, names, frames))
    coeffs = forward(values)
    levels = quantise(coeffs, steps, ac_dead_zone=ac_dead_zone)
    ctx = None if intra else previous
    for t, name in enumerate(names):
        low = name.startswith("fap")
        lam = rd_lambda if low else rd_lambda_high
        if lam > 0:
            bound = max_error * QP[int(name[3:]) - 1] if low else max_error_high
            levels[t] = choose_track(values[t, :length], coeffs[t], int(steps[t]), lam,
                                     None if ctx is None else int(ctx.dc[t]), bound)
    seg = DctSegment(intra, start, length, mask, fap_quant, levels)
    if mask[0]:
        seg.viseme_events = _events(seq.viseme[frames][:, VISEME_STATE_COLUMNS],
                                    None if ctx is None else ctx.viseme)
    if mask[1]:
        seg.expression_events = _events(seq.expression[frames][:, EXPRESSION_STATE_COLUMNS],
                                        None if ctx is None else ctx.expression)
    return seg


def segment_bounds(seq, *, intra_frames: int = 0, forced_intra: Iterable[int] = (),
                   gaps: bool = True) -> list[tuple[int, int, bool]]:
    """``(start, length, intra)`` of every segment of ``seq``.

    A segment ends after 16 frames, before every intra frame and, with ``gaps``, before a
    gap in the frame numbers (a segment's values fill consecutive slots, and the slots a
    plane skips beyond its segment are a gap: docs/formats/fap-dct.md §2). Intra frames: the first,
    every mask change, every frame in ``forced_intra`` (an encoder driver's schedule), and
    the frame ``intra_frames`` frames after the last intra frame (0: no period; the segment
    before it is cut short when ``intra_frames`` is not a multiple of 16).
    """
    n = len(seq)
    forced = set(forced_intra)
    changes = np.flatnonzero((seq.mask[1:] != seq.mask[:-1]).any(axis=1)) + 1
    forced.update(int(c) for c in changes)
    forced.add(0)
    breaks = set((np.flatnonzero(np.diff(seq.frame_numbers) > 1) + 1).tolist()) if gaps \
        else set()
    bounds: list[tuple[int, int, bool]] = []
    start, last_intra = 0, 0
    while start < n:
        intra = start in forced or (intra_frames > 0 and start - last_intra >= intra_frames)
        if intra:
            last_intra = start
        stop = start + 1
        while (stop < n and stop - start < SEGMENT_LENGTH and stop not in forced
               and stop not in breaks
               and not (intra_frames > 0 and stop - last_intra >= intra_frames)):
            stop += 1
        bounds.append((start, stop - start, intra))
        start = stop
    return bounds


@dataclass
class Shown:
    """What a decoder shows after the segments so far (``dct`` receiver semantics, as
    ``rate_control.shown``): the last decoded value of every FAP (0 before its first
    transmission), and which FAPs were ever transmitted."""

    values: np.ndarray = field(default_factory=lambda: np.zeros(68, dtype=np.int64))
    viseme: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    expression: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=np.int64))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(68, dtype=bool))

    def update(self, dec: DecodedSegment) -> None:
        self.values[dec.mask] = dec.values[-1, dec.mask]
        if dec.mask[0]:
            self.viseme[:] = dec.viseme[-1]
        if dec.mask[1]:
            self.expression[:] = dec.expression[-1]
        self.seen |= dec.mask


def held_mask(seq, start: int, stop: int, shown: Shown, fap_quant: int,
              max_error_high: float) -> np.ndarray:
    """The mask of the intra period ``start .. stop-1``: ``seq``'s, less the FAPs a decoder
    may hold instead (our choice, docs/formats/fap-dct.md §5): a low-level FAP whose values
    over the period stay within half its DC step (``QP · s / 2``) of the value shown before
    it *and* of 0 (so a decoder starting at this intra plane, which shows 0, sees the
    same); FAP 2 when its state equals the one shown before and both intensities stay
    within ``max_error_high`` of the shown ones and of 0. FAP 1 always stays; a mask never
    becomes empty."""
    mask = seq.mask[start].copy()
    frames = slice(start, stop)
    half = QP * quant_scale(fap_quant) / 2
    for k in np.flatnonzero(mask[2:]) + 2:
        v = seq.values[frames, k]
        if np.abs(v - shown.values[k]).max() <= half[k] and np.abs(v).max() <= half[k]:
            mask[k] = False
    if mask[1] and shown.seen[1]:
        exp = seq.expression[frames]
        states = exp[:, list(EXPRESSION_STATE_COLUMNS)]
        ints = exp[:, list(_EXPRESSION_COLUMN.values())].astype(np.int64)
        held = shown.expression[list(_EXPRESSION_COLUMN.values())]
        if ((states == shown.expression[list(EXPRESSION_STATE_COLUMNS)]).all()
                and np.abs(ints - held).max() <= max_error_high
                and np.abs(ints).max() <= max_error_high):
            mask[1] = False
    return mask if mask.any() else seq.mask[start].copy()


def plan_segments(seq, fap_quant: int, *, intra_frames: int = 0,
                  forced_intra: Iterable[int] = (), ac_dead_zone: float = 0.0,
                  rd_lambda: float = 0.0, rd_lambda_high: float = 0.0,
                  max_error: float = np.inf, max_error_high: float = np.inf,
                  hold: bool = False, gaps: bool = True) -> list[DctSegment]:
    """Split ``seq`` into segments (:func:`segment_bounds`, ``gaps`` as there) and quantise
    them (options as :func:`make_segment`). ``hold``: each intra period leaves out of its
    mask the FAPs :func:`held_mask` finds still, so a segment's mask may be smaller than
    ``seq``'s."""
    bounds = segment_bounds(seq, intra_frames=intra_frames, forced_intra=forced_intra,
                            gaps=gaps)
    work = seq.copy() if hold else seq
    shown = Shown()
    segments: list[DctSegment] = []
    ctx: SegmentContext | None = None
    for i, (start, length, intra) in enumerate(bounds):
        if hold and intra:
            nxt = next((j for j in range(i + 1, len(bounds)) if bounds[j][2]), len(bounds))
            stop = bounds[nxt - 1][0] + bounds[nxt - 1][1]
            work.mask[start:stop] = held_mask(seq, start, stop, shown, fap_quant,
                                              max_error_high)
        seg = make_segment(work, start, length, intra=intra, fap_quant=fap_quant,
                           previous=ctx, ac_dead_zone=ac_dead_zone, rd_lambda=rd_lambda,
                           rd_lambda_high=rd_lambda_high, max_error=max_error,
                           max_error_high=max_error_high)
        shown.update(decode_values(seg, ctx))
        ctx = SegmentContext.after(seg, ctx)
        segments.append(seg)
    return segments


def ac_runs(ac_levels: np.ndarray) -> list[tuple[int, int]]:
    """``(run, level)`` pairs of the AC levels up to the last non-zero one."""
    ac_levels = np.asarray(ac_levels)
    nz = np.flatnonzero(ac_levels)
    runs = np.diff(nz, prepend=-1) - 1
    return list(zip(runs.tolist(), ac_levels[nz].tolist(), strict=True))


def from_runs(pairs: list[tuple[int, int]], count: int = SEGMENT_LENGTH - 1) -> np.ndarray:
    """Inverse of :func:`ac_runs`: ``count`` AC levels (int64)."""
    ac = np.zeros(count, dtype=np.int64)
    pos = 0
    for run, level in pairs:
        pos += run
        ac[pos] = level
        pos += 1
    return ac


@dataclass
class DecodedSegment:
    """A segment's frames as decoded: ``values`` (L, 68) int32 low-level FAPs, ``viseme``
    (L, 4) and ``expression`` (L, 6) int32, and the segment's mask."""

    mask: np.ndarray
    values: np.ndarray
    viseme: np.ndarray
    expression: np.ndarray


def _state_rows(events, initial: tuple[int, ...] | None, length: int, width: int) -> np.ndarray:
    rows = np.zeros((length, width), dtype=np.int32)
    state = initial if initial is not None else (0,) * width
    pending = dict(events)
    for n in range(length):
        state = pending.get(n, state)
        rows[n] = state
    return rows


def decode_values(seg: DctSegment, previous: SegmentContext | None) -> DecodedSegment:
    """The frames a segment decodes to (normative reconstruction, see dct.transform;
    low-level FAPs are clamped to ±CODABLE_MAX, blend and intensities to 0..63)."""
    length = seg.length
    ctx = None if seg.intra else previous
    values = np.zeros((length, 68), dtype=np.int32)
    viseme = np.zeros((length, 4), dtype=np.int32)
    expression = np.zeros((length, 6), dtype=np.int32)
    names = seg.tracks
    recon = reconstruct(seg.levels, seg.steps)[:, :length] if names else np.zeros((0, length))
    for t, name in enumerate(names):
        if name.startswith("fap"):
            k = int(name[3:]) - 1
            # clamp to what a FAP may be (sequence.CODABLE_MAX): rounding overshoot only
            values[:, k] = np.clip(recon[t], -CODABLE_MAX[k], CODABLE_MAX[k])
        elif name in _VISEME_COLUMN:
            viseme[:, _VISEME_COLUMN[name]] = np.clip(recon[t], 0, MAX_BLEND)
        else:
            expression[:, _EXPRESSION_COLUMN[name]] = np.clip(recon[t], 0, MAX_INTENSITY)
    if seg.mask[0]:
        viseme[:, VISEME_STATE_COLUMNS] = _state_rows(
            seg.viseme_events, None if ctx is None else ctx.viseme, length, 3)
    if seg.mask[1]:
        expression[:, EXPRESSION_STATE_COLUMNS] = _state_rows(
            seg.expression_events, None if ctx is None else ctx.expression, length, 4)
    return DecodedSegment(seg.mask.copy(), values, viseme, expression)


def rms_error(seq, segments: list[DctSegment]) -> float:
    """RMS error (FAPU) of what the decoded ``segments`` show (a FAP left out of a
    segment's mask holds its last value, :class:`Shown`) against ``seq`` over every
    low-level FAP value ``seq`` masks (0 if there is none): the measure of
    ``benchmarks/fap_rd.py``."""
    total, count = 0.0, 0
    ctx: SegmentContext | None = None
    shown = Shown()
    for seg in segments:
        dec = decode_values(seg, ctx)
        ctx = SegmentContext.after(seg, ctx)
        frames = slice(seg.start, seg.start + seg.length)
        low = seq.mask[seg.start].copy()
        low[:2] = False
        face = np.where(seg.mask[low], dec.values[:, low], shown.values[low])
        diff = face - seq.values[frames, low]
        total += float(np.sum(np.square(diff, dtype=np.float64)))
        count += diff.size
        shown.update(dec)
    return math.sqrt(total / count) if count else 0.0
