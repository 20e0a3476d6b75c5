"""Rate control for the FBA predictive coder: the fewest bits within an error budget.

The arithmetic syntax is fixed, so the bit rate is decided by what the encoder chooses to
transmit. :func:`encode_rate_controlled` plans, for every intra period, a reconstruction
trajectory that stays inside the error *budget* around the input and then hands it to
:class:`~mpeg4fa.fap.fba.encoder.FbaEncoder`, whose own quantiser reproduces it exactly
(every planned value lies on the quantiser lattice of its period):

* **budget** — ``max_error`` quantiser steps: a low-level FAP within ``max_error · QP``
  of the input (FAPU, rotations in AU), blend and intensities within ``max_error``,
  viseme/expression selects and the flag bits exact. ``max_error = 1`` is the error of
  ``fap_quant 2``;
* **residual choice (closed loop)** — a FAP keeps its last reconstruction while that lies
  in the budget (residual 0: runs of zeros that the adaptive models make nearly free);
  when it must move, it moves to the lattice point that stays inside the budget for the
  most following frames; the moves of all FAPs are gathered into the same frames (events);
* **skip_frames** — a frame in which nothing moves beyond the budget (selects and flags
  unchanged) is not coded; the previous coded frame's ``skip_frames`` counts it and the
  face holds (docs/formats/fba.md);
* **intra placement** — an intra frame at least every ``intra_seconds`` (frame numbers) and
  at every mask change, placed by a shortest path over estimated period costs (adaptive
  model costs of the planned levels, intra and P-frame overheads);
* **per-period masks** — a FAP whose last transmitted value stays within the budget for a
  whole intra period is left out of that period's mask (the face keeps it, :func:`shown`);
* **fap_quant** — every lattice that can hold the budget (coarsest first, ``max_quants``
  of them) is planned and written, the smallest stream is kept; the plain encoder at
  fap_quant ⌊2·max_error⌋ is a last candidate;
* **min/max per intra period** — the tightest tables for the planned levels (what
  ``FbaEncoder`` sends with ``minmax="always"``).

Everything the decoder sees is ordinary syntax: our decoder in strict mode and the
reference decoder's rules decode it. The budget is checked against the input on the
decoded stream (what the face shows); :class:`~mpeg4fa.errors.FapRangeError` if it were
ever broken. See docs/formats/fba.md (rate control) for the measurements behind
these choices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from mpeg4fa.errors import FapRangeError, Mpeg4faError, ParameterError
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.fba.syntax import MAX_RANGE_CODE, RANGE_DELTA, Ranges
from mpeg4fa.fap.sequence import CODABLE_MAX, FapSequence
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, NUM_EXPRESSIONS, NUM_VISEMES, QP

__all__ = ["INTRA_BITS", "INTRA_BITS_PER_FAP", "NUM_LOW", "NUM_TRACKS", "PLACEMENTS", "P_BITS",
           "SEGMENT_BITS", "RateControlOptions", "RateControlResult", "encode_rate_controlled",
           "error_steps", "hold_skipped", "rate_options", "shown"]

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
    * ``quants`` — ``fap_quant`` values to try (None: ⌊2·max_error + 1⌋ down to 1); the
      first ``max_quants`` whose lattice holds the budget are encoded, the smallest
      stream is kept;
    * ``skip_frames`` — leave out frames where nothing moves beyond the budget;
    * ``masks`` — leave out of an intra period's mask the FAPs whose last transmitted value
      stays within the budget for the whole period (the face holds them, :func:`shown`);
    * ``placement`` — ``"cheapest"`` (latest frame that is coded anyway, in the last
      quarter of the window) or ``"fixed"`` (every ``intra_seconds``);
    * ``frame_rate``, ``time_codes``, ``start_codes`` — as :class:`FbaEncoderOptions`.
    """

    max_error: float = 1.0
    intra_seconds: float = 2.0
    quants: tuple[int, ...] | None = None
    max_quants: int = 2
    skip_frames: bool = True
    masks: bool = True
    placement: str = "cheapest"
    frame_rate: float | None = None
    time_codes: bool = False
    start_codes: bool = True

    def __post_init__(self) -> None:
        if not (self.max_error >= 0 and math.isfinite(self.max_error)):
            raise ParameterError(f"max_error {self.max_error} must be a finite number >= 0")
        if not self.intra_seconds > 0:
            raise ParameterError("intra_seconds must be > 0")
        if self.quants is not None and not all(0 <= q <= 31 for q in self.quants):
            raise ParameterError("fap_quant values must lie in 0..31")
        if self.placement not in PLACEMENTS:
            raise ParameterError(f"placement must be one of {PLACEMENTS}")
        if self.max_quants < 1:
            raise ParameterError("max_quants must be >= 1")

    def candidate_quants(self) -> list[int]:
        """The fap_quant values to try, coarsest first (the encoder keeps the first
        ``max_quants`` whose lattice holds the budget)."""
        if self.quants is not None:
            return sorted(set(self.quants), reverse=True)
        top = min(31, int(math.floor(2 * self.max_error + 1)))
        return list(range(top, 0, -1)) if top >= 1 else [0]


