"""Rate control for the FBA predictive coder: the fewest bits within an error budget.

The arithmetic syntax is fixed, so the bit rate is decided by what the encoder chooses to
transmit. :func:`encode_rate_controlled` plans, for every intra period, a reconstruction
trajectory that stays inside the error *budget* around the input and then hands it to
:class:`~mpeg4fa.fap.fba_encoder.FbaEncoder`, whose own quantiser reproduces it exactly
(every planned value lies on the quantiser lattice of its period):

* **budget** — ``max_error`` quantiser steps: a low-level FAP within ``max_error · QP``
  of the input (FAPU, rotations in AU), blend and intensities within ``max_error``,
  viseme/expression selects and the flag bits exact. ``max_error = 1`` is the error of
  ``fap_quant 2``;
* **residual choice (closed loop)** — a FAP keeps its last reconstruction while that lies
  in the budget (residual 0: runs of zeros that the adaptive models make nearly free);
  when it must move, it moves to the lattice point that stays inside the budget for the
  most following frames (fewest non-zero residuals; ties: the smallest level);
* **skip_frames** — a frame in which nothing is transmitted-worthy (every FAP holds, selects
  and flags unchanged) is not coded; the previous coded frame's ``skip_frames`` counts it
  and the decoder holds the face (docs/formats/fba.md);
* **intra placement** — an intra frame at least every ``intra_seconds`` (frame numbers),
  and at every mask change; within the last quarter of that window the intra frame goes on
  the latest frame that has to be coded anyway (a skippable frame is not turned into one);
* **fap_quant per intra period** — every lattice that can hold the budget is planned, the
  cheapest (bits of the coded period) is kept;
* **min/max per intra period** — the tightest tables for the planned levels (what
  ``FbaEncoder`` sends with ``minmax="always"``).

Everything the decoder sees is ordinary syntax: our decoder in strict mode and the
reference decoder's rules decode it. The budget is checked against the input after
encoding (skipped frames counted as held); :class:`~mpeg4fa.errors.FapRangeError` if it
were ever broken. See docs/formats/fba.md (rate control) for the measurements behind
these choices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.fba_encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.fba_syntax import MAX_RANGE_CODE, RANGE_DELTA
from mpeg4fa.fap.sequence import CODABLE_MAX, FapSequence
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, NUM_EXPRESSIONS, NUM_VISEMES, QP

#: Tracks the planner works on: the 66 low-level FAPs (3..68), then the seven coded
#: viseme/expression fields (select1, select2, blend, expression select1, intensity1,
#: select2, intensity2).
NUM_LOW = 66
NUM_TRACKS = NUM_LOW + 7
_VE_QUANTISED = np.array([False, False, True, False, True, False, True])
_VE_MAX = np.array([NUM_VISEMES - 1, NUM_VISEMES - 1, MAX_BLEND, NUM_EXPRESSIONS - 1,
                    MAX_INTENSITY, NUM_EXPRESSIONS - 1, MAX_INTENSITY], dtype=np.int64)
PLACEMENTS = ("cheapest", "fixed")


@dataclass
class RateControlOptions:
    """How :func:`encode_rate_controlled` spends bits.

    * ``max_error`` — the budget in quantiser steps (QP; 1 for blend/intensities);
    * ``intra_seconds`` — longest time between intra frames (random access);
    * ``quants`` — ``fap_quant`` values to try per intra period (None: every one whose
      lattice can hold the budget, 1..⌊2·max_error + 1⌋, at most ``max_quants`` of the
      largest);
    * ``skip_frames`` — leave out frames where nothing moves beyond the budget;
    * ``placement`` — ``"cheapest"`` (latest frame that is coded anyway, in the last
      quarter of the window) or ``"fixed"`` (every ``intra_seconds``);
    * ``frame_rate``, ``time_codes``, ``start_codes`` — as :class:`FbaEncoderOptions`.
    """

    max_error: float = 1.0
    intra_seconds: float = 2.0
    quants: tuple[int, ...] | None = None
    max_quants: int = 2
    skip_frames: bool = True
    placement: str = "cheapest"
    frame_rate: float | None = None
    time_codes: bool = False
    start_codes: bool = True

    def __post_init__(self) -> None:
        if not (self.max_error >= 0 and math.isfinite(self.max_error)):
            raise ValueError(f"max_error {self.max_error} must be a finite number >= 0")
        if not self.intra_seconds > 0:
            raise ValueError("intra_seconds must be > 0")
        if self.quants is not None and not all(0 <= q <= 31 for q in self.quants):
            raise ValueError("fap_quant values must lie in 0..31")
        if self.placement not in PLACEMENTS:
            raise ValueError(f"placement must be one of {PLACEMENTS}")
        if self.max_quants < 1:
            raise ValueError("max_quants must be >= 1")

    def candidate_quants(self) -> list[int]:
        """The fap_quant values tried, finest first."""
        if self.quants is not None:
            return sorted(set(self.quants))
        top = min(31, int(math.floor(2 * self.max_error + 1)))
        return list(range(max(1, top - self.max_quants + 1), top + 1)) if top >= 1 else [0]


@dataclass
class RateControlResult:
    """What :func:`encode_rate_controlled` produced."""

    data: bytes
    #: the decoder's output on the input's frame grid (skipped frames held)
    reconstruction: FapSequence
    #: input frame indices that were coded, and which of them are intra frames
    coded: np.ndarray
    intra_frames: list[int]
    quants: list[int]
    #: largest error against the input in quantiser steps (≤ ``max_error``)
    max_error_steps: float
    packets: list[bytes] = field(default_factory=list)


# -- planning --------------------------------------------------------------------------------

@numba.njit(cache=True)
def _run(x, j, t, r, b):
    """Frames from ``t`` on for which ``r`` stays within ``b`` of track ``j``."""
    u = t
    while u < x.shape[0] and x[u, j] - b <= r <= x[u, j] + b:
        u += 1
    return u - t


@numba.njit(cache=True)
def _plan_tracks(x, active, budget, step, vmin, vmax, lmax, out):
    """Plan the reconstruction of one intra period (rows of ``x``; ``out`` alike).

    Frame 0 is the intra frame (levels ``l·step``); later frames add ``l·step`` to the
    previous reconstruction (``|l| <= lmax``). The plan is a series of *events*, the frames
    that will be coded: at an event every track finds the lattice point inside its budget
    that stays inside it longest (ties: smallest ``|l|``); the next event is when the first
    of those runs ends. A track whose current value lasts until then holds (residual 0);
    the others move to their longest-lasting point, so the motion of all tracks is
    gathered into as few coded frames as possible. Returns -1, or the first frame where a
    track has no lattice point inside its budget.
    """
    n, k = x.shape
    cur = np.zeros(k, dtype=np.int64)
    best_r = np.zeros(k, dtype=np.int64)
    best_run = np.zeros(k, dtype=np.int64)
    hold_run = np.zeros(k, dtype=np.int64)
    t = 0
    while t < n:
        span = n - t
        for j in range(k):
            if not active[j]:
                continue
            s = step[j]
            b = budget[j]
            lo = max(x[t, j] - b, vmin[j])
            hi = min(x[t, j] + b, vmax[j])
            base = cur[j] if t > 0 else 0
            limit = lmax[j, 1] if t > 0 else lmax[j, 0]
            first = max(math.ceil((lo - base) / s), -limit)
            last = min(math.floor((hi - base) / s), limit)
            if first > last:
                return t
            best_run[j] = -1
            for lev in range(first, last + 1):
                r = base + lev * s
                run = _run(x, j, t, r, b)
                if run > best_run[j] or (run == best_run[j] and abs(lev) < abs(best_r[j] - base)
                                         // s):
                    best_r[j] = r
                    best_run[j] = run
            hold_run[j] = _run(x, j, t, base, b) if t > 0 and lo <= base <= hi else 0
            span = min(span, best_run[j])
        for j in range(k):
            if active[j] and (t == 0 or hold_run[j] < span):
                cur[j] = best_r[j]
        for u in range(t, t + span):
            for j in range(k):
                out[u, j] = cur[j]
        t += span
    return -1


class _Tracks:
    """The input as planner tracks: values (n × 73, float), per-frame activity, budgets and
    the valid range of every track."""

    def __init__(self, seq: FapSequence, max_error: float) -> None:
        n = len(seq)
        self.x = np.zeros((n, NUM_TRACKS), dtype=np.float64)
        self.x[:, :NUM_LOW] = seq.values[:, 2:]
        self.x[:, NUM_LOW:NUM_LOW + 3] = seq.viseme[:, :3]
        self.x[:, NUM_LOW + 3:] = seq.expression[:, :4]
        self.active = np.zeros((n, NUM_TRACKS), dtype=np.bool_)
        self.active[:, :NUM_LOW] = seq.mask[:, 2:]
        self.active[:, NUM_LOW:NUM_LOW + 3] = seq.mask[:, :1]
        self.active[:, NUM_LOW + 3:] = seq.mask[:, 1:2]
        qp = QP[2:].astype(np.float64)
        self.budget = np.concatenate([max_error * qp, np.where(_VE_QUANTISED, max_error, 0.0)])
        codable = CODABLE_MAX[2:].astype(np.float64)
        self.vmin = np.concatenate([-codable, np.zeros(7)])
        self.vmax = np.concatenate([codable, _VE_MAX.astype(np.float64)])
        # flags (viseme_def, init_face, expression_def) are sent as they are
        self.flags = np.concatenate([seq.viseme[:, 3:], seq.expression[:, 4:]], axis=1)

    def lattice(self, quant: int) -> tuple[np.ndarray, np.ndarray]:
        """Quantiser step of every track at ``quant`` and the largest I/P level the widest
        5-bit range code holds (31·60/q)."""
        q = quant or 1
        step = np.concatenate([QP[2:].astype(np.int64) * q,
                               np.where(_VE_QUANTISED, q, 1).astype(np.int64)])
        widest = MAX_RANGE_CODE * RANGE_DELTA // q
        lmax = np.full((NUM_TRACKS, 2), widest, dtype=np.int64)
        lmax[NUM_LOW:] = np.where(_VE_QUANTISED, (MAX_BLEND + q // 2) // q, NUM_VISEMES)[:, None]
        return step, lmax

    def plan(self, a: int, b: int, quant: int) -> np.ndarray | None:
        """Reconstruction of frames ``a..b-1`` (one intra period) at ``quant``; None when
        that lattice cannot hold the budget."""
        step, lmax = self.lattice(quant)
        out = np.zeros((b - a, NUM_TRACKS), dtype=np.int64)
        fail = _plan_tracks(self.x[a:b], self.active[a], self.budget, step, self.vmin,
                            self.vmax, lmax, out)
        return None if fail >= 0 else out

    def coded(self, a: int, plan: np.ndarray, skip: bool) -> np.ndarray:
        """Which frames of a period planned from ``a`` must be coded (relative indices)."""
        need = np.ones(plan.shape[0], dtype=bool)
        if skip and plan.shape[0] > 1:
            flags = self.flags[a:a + plan.shape[0]]
            need[1:] = np.any(plan[1:] != plan[:-1], axis=1) | np.any(flags[1:] != flags[:-1],
                                                                       axis=1)
        return need


class _PlannedEncoder(FbaEncoder):
    """:class:`FbaEncoder` with the intra frames and fap_quant per period fixed by the plan;
    look-ahead-hazard level changes only where they keep the budget."""

    def __init__(self, options: FbaEncoderOptions, starts: list[int], quants: list[int],
                 allowed=None) -> None:
        super().__init__(options)
        self._starts = np.asarray(starts, dtype=np.int64)
        self._quants = list(quants)
        self._allowed = allowed

    def _period_end(self, seq: FapSequence, start: int) -> int:
        k = int(np.searchsorted(self._starts, start, side="right"))
        return int(self._starts[k]) if k < len(self._starts) else len(seq)

    def _period_quant(self, start: int) -> int:
        k = int(np.searchsorted(self._starts, start, side="right")) - 1
        return self._quants[k]

    def _next_tweak(self, hazard: tuple[int, int], tried: dict[tuple[int, int], int]
                    ) -> tuple[int, int]:
        while True:
            tweak = super()._next_tweak(hazard, tried)  # raises when none is left
            if self._allowed is None or self._allowed(hazard, tweak):
                return tweak


def _sequence(seq: FapSequence, tracks: np.ndarray, rows: np.ndarray) -> FapSequence:
    """The planned reconstruction of input rows ``rows`` as a FapSequence."""
    out = FapSequence.empty(len(rows), seq.frame_rate, name=seq.name)
    out.mask[:] = seq.mask[rows]
    out.values[:, 2:] = np.where(out.mask[:, 2:], tracks[:, :NUM_LOW], 0)
    out.viseme[:, :3] = tracks[:, NUM_LOW:NUM_LOW + 3]
    out.viseme[:, 3] = seq.viseme[rows, 3]
    out.expression[:, :4] = tracks[:, NUM_LOW + 3:]
    out.expression[:, 4:] = seq.expression[rows, 4:]
    out.viseme[~out.mask[:, 0]] = 0
    out.expression[~out.mask[:, 1]] = 0
    out.frame_numbers[:] = seq.frame_numbers[rows]
    return out


def hold_skipped(decoded: FapSequence, frame_numbers: np.ndarray) -> FapSequence:
    """``decoded`` on the frame grid ``frame_numbers`` (counted from 0 like the decoder's):
    a frame the stream skipped shows the last decoded frame before it (what a player
    displays)."""
    rows = np.searchsorted(decoded.frame_numbers, frame_numbers, side="right") - 1
    out = decoded.slice(0, len(decoded))
    out = FapSequence(out.values[np.maximum(rows, 0)], out.mask[np.maximum(rows, 0)],
                      out.viseme[np.maximum(rows, 0)], out.expression[np.maximum(rows, 0)],
                      decoded.frame_rate, np.asarray(frame_numbers), decoded.name)
    return out


def error_steps(decoded: FapSequence, source: FapSequence) -> float:
    """Largest error of ``decoded`` against ``source`` (same frames) in quantiser steps:
    low-level FAPs in QP, blend/intensities in units; ``inf`` if a mask, a select or a flag
    differs."""
    if not np.array_equal(decoded.mask, source.mask):
        return math.inf
    vm, em = source.mask[:, :1], source.mask[:, 1:2]
    for cols, a, b, m in (((0, 1, 3), decoded.viseme, source.viseme, vm),
                          ((0, 2, 4, 5), decoded.expression, source.expression, em)):
        c = list(cols)
        if np.any(m & (a[:, c] != b[:, c])):
            return math.inf
    worst = 0.0
    low = source.mask[:, 2:]
    if low.any():
        diff = np.abs(decoded.values[:, 2:].astype(np.float64) - source.values[:, 2:]) / QP[2:]
        worst = float(diff[low].max())
    for a, b, m, c in ((decoded.viseme, source.viseme, vm, [2]),
                       (decoded.expression, source.expression, em, [1, 3])):
        if m.any():
            d = np.abs(a[:, c].astype(np.float64) - b[:, c])
            worst = max(worst, float(np.where(m, d, 0).max()))
    return worst


# -- the encoder ---------------------------------------------------------------------------

def _writer_options(opt: RateControlOptions) -> FbaEncoderOptions:
    return FbaEncoderOptions(quant=2, intra_period=0, minmax="always",
                             frame_rate=opt.frame_rate, time_codes=opt.time_codes,
                             start_codes=opt.start_codes, skip_frames=True)


def encode_rate_controlled(seq: FapSequence, options: RateControlOptions | None = None,
                           packetised: bool = False) -> RateControlResult:
    """Encode ``seq`` with the fewest bits we find that keep every value within
    ``options.max_error`` quantiser steps of the input (module docstring)."""
    opt = options or RateControlOptions()
    seq.validate()
    n = len(seq)
    if not n:
        raise FapRangeError("nothing to encode: the sequence has no frames")
    tracks = _Tracks(seq, opt.max_error)
    fn = seq.frame_numbers
    window = int(math.floor(opt.intra_seconds * seq.frame_rate + 1e-9))
    if window < 1:
        raise FapRangeError(f"intra_seconds {opt.intra_seconds} is shorter than one frame")
    mask_change = np.ones(n + 1, dtype=bool)
    mask_change[1:n] = np.any(seq.mask[1:] != seq.mask[:-1], axis=1)
    quants = opt.candidate_quants()
    fba_options = _writer_options(opt)
    plans: list[tuple[int, int, np.ndarray, np.ndarray]] = []  # (start, quant, plan, coded)
    a = 0
    while a < n:
        # the next intra frame may come no later than the last row within the window
        last = int(np.searchsorted(fn, fn[a] + window, side="right"))
        if last < n:
            last = max(last - 1, a + 1)
        changes = np.flatnonzero(mask_change[a + 1:last])
        end = a + 1 + int(changes[0]) if changes.size else last  # next period's first row
        by_mask = bool(changes.size)
        best = None
        for q in quants:
            plan = tracks.plan(a, end, q)
            if plan is None:
                continue
            b = end
            if end < n and not by_mask and opt.placement == "cheapest":
                b = _cheapest_end(tracks, a, end, plan, window, opt.skip_frames)
            plan = plan[:b - a]
            coded = tracks.coded(a, plan, opt.skip_frames)
            rows = a + np.flatnonzero(coded)
            sub = _sequence(seq, plan[coded], rows)
            bits = len(_PlannedEncoder(fba_options, [0], [q]).encode(sub).data)
            if best is None or bits < best[0]:
                best = (bits, q, plan, coded, b)
        if best is None:
            raise FapRangeError(f"no fap_quant among {quants} holds the error budget "
                                f"{opt.max_error} (values between the lattice points)",
                                frame=a)
        _, q, plan, coded, b = best
        plans.append((a, q, plan, coded))
        a = b
    return _encode_plans(seq, plans, tracks, opt, fba_options, packetised)


def _cheapest_end(tracks: _Tracks, a: int, end: int, plan: np.ndarray, window: int,
                  skip: bool) -> int:
    """The next intra frame: the bound ``end`` itself if that frame has to be coded anyway
    (something moves beyond the budget), else the latest frame in the last quarter of the
    window that the plan codes (an intra frame there replaces a P frame instead of
    breaking a run of skipped frames)."""
    act = tracks.active[a]
    held = np.all(np.abs(tracks.x[end, act] - plan[-1, act]) <= tracks.budget[act])
    if not (skip and held and np.array_equal(tracks.flags[end], tracks.flags[end - 1])):
        return end
    coded = tracks.coded(a, plan, skip)
    for r in range(end - 1, max(a + 1, end - window // 4) - 1, -1):
        if coded[r - a]:
            return r
    return end


def _encode_plans(seq: FapSequence, plans: list, tracks: _Tracks, opt: RateControlOptions,
                  fba_options: FbaEncoderOptions, packetised: bool) -> RateControlResult:
    rows = np.concatenate([a + np.flatnonzero(coded) for a, _, _, coded in plans])
    planned = np.concatenate([plan[coded] for _, _, plan, coded in plans])
    starts = np.cumsum([0] + [int(coded.sum()) for *_, coded in plans[:-1]]).tolist()
    quants = [q for _, q, _, _ in plans]
    sub = _sequence(seq, planned, rows)
    span = np.append(rows, len(seq))  # input rows each coded row stands for

    def allowed(hazard: tuple[int, int], tweak: tuple[int, int]) -> bool:
        """Does moving symbol ``tweak[0]`` of segment ``hazard`` by one step keep the
        budget on every input frame that coded frame stands for?"""
        k, segment = hazard
        idx, d = tweak
        period = int(np.searchsorted(starts, k, side="right")) - 1
        step, _ = tracks.lattice(quants[period])
        if segment == 2:
            col = int(np.flatnonzero(sub.mask[k, 2:])[idx])
        else:
            col = NUM_LOW + (3 * segment + idx)
        r = planned[k, col] + d * step[col]
        x = tracks.x[span[k]:span[k + 1], col]
        return bool(np.all(np.abs(x - r) <= tracks.budget[col])
                    and tracks.vmin[col] <= r <= tracks.vmax[col])

    encoder = _PlannedEncoder(fba_options, starts, quants, allowed)
    res = encoder.encode(sub, packetised=packetised)
    from mpeg4fa.fap.fba_decoder import decode_fba

    decoded = decode_fba(res.data).sequence
    full = hold_skipped(decoded, seq.frame_numbers - seq.frame_numbers[0])
    ref = seq.copy()
    ref.frame_numbers = full.frame_numbers
    worst = error_steps(full, ref)
    limit = opt.max_error if opt.max_error > 0 else 0.0
    if worst > limit + 1e-9:
        raise FapRangeError(f"rate control broke its error budget ({worst:.3f} > {limit} "
                            "steps)")
    return RateControlResult(res.data, full, rows, [int(rows[s]) for s in res.intra_frames],
                             res.quants, worst,
                             res.packets if packetised else [])