def rate_options(max_error: float, intra_seconds: float = 2.0, **kw) -> RateControlOptions:
    """:class:`RateControlOptions` from command-line values; a bad value raises
    :class:`~mpeg4fa.errors.Mpeg4faError` (one line on the CLI)."""
    try:
        return RateControlOptions(max_error=max_error, intra_seconds=intra_seconds, **kw)
    except ValueError as exc:
        raise Mpeg4faError(str(exc)) from None


@dataclass
class RateControlResult:
    """What :func:`encode_rate_controlled` produced."""

    data: bytes
    #: what the face shows (:func:`shown`) on the input's frame grid, skipped frames held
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


@numba.njit(cache=True)
def _log2_rising(m, n):
    """log2(m · (m+1) · … · (m+n-1)): what n symbols cost from a uniform adaptive model of
    m symbols, before the counts of the symbols actually sent are subtracted."""
    return (math.lgamma(m + n) - math.lgamma(m)) / math.log(2.0)


@numba.njit(cache=True)
def _place_intra(lev, ilev, coded, active, fitted, p_size, i_size, unit_num, quant, over,
                 intra_fixed, must, fn, window):
    """Intra frames of least estimated cost: a shortest path over period boundaries.

    A period ``[a, b)`` costs its intra frame (fixed part plus one uniform I symbol per
    track) plus, per coded P frame, its fixed overhead ``over`` and the adaptive
    arithmetic-coding cost of its levels: for a model of ``m`` symbols that starts
    uniform and counts every symbol (§4.5), ``N`` symbols cost
    ``log2(m (m+1) … (m+N-1)) - Σ log2(1 + count before)``; ``m`` is fixed for the
    viseme/expression fields and comes from the tightest range code for the low-level
    FAPs (``fitted``). Periods start at every ``must`` row and span at most ``window``
    frame numbers. Returns the start rows.
    """
    n, k = lev.shape
    off = unit_num * 31
    counts = np.zeros((k, 2 * off + 1), dtype=np.int64)
    best = np.full(n + 1, np.inf)
    prev = np.zeros(n + 1, dtype=np.int64)
    best[0] = 0.0
    s2 = np.zeros(k)
    hi = np.zeros(k, dtype=np.int64)
    lo = np.zeros(k, dtype=np.int64)
    for a in range(n):
        if best[a] == np.inf:
            continue
        cost = best[a] + intra_fixed[a]
        for j in range(k):
            if active[a, j]:
                if fitted[j]:
                    up = -(-max(ilev[a, j], 0) * quant // 60) * 60 // quant
                    down = -(-max(-ilev[a, j], 0) * quant // 60) * 60 // quant
                    cost += math.log2(up + down + 1)
                else:
                    cost += math.log2(i_size[j])
        s2[:] = 0.0
        hi[:] = 0
        lo[:] = 0
        nsym = 0
        p_cost = 0.0
        b = a + 1
        while True:
            last = fn[b] if b < n else fn[n - 1]
            if b == a + 1 or last - fn[a] <= window:
                # the period [a, b) is allowed: price it
                total = cost + p_cost
                for j in range(k):
                    if active[a, j] and nsym:
                        m = p_size[j]
                        if fitted[j]:
                            m = (-(-hi[j] * quant // 60) * 60 // quant
                                 + -(-lo[j] * quant // 60) * 60 // quant + 1)
                        total += _log2_rising(m, nsym) - s2[j]
                if total < best[b]:
                    best[b] = total
                    prev[b] = a
            if b == n or must[b] or fn[b] - fn[a] > window:
                break
            if coded[b]:
                p_cost += over[b]
                for j in range(k):
                    if active[a, j]:
                        c = counts[j, lev[b, j] + off]
                        s2[j] += math.log2(1 + c)
                        counts[j, lev[b, j] + off] = c + 1
                        hi[j] = max(hi[j], lev[b, j])
                        lo[j] = max(lo[j], -lev[b, j])
                nsym += 1
            b += 1
        for r in range(a + 1, b):
            for j in range(k):
                counts[j, lev[r, j] + off] = 0
    starts = []
    b = n
    while b > 0:
        b = prev[b]
        starts.append(b)
    return starts[::-1]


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

    def plan(self, a: int, b: int, quant: int, active: np.ndarray | None = None
             ) -> np.ndarray | None:
        """Reconstruction of frames ``a..b-1`` (one intra period) at ``quant`` of the
        ``active`` tracks (default: the input's mask at ``a``); None when that lattice
        cannot hold the budget."""
        step, lmax = self.lattice(quant)
        out = np.zeros((b - a, NUM_TRACKS), dtype=np.int64)
        fail = _plan_tracks(self.x[a:b], self.active[a] if active is None else active,
                            self.budget, step, self.vmin, self.vmax, lmax, out)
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
    look-ahead-hazard level changes only where they keep the budget (``allowed``)."""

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
        """Like FbaEncoder's, but any quantised symbol of the segment, by one or two steps,
        where the change keeps the budget."""
        frame, seg = hazard
        if seg == 2:
            symbols = list(range(int(self._seq.mask[frame, 2:].sum()) - 1, -1, -1))
        else:
            symbols = [2] if seg == 0 else [3, 1]
        options = [(idx, d) for d in (-1, 1, -2, 2) for idx in symbols
                   if self._allowed is None or self._allowed(hazard, (idx, d))]
        k = tried.get(hazard, 0)
        if k >= len(options):
            raise FapRangeError("no level change within the error budget avoids the decoder "
                                "look-ahead hazard", frame=frame)
        tried[hazard] = k + 1
        return options[k]


def _sequence(seq: FapSequence, tracks: np.ndarray, rows: np.ndarray,
              mask: np.ndarray | None = None) -> FapSequence:
    """The planned reconstruction of input rows ``rows`` (with the transmitted ``mask`` of
    each row, default the input's) as a FapSequence."""
    out = FapSequence.empty(len(rows), seq.frame_rate, name=seq.name)
    out.mask[:] = seq.mask[rows] if mask is None else mask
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


def shown(decoded: FapSequence) -> FapSequence:
    """What the face shows: a FAP not transmitted in a frame keeps the value it last had,
    FAP 1/2 alike (0 before its first transmission); the mask becomes "transmitted at least
    once". The receiver semantics of ``render.decoder.held_frames`` (our choice, after
    fap_mask_type 01 of the facts §3.3), which per-period masks rely on."""
    n = len(decoded)
    rows = np.where(decoded.mask, np.arange(n)[:, None], -1)
    np.maximum.accumulate(rows, axis=0, out=rows)
    seen = rows >= 0
    take = np.maximum(rows, 0)
    cols = np.arange(decoded.mask.shape[1])
    values = np.where(seen, decoded.values[take, cols], 0)
    vis = np.where(seen[:, :1], decoded.viseme[take[:, 0]], 0)
    exp = np.where(seen[:, 1:2], decoded.expression[take[:, 1]], 0)
    return FapSequence(values, seen, vis, exp, decoded.frame_rate, decoded.frame_numbers,
                       decoded.name)


def error_steps(decoded: FapSequence, source: FapSequence) -> float:
    """Largest error of what ``decoded`` shows (:func:`shown`) against ``source`` (same
    frames) in quantiser steps: low-level FAPs in QP (0 before their first transmission),
    blend/intensities in units; ``inf`` if FAP 1 or 2 is not shown where the source sends
    it, or a select or a flag differs."""
    decoded = shown(decoded)
    if np.any(source.mask[:, :2] & ~decoded.mask[:, :2]):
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
    window = int(math.floor(opt.intra_seconds * seq.frame_rate + 1e-9))
    if window < 1:
        raise FapRangeError(f"intra_seconds {opt.intra_seconds} is shorter than one frame")
    tracks = _Tracks(seq, opt.max_error)
    must = np.ones(n, dtype=bool)
    must[1:] = np.any(seq.mask[1:] != seq.mask[:-1], axis=1)
    fba_options = _writer_options(opt)
    best: RateControlResult | None = None
    tried = 0
    for q in opt.candidate_quants():
        if tried == opt.max_quants:
            break
        planned = _global_plan(tracks, must, q, opt.skip_frames)
        if planned is None:
            continue
        tried += 1
        for placement in dict.fromkeys((opt.placement, "fixed")):
            if placement == "fixed":
                starts = _fixed_starts(seq.frame_numbers, must, window)
            else:
                starts = _cheapest_starts(tracks, seq, *planned, must, q, window)
            periods = _period_plans(tracks, seq, starts, q, opt)
            if periods is None:
                break
            plan, coded, mask = periods
            # a container times each access unit by its frame: code the last frame, so that
            # the track's duration (last unit + 1 frame) stays the input's
            coded[-1] |= packetised
            try:
                result = _encode_plan(seq, plan, coded, mask, starts, q, tracks, opt,
                                      fba_options, packetised)
            except FapRangeError:
                # a look-ahead hazard that no in-budget level change avoids: other period
                # boundaries give other bits
                continue
            if best is None or len(result.data) < len(best.data):
                best = result
            break
    plain = _plain_candidate(seq, opt, window, packetised,
                             None if best is None else len(best.data))
    if plain is not None:
        return plain
    if best is None:
        raise FapRangeError(f"no fap_quant among {opt.candidate_quants()} keeps the error "
                            f"budget of {opt.max_error} steps (values between lattice points, "
                            "or look-ahead hazards no change within the budget avoids)")
    worst = _checked_error(best.data, seq)
    if worst > opt.max_error + 1e-9:
        raise FapRangeError(f"rate control broke its error budget ({worst:.3f} > "
                            f"{opt.max_error} steps)")
    best.max_error_steps = worst
    return best


def _plain_candidate(seq: FapSequence, opt: RateControlOptions, window: int,
                     packetised: bool, beat: int | None) -> RateControlResult | None:
    """The plain encoder at fap_quant ⌊2·max_error⌋ (error ≤ step/2) with an intra frame
    every ``window`` rows, if its output is shorter than ``beat`` bytes and keeps the
    budget and the intra spacing: the rate controller never does worse than it."""
    q = min(31, int(math.floor(2 * opt.max_error)))
    if q < 1:
        return None
    options = _writer_options(opt)
    options.quant, options.intra_period = q, window
    res = FbaEncoder(options).encode(seq, packetised=packetised)
    if beat is not None and len(res.data) >= beat:
        return None
    fn = seq.frame_numbers
    intra = fn[res.intra_frames]
    if np.any(np.diff(intra) > window) or fn[-1] - intra[-1] > window:
        return None
    worst = _checked_error(res.data, seq)
    if worst > opt.max_error + 1e-9:
        return None
    return RateControlResult(res.data, shown(hold_skipped(res.reconstruction, fn - fn[0])),
                             np.arange(len(seq)), list(res.intra_frames), res.quants, worst,
                             res.packets)


def _checked_error(data: bytes, seq: FapSequence) -> float:
    """Largest error (steps) of the decoder's output of ``data`` against ``seq``, skipped
    frames held."""
    from mpeg4fa.fap.fba.decoder import decode_fba

    fn = seq.frame_numbers - seq.frame_numbers[0]
    full = hold_skipped(decode_fba(data).sequence, fn)
    ref = seq.copy()
    ref.frame_numbers = full.frame_numbers
    return error_steps(full, ref)


def _global_plan(tracks: _Tracks, must: np.ndarray, quant: int, skip: bool
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """The plan of the whole sequence at ``quant`` (one planner run per stretch of constant
    mask) and which rows it codes; None if the lattice cannot hold the budget."""
    n = must.shape[0]
    bounds = np.append(np.flatnonzero(must), n)
    plan = np.zeros((n, NUM_TRACKS), dtype=np.int64)
    coded = np.zeros(n, dtype=bool)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        part = tracks.plan(int(a), int(b), quant)
        if part is None:
            return None
        plan[a:b] = part
        coded[a:b] = tracks.coded(int(a), part, skip)
    return plan, coded


_FAP1 = np.arange(NUM_LOW, NUM_LOW + 3)
_FAP2 = np.arange(NUM_LOW + 3, NUM_TRACKS)


def _period_plans(tracks: _Tracks, seq: FapSequence, starts: np.ndarray, quant: int,
                  opt: RateControlOptions
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Plan every intra period from its own intra frame: (plan, coded rows, transmitted
    mask). With ``opt.masks`` a FAP whose last transmitted value (0 if never sent; FAP 1/2
    only once sent) stays within its budget for the whole period, flags and selects
    unchanged, is left out of the period's mask. None if ``quant`` cannot hold the budget."""
    n = len(seq)
    plan = np.zeros((n, NUM_TRACKS), dtype=np.int64)
    coded = np.zeros(n, dtype=bool)
    mask = seq.mask.copy()
    held = np.zeros(NUM_TRACKS)
    held_flags = np.zeros(3, dtype=np.int64)
    sent = np.zeros(NUM_TRACKS, dtype=bool)
    for a, b in zip(starts, np.append(starts[1:], n), strict=True):
        keep = tracks.active[a].copy()
        if opt.masks:
            stays = np.all(np.abs(tracks.x[a:b] - held) <= tracks.budget, axis=0)
            keep[:NUM_LOW] &= ~stays[:NUM_LOW]
            flags = tracks.flags[a:b]
            for group, fl in ((_FAP1, [0]), (_FAP2, [1, 2])):
                if (keep[group[0]] and sent[group[0]] and stays[group].all()
                        and np.all(flags[:, fl] == held_flags[fl])):
                    keep[group] = False
        part = tracks.plan(int(a), int(b), quant, keep)
        if part is None:
            return None
        plan[a:b] = part
        coded[a:b] = tracks.coded(int(a), part, opt.skip_frames)
        coded[a] = True
        mask[a:b, 2:] = keep[:NUM_LOW]
        mask[a:b, 0], mask[a:b, 1] = keep[_FAP1[0]], keep[_FAP2[0]]
        held[keep] = part[-1, keep]
        sent |= keep
        if keep[_FAP1[0]]:
            held_flags[0] = tracks.flags[b - 1, 0]
        if keep[_FAP2[0]]:
            held_flags[1:] = tracks.flags[b - 1, 1:]
    return plan, coded, mask


def _fixed_starts(fn: np.ndarray, must: np.ndarray, window: int) -> np.ndarray:
    """An intra frame on the last row within ``window`` frame numbers of the previous one,
    and at every mask change."""
    n = fn.shape[0]
    starts = [0]
    while True:
        a = starts[-1]
        bound = int(np.searchsorted(fn, fn[a] + window, side="right"))  # rows within window
        changes = np.flatnonzero(must[a + 1:bound])
        if changes.size:
            starts.append(a + 1 + int(changes[0]))
        elif bound >= n:
            return np.array(starts, dtype=np.int64)
        else:
            starts.append(max(bound - 1, a + 1))


#: Estimated fixed bits of an intra frame (start code and stuffing, plane header, fap_quant,
#: mask, min/max flags) and per masked low-level FAP (four 5-bit range codes and markers);
#: of a coded P frame (header) and per arithmetic-coded segment (flush). Our measurement of
#: what FbaWriter writes; only the placement search uses them.
INTRA_BITS, INTRA_BITS_PER_FAP, P_BITS, SEGMENT_BITS = 100, 21, 4, 2


def _cheapest_starts(tracks: _Tracks, seq: FapSequence, plan: np.ndarray, coded: np.ndarray,
                     must: np.ndarray, quant: int, window: int) -> np.ndarray:
    """Intra rows that minimise the estimated bits (:func:`_place_intra`)."""
    step, _ = tracks.lattice(quant)
    lev = np.zeros_like(plan)
    lev[1:] = (plan[1:] - plan[:-1]) // step
    lev[must] = 0
    ilev = plan // step
    act = tracks.active
    fitted = np.zeros(NUM_TRACKS, dtype=np.bool_)
    fitted[:NUM_LOW] = True
    ranges = Ranges()
    ranges.set_ve_scaled(quant)
    p_size = np.ones(NUM_TRACKS, dtype=np.int64)
    i_size = np.ones(NUM_TRACKS, dtype=np.int64)
    p_size[NUM_LOW:] = ranges.ve_p_max - ranges.ve_p_min + 1
    i_size[NUM_LOW:] = ranges.ve_i_max - ranges.ve_i_min + 1
    nseg = 1 + seq.mask[:, 0].astype(np.int64) + seq.mask[:, 1]
    flags = seq.mask[:, 0].astype(np.int64) + 2 * seq.mask[:, 1]
    over = (P_BITS + SEGMENT_BITS * nseg + flags).astype(np.float64)
    nlow = seq.mask[:, 2:].sum(axis=1)
    intra_fixed = (INTRA_BITS + INTRA_BITS_PER_FAP * nlow + SEGMENT_BITS * nseg + flags
                   ).astype(np.float64)
    starts = _place_intra(lev, ilev, coded, act, fitted, p_size, i_size, RANGE_DELTA,
                          max(quant, 1), over, intra_fixed, must, seq.frame_numbers, window)
    return np.array(starts, dtype=np.int64)


def _encode_plan(seq: FapSequence, plan: np.ndarray, coded: np.ndarray, mask: np.ndarray,
                 starts: np.ndarray, quant: int, tracks: _Tracks, opt: RateControlOptions,
                 fba_options: FbaEncoderOptions, packetised: bool) -> RateControlResult:
    """Write the planned reconstruction of the coded rows; check the budget on the decoder's
    output."""
    rows = np.flatnonzero(coded)
    planned = plan[rows]
    sub_starts = np.searchsorted(rows, starts)
    quants = [quant] * len(starts)
    sub = _sequence(seq, planned, rows, mask[rows])
    span = np.append(rows, len(seq))  # input rows each coded row stands for

    def allowed(hazard: tuple[int, int], tweak: tuple[int, int]) -> bool:
        """Does moving symbol ``tweak[0]`` of segment ``hazard`` by one step keep the
        budget on every input frame that coded frame stands for?"""
        k, segment = hazard
        idx, d = tweak
        step, _ = tracks.lattice(quant)
        if segment == 2:
            col = int(np.flatnonzero(sub.mask[k, 2:])[idx])
        else:
            col = NUM_LOW + (3 * segment + idx)
        r = planned[k, col] + d * step[col]
        x = tracks.x[span[k]:span[k + 1], col]
        return bool(np.all(np.abs(x - r) <= tracks.budget[col])
                    and tracks.vmin[col] <= r <= tracks.vmax[col])

    encoder = _PlannedEncoder(fba_options, sub_starts.tolist(), quants, allowed)
    res = encoder.encode(sub, packetised=packetised)
    full = shown(hold_skipped(res.reconstruction, seq.frame_numbers - seq.frame_numbers[0]))
    return RateControlResult(res.data, full, rows, [int(rows[s]) for s in res.intra_frames],
                             res.quants, math.nan,  # checked once chosen
                             res.packets if packetised else [])
