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
* **min/max per intra period** — each table sent only where it pays, held elsewhere;
* **access points** — a plane start code only before the intra frames random access
  needs (one at least every ``intra_seconds``); a decoder that starts at one has the
  default ranges, so no table is held there that would leave it other ranges than a
  decoder that ran from the start.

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
from mpeg4fa.fap.fba.arithmetic import SWITCH
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions, coded_symbols
from mpeg4fa.fap.fba.syntax import MAX_RANGE_CODE, RANGE_DELTA, Ranges, _minmax_layout
from mpeg4fa.fap.sequence import CODABLE_MAX, FapSequence
from mpeg4fa.fap.tables import MAX_BLEND, MAX_INTENSITY, NUM_EXPRESSIONS, NUM_VISEMES, QP

__all__ = ["INTRA_BITS", "INTRA_BITS_PER_FAP", "NUM_LOW", "NUM_TRACKS", "PLACEMENTS", "P_BITS",
           "SEGMENT_BITS", "RateControlOptions", "RateControlResult", "encode_rate_controlled",
           "error_steps", "model_sizes", "hold_skipped", "rate_options", "shown"]

#: Tracks the planner works on: the 66 low-level FAPs (3..68), then the seven coded
#: viseme/expression fields (select1, select2, blend, expression select1, intensity1,
#: select2, intensity2).
NUM_LOW = 66
NUM_VE = 7
NUM_TRACKS = NUM_LOW + NUM_VE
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
    * ``placement`` — ``"cheapest"`` (shortest path over estimated period costs) or
      ``"fixed"`` (every ``intra_seconds``);
    * ``tables`` — send a min/max table only where it pays (else all four in every intra
      frame);
    * ``trellis`` — choose among in-budget lattice points by the adaptive models' costs;
    * ``access_points`` — a plane start code only before the intra frames random access
      needs (one at least every ``intra_seconds``; the object start code serves frame 0),
      not before the intra frames placed to reset the models (else before every one);
    * ``frame_rate``, ``time_codes``, ``start_codes`` — as :class:`FbaEncoderOptions`.
    """

    max_error: float = 1.0
    intra_seconds: float = 2.0
    quants: tuple[int, ...] | None = None
    max_quants: int = 2
    skip_frames: bool = True
    masks: bool = True
    placement: str = "cheapest"
    tables: bool = True
    trellis: bool = True
    access_points: bool = True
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


#: Candidate lattice points per coded frame in the trellis of :func:`_trellis`, and the
#: passes of cost estimation and trellis search per intra period.
TRELLIS_STATES, TRELLIS_PASSES = 4, 2


@numba.njit(cache=True)
def _trellis(x, rows, b, step, vmin, vmax, lmax, cost, off, out):
    """The cheapest in-budget reconstruction of one track over one intra period.

    ``rows`` are the coded frames (the first one intra); the value chosen at ``rows[i]`` is
    held up to ``rows[i + 1]``, so it must lie within ``b`` of ``x`` over that whole span,
    on the lattice (multiples of ``step``) and in ``[vmin, vmax]``. A P frame costs
    ``cost[level + off]`` bits (level = change / step, ``|level| <= lmax``), the intra
    value nothing. Viterbi over at most ``TRELLIS_STATES`` candidates per frame (those
    nearest the middle of the span's budget window); ``out[rows[i]]`` gets the choice.
    Returns False (``out`` untouched) if a frame has no candidate."""
    k = rows.shape[0]
    n = x.shape[0]
    cand = np.zeros((k, TRELLIS_STATES))
    ncand = np.zeros(k, dtype=np.int64)
    for i in range(k):
        end = rows[i + 1] if i + 1 < k else n
        lo = vmin
        hi = vmax
        for u in range(rows[i], end):
            lo = max(lo, x[u] - b)
            hi = min(hi, x[u] + b)
        first = math.ceil(lo / step)
        last = math.floor(hi / step)
        if first > last:
            return False
        mid = (first + last) / 2.0
        count = min(last - first + 1, TRELLIS_STATES)
        start = max(first, min(int(math.floor(mid - (count - 1) / 2.0 + 0.5)), last - count + 1))
        for c in range(count):
            cand[i, c] = (start + c) * step
        ncand[i] = count
    best = np.full((k, TRELLIS_STATES), np.inf)
    back = np.zeros((k, TRELLIS_STATES), dtype=np.int64)
    for c in range(ncand[0]):
        best[0, c] = 0.0
    for i in range(1, k):
        for c in range(ncand[i]):
            for p in range(ncand[i - 1]):
                lev = int(round((cand[i, c] - cand[i - 1, p]) / step))
                if abs(lev) > lmax or best[i - 1, p] == np.inf:
                    continue
                total = best[i - 1, p] + cost[lev + off]
                if total < best[i, c]:
                    best[i, c] = total
                    back[i, c] = p
    c = 0
    for d in range(1, ncand[k - 1]):
        if best[k - 1, d] < best[k - 1, c]:
            c = d
    if best[k - 1, c] == np.inf:
        return False
    for i in range(k - 1, -1, -1):
        out[rows[i]] = cand[i, c]
        c = back[i, c]
    return True


@numba.njit(cache=True)
def _refine(x, rows, active, budget, step, vmin, vmax, lmax, plan):
    """Every ``active`` track of one period's ``plan`` (changed in place) takes, on the
    coded ``rows``, the in-budget lattice sequence that its adaptive model codes cheapest
    (:func:`_trellis`), holding between them. Symbol costs are estimated from the levels of
    the plan before, ``log2((N + m) / (count + 1))`` for ``N`` symbols over ``m`` levels
    (frequent levels cheap, new ones dear; one bit more outside those levels), in
    ``TRELLIS_PASSES`` passes."""
    k = rows.shape[0]
    n = plan.shape[0]
    col = np.zeros(n)
    for j in range(plan.shape[1]):
        if not active[j]:
            continue
        for u in range(n):
            col[u] = plan[u, j]
        limit = lmax[j]
        for _ in range(TRELLIS_PASSES):
            lev = np.zeros(k - 1, dtype=np.int64)
            for i in range(1, k):
                lev[i - 1] = int(round((col[rows[i]] - col[rows[i - 1]]) / step[j]))
            low = lev.min()
            span = lev.max() - low + 1
            counts = np.zeros(span)
            for v in lev:
                counts[v - low] += 1
            total = (k - 1) + span
            cost = np.full(2 * limit + 1, math.log2(total) + 1.0)
            for v in range(span):
                cost[v + low + limit] = math.log2(total / (counts[v] + 1.0))
            if not _trellis(x[:, j], rows, budget[j], float(step[j]), vmin[j], vmax[j], limit,
                            cost, limit, col):
                break
        for i in range(k):
            end = rows[i + 1] if i + 1 < k else n
            for u in range(rows[i], end):
                plan[u, j] = int(round(col[rows[i]]))


@numba.njit(cache=True)
def _log2_rising(m, n):
    """log2(m · (m+1) · … · (m+n-1)): what n symbols cost from a uniform adaptive model of
    m symbols, before the counts of the symbols actually sent are subtracted."""
    return (math.lgamma(m + n) - math.lgamma(m)) / math.log(2.0)


@numba.njit(cache=True)
def _log2_gamma(size):
    """``log2 Γ(i)`` for i = 0..size-1 (entry 0 unused): :func:`_log2_rising` by lookup,
    and ``log2(c) = lg[c + 1] - lg[c]``."""
    out = np.zeros(size)
    for i in range(1, size):
        out[i] = math.lgamma(i) / math.log(2.0)
    return out


@numba.njit(cache=True)
def _place_intra(lev, coded, active, fitted, p_size, i_size, unit_num, quant, x, budget,
                 group, flags, intra_bits, fap_bits, must, fn, window, access_bits, aware):
    """Intra frames of least estimated cost: a shortest path over period boundaries
    (:func:`_relax`), with ``aware`` deciding the access points too. Returns (start rows,
    is access point).

    A period ``[a, b)`` costs its intra frame (``intra_bits``, plus ``fap_bits`` and one
    uniform I symbol per low-level FAP in its mask) plus, per coded P frame, the plane
    header, one segment flush per coded group and the flag bits of FAP 1/2, and the
    adaptive arithmetic-coding cost of its levels: for a model of ``m`` symbols that starts
    uniform and counts every symbol (§4.5), ``N`` symbols cost
    ``log2(m (m+1) … (m+N-1)) - Σ log2(1 + count before)``; ``m`` is fixed for the
    viseme/expression fields and comes from the tightest range code for the low-level
    FAPs (``fitted``). A track (``group`` 0: a low-level FAP; 1, 2: all fields of FAP 1 /
    FAP 2 and their flags) whose input stays within its budget of its value at ``a - 1``
    (0 at the start) over the whole period is priced as left out of the period's mask (the
    per-period masks of :func:`_period_plans`), FAP 1/2 only after the first period.
    Periods start at every ``must`` row and span at most ``window`` frame numbers.
    """
    n, k = lev.shape
    w = min(window, n) + 1
    row = np.zeros(w)
    best = np.full((n + 1, w if aware else 1), np.inf)
    best[0, 0] = 0.0
    back = np.full(best.shape, -1, dtype=np.int64)
    off = unit_num * 31
    # the largest model (two widest range codes, or a fixed size) plus n symbols
    lg = _log2_gamma(max(2 * off + 2, int(p_size.max()) + 1) + n + 1)
    counts = np.zeros((k, 2 * off + 1), dtype=np.int64)
    s2 = np.zeros(k)
    hi = np.zeros(k, dtype=np.int64)
    lo = np.zeros(k, dtype=np.int64)
    still = np.zeros(k, dtype=np.bool_)
    still_flags = np.zeros(3, dtype=np.bool_)
    icost = np.zeros(k)
    ref = np.zeros(k)
    on = np.zeros(3, dtype=np.bool_)
    for a in range(n):
        row[:] = np.inf
        for j in range(k):
            # left out of the mask, a track shows what it showed at a - 1 (0 if never sent)
            ref[j] = x[a - 1, j] if a > 0 else 0.0
            still[j] = (group[j] == 0 or a > 0) and abs(x[a, j] - ref[j]) <= budget[j]
            icost[j] = 0.0
            if active[a, j] and group[j] == 0:
                icost[j] = fap_bits + math.log2(i_size[j])
            elif active[a, j]:
                icost[j] = math.log2(i_size[j])
        still_flags[:] = a > 0
        for f in range(3):
            if a > 0 and flags[a, f] != flags[a - 1, f]:
                still_flags[1 if f == 0 else 2] = False
        s2[:] = 0.0
        hi[:] = 0
        lo[:] = 0
        nsym = 0
        b = a + 1
        while True:
            last = fn[b] if b < n else fn[n - 1]
            if b == a + 1 or last - fn[a] <= window:
                # the period [a, b) is allowed: price it
                on[:] = False
                for j in range(k - NUM_VE, k):
                    if active[a, j] and not (still[j] and still_flags[group[j]]):
                        on[group[j]] = True
                total = intra_bits
                for j in range(k):
                    if not active[a, j] or (still[j] if group[j] == 0 else not on[group[j]]):
                        continue
                    total += icost[j]
                    if nsym:
                        m = p_size[j]
                        if fitted[j]:
                            m = (-(-hi[j] * quant // 60) * 60 // quant
                                 + -(-lo[j] * quant // 60) * 60 // quant + 1)
                        total += lg[m + nsym] - lg[m] - s2[j]  # _log2_rising
                total += nsym * (P_BITS + SEGMENT_BITS * (1 + on[1] + on[2]) + on[1] + 2 * on[2])
                row[b - a] = total
            if b == n or must[b] or fn[b] - fn[a] > window:
                break
            for j in range(k):
                if still[j] and abs(x[b, j] - ref[j]) > budget[j]:
                    still[j] = False
            for f in range(3):
                if flags[b, f] != flags[max(a - 1, 0), f]:
                    still_flags[1 if f == 0 else 2] = False
            if coded[b]:
                for j in range(k):
                    if active[a, j]:
                        c = counts[j, lev[b, j] + off]
                        s2[j] += lg[c + 2] - lg[c + 1]  # log2(1 + c)
                        counts[j, lev[b, j] + off] = c + 1
                        hi[j] = max(hi[j], lev[b, j])
                        lo[j] = max(lo[j], -lev[b, j])
                nsym += 1
            b += 1
        for r in range(a + 1, b):
            for j in range(k):
                counts[j, lev[r, j] + off] = 0
        _relax(a, row, best, back, fn, window, access_bits, aware)
    return _backtrack(back)


@numba.njit(cache=True)
def _relax(a, row, best, back, fn, window, access_bits, aware):
    """One step of :func:`_place_intra`'s shortest path: from the states of row ``a`` (all
    final: every period ends later than it starts) over the periods ``[a, a + d)`` of
    estimated cost ``row[d]``. Unaware (one column), a state is an intra row. Aware, it is
    an intra row and the rows back to the last access point (column): an intra frame may
    be an access point (``access_bits`` more; frame 0 is one, the object start code serves
    it) and must be one within ``window`` frame numbers of the one before, the last frame
    within ``window`` of the last one. ``back`` keeps each state's predecessor (row · width
    + column)."""
    n = best.shape[0] - 1
    w = best.shape[1]
    for j in range(w):
        here = best[a, j]
        if here == np.inf:
            continue
        p = a - j  # the last access point
        for d in range(1, min(row.shape[0], n - a + 1)):
            b = a + d
            total = here + row[d]
            if total == np.inf:
                continue
            if b == n:
                if (not aware or fn[n - 1] - fn[p] <= window) and total < best[n, 0]:
                    best[n, 0] = total
                    back[n, 0] = a * w + j
                continue
            if not aware:
                if total < best[b, 0]:
                    best[b, 0] = total
                    back[b, 0] = a * w + j
                continue
            if fn[b] - fn[p] > window:
                break
            if total < best[b, j + d]:
                best[b, j + d] = total
                back[b, j + d] = a * w + j
            if total + access_bits < best[b, 0]:
                best[b, 0] = total + access_bits
                back[b, 0] = a * w + j


@numba.njit(cache=True)
def _backtrack(back):
    """The path of :func:`_relax` ending at the last row: (start rows, is access point)."""
    n = back.shape[0] - 1
    w = back.shape[1]
    starts = []
    points = []
    state = back[n, 0]
    while state >= 0:
        a, j = divmod(state, w)
        starts.append(a)
        points.append(j == 0)
        state = back[a, j]
    return starts[::-1], points[::-1]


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

    def refine(self, a: int, plan: np.ndarray, quant: int, active: np.ndarray, skip: bool
               ) -> np.ndarray:
        """Closed-loop choice of the transmitted levels of a period planned from ``a``
        (:func:`_refine`); frames skipped stay skipped (they hold)."""
        rows = np.flatnonzero(self.coded(a, plan, skip))
        if rows.shape[0] < 3:
            return plan
        step, lmax = self.lattice(quant)
        plan = plan.copy()
        _refine(self.x[a:a + plan.shape[0]], rows, active & (2 * self.budget >= step),
                self.budget, step, self.vmin, self.vmax, lmax[:, 1].copy(), plan)
        return plan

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
                 allowed=None, tables: bool = True, access: set[int] | None = None) -> None:
        super().__init__(options)
        self._tables = tables
        self._access = access
        self._starts = np.asarray(starts, dtype=np.int64)
        self._quants = list(quants)
        self._allowed = allowed

    def _start_code_at(self, start: int) -> bool:
        return self.options.start_codes and (self._access is None or start in self._access)

    def _period_end(self, seq: FapSequence, start: int) -> int:
        k = int(np.searchsorted(self._starts, start, side="right"))
        return int(self._starts[k]) if k < len(self._starts) else len(seq)

    def _period_quant(self, start: int) -> int:
        k = int(np.searchsorted(self._starts, start, side="right")) - 1
        return self._quants[k]

    def _needs(self, start: int, end: int, quant: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Range needs of frames ``start..end-1`` (one period): the masked low-level FAPs,
        their (4, 68) level extents (I max, I min, P max, P min; 0 elsewhere) and the number
        of P symbols per model."""
        low = np.flatnonzero(self._seq.mask[start, 2:]) + 2
        step = np.maximum(QP[low].astype(np.int64) * quant, 1)
        values = self._values[start:end, low]
        ilev = values[0] // step
        plev = np.diff(values, axis=0) // step
        need = np.zeros((4, self._values.shape[1]), dtype=np.int64)
        need[:, low] = [np.maximum(ilev, 0), np.maximum(-ilev, 0),
                        plev.max(axis=0, initial=0), -plev.min(axis=0, initial=0)]
        return low, need, plev.shape[0]

    def _minmax(self, ranges: Ranges, codes: np.ndarray, start: int, end: int,
                quant: int) -> tuple[tuple[bool, ...], np.ndarray]:
        """Send a min/max table only where it pays, by the estimated bits of this and the
        following intra periods (:func:`_choose_tables`): the I tables price the intra
        symbols (uniform: log2 of the range each), the P tables the adaptive models (whose
        cost grows with the range, :func:`_table_cost`). A table is also sent where holding
        it would leave a decoder that started at the last access point (fresh: the default
        ranges, §4.7) with other ranges than one that decoded from the start."""
        if start == 0 or self._start_code_at(start):
            self._fresh = Ranges()
            self._fresh.install_defaults_if_unset(quant)
        # where the two decoders' ranges differ, no table can be held: priced as ranges
        # that hold nothing (max -1, min +1)
        agreed = ranges.copy()
        for name, never in (("i_max", -1), ("i_min", 1), ("p_max", -1), ("p_min", 1)):
            mine, fresh = getattr(agreed, name), getattr(self._fresh, name)
            mine[mine != fresh] = never
        flags, codes = self._choose(agreed, codes, start, end, quant)
        mask = self._seq.mask[start]
        sent = flags
        self._fresh.apply_codes(np.where(np.array(sent)[:, None] & mask[None, :], codes, -1),
                                quant)
        return tuple(sent), codes

    def _choose(self, ranges: Ranges, codes: np.ndarray, start: int, end: int,
                quant: int) -> tuple[tuple[bool, ...], np.ndarray]:
        """The tables that pay (:meth:`_minmax`)."""
        if not self._tables:
            return (True,) * 4, codes
        low, need, nsym = self._needs(start, end, quant)
        if not low.size:
            return (False,) * 4, codes  # no low-level FAP: the tables would be markers only
        q = quant or 1
        held = np.array([ranges.i_max, -ranges.i_min, ranges.p_max, -ranges.p_min])
        future: list[tuple[np.ndarray, np.ndarray, int, int]] = []
        a = end
        # the look-ahead ends at the next access point, which sends its own tables
        while (a < len(self._seq) and len(future) < max(MINMAX_LOOKAHEAD)
               and not self._start_code_at(a)):
            b = self._period_end(self._seq, a)
            future.append((*self._needs(a, b, q), _minmax_layout(self._seq.mask[a])[2]))
            a = b
        flags = []
        codes = codes.copy()
        table_bits = _minmax_layout(self._seq.mask[start])[2]
        for t in (0, 2):
            ahead = [(f_low, f_need[t:t + 2], f_nsym, f_bits)
                     for f_low, f_need, f_nsym, f_bits in future[:MINMAX_LOOKAHEAD[t // 2]]]
            sent = _choose_tables(held[t:t + 2], need[t:t + 2], low, nsym, ahead, table_bits,
                                  q, t == 2)
            for side, r in enumerate(sent):
                flags.append(r is not None)
                if r is not None:
                    codes[t + side, low] = -(-r[side, low] * q // RANGE_DELTA)
        return tuple(flags), codes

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


#: Intra periods after the current one over which the I and the P min/max table choices
#: are priced.
MINMAX_LOOKAHEAD = (16, 2)


def _choose_tables(held: np.ndarray, need: np.ndarray, low: np.ndarray, nsym: int,
                   future: list, table_bits: int, quant: int, adaptive: bool
                   ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The max and the min table of an intra frame (I or P pair): for each, None (hold the
    decoder's current ranges ``held``, (2, 68) max and -min, levels) or the ranges to send
    — the tightest codes for ``need`` of this period or of this and the following periods
    of ``future`` ((FAPs, need, symbols, table bits) each), so that those can hold them.
    Each choice is priced over this period and the ``future`` ones, each of which holds or
    sends its own tightest tables, whichever is cheaper (:func:`_table_rollout`)."""
    covers = np.array([_ranges_of(c, quant) for c in np.maximum.accumulate(
        [need] + [f[1] for f in future])])
    width = held.shape[1]
    f_mask = np.zeros((len(future), width), dtype=np.bool_)
    f_need = np.zeros((len(future), 2, width), dtype=np.int64)
    for i, (f_low, f_nd, _, _) in enumerate(future):
        f_mask[i, f_low] = True
        f_need[i] = f_nd
    mask = np.zeros(width, dtype=np.bool_)
    mask[low] = True
    combo = _table_rollout(held, covers, mask, need, nsym, f_mask, f_need,
                           _ranges_of(f_need, quant),
                           np.array([f[2] for f in future], dtype=np.int64),
                           np.array([f[3] for f in future], dtype=np.int64), table_bits,
                           adaptive)
    if combo == 0:
        return None, None
    c, kind = divmod(combo - 1, 3)
    return (None if kind == 1 else covers[c]), (None if kind == 2 else covers[c])


@numba.njit(cache=True)
def _table_cost(r, mask, need, nsym, adaptive):
    """Bits of one period's symbols of the ``mask`` FAPs under ranges ``r`` ((2, 68) max and
    -min): uniform intra symbols (log2 of the range) or ``nsym`` symbols per adaptive P
    model (:func:`_log2_rising`); inf if a range does not hold ``need``."""
    total = 0.0
    for j in range(mask.shape[0]):
        if mask[j]:
            if r[0, j] < need[0, j] or r[1, j] < need[1, j]:
                return np.inf
            m = r[0, j] + r[1, j] + 1
            total += _log2_rising(m, nsym) if adaptive else math.log2(m)
    return total


@numba.njit(cache=True)
def _table_rollout(held, covers, mask, need, nsym, f_mask, f_need, f_tight, f_nsym, f_bits,
                   table_bits, adaptive):
    """The cheapest table choice of :func:`_choose_tables`: 0 = hold both, else
    ``1 + 3·c + kind`` with cover ``c`` sent for both (kind 0), the min only (1) or the
    max only (2), each rolled forward over the future periods."""
    best = np.inf
    pick = 0
    for combo in range(1 + 3 * covers.shape[0]):
        r = held.copy()
        total = 0.0
        if combo:
            c, kind = divmod(combo - 1, 3)
            for side in range(2):
                if kind == 0 or kind == 2 - side:
                    total += table_bits
                    for j in range(mask.shape[0]):
                        if mask[j]:
                            r[side, j] = covers[c, side, j]
        total += _table_cost(r, mask, need, nsym, adaptive)
        for f in range(f_mask.shape[0]):
            if total >= best:
                break
            step_best = np.inf
            step_r = r
            for choice in range(4):
                rr = r.copy()
                for side in range(2):
                    if (choice >> side) & 1:
                        for j in range(rr.shape[1]):
                            if f_mask[f, j]:
                                rr[side, j] = f_tight[f, side, j]
                cost = (f_bits[f] * ((choice & 1) + (choice >> 1))
                        + _table_cost(rr, f_mask[f], f_need[f], f_nsym[f], adaptive))
                if cost < step_best:
                    step_best = cost
                    step_r = rr
            total += step_best
            r = step_r
        if total < best:
            best = total
            pick = combo
    return pick


def _ranges_of(need: np.ndarray, quant: int) -> np.ndarray:
    """The ranges (levels) the tightest codes give for level extents ``need``."""
    return -(-need * quant // RANGE_DELTA) * RANGE_DELTA // quant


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
    return FbaEncoderOptions(quant=2, intra_period=0, minmax="always", repeat_frame_rate=False,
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
    # the whole job for the coder's kernel switch: an encoder pass per fap_quant tried,
    # the plain candidate and the decode that checks the budget
    SWITCH.expect((opt.max_quants + 2) * coded_symbols(seq.mask))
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
            result = _encode_placed(seq, tracks, planned, must, q, window, placement, opt,
                                    fba_options, packetised)
            if result is None:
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


#: Times the placement search is re-run with an intra frame at a look-ahead hazard that no
#: in-budget level change avoids, before the fixed placement is used.
HAZARD_RETRIES = 8


def _encode_placed(seq: FapSequence, tracks: _Tracks, planned: tuple[np.ndarray, np.ndarray],
                   must: np.ndarray, quant: int, window: int, placement: str,
                   opt: RateControlOptions, fba_options: FbaEncoderOptions, packetised: bool
                   ) -> RateControlResult | None:
    """Place the intra frames, plan the periods and write them at ``quant``; None if the
    lattice cannot hold the budget or a look-ahead hazard cannot be avoided. A hazard that
    no in-budget level change avoids (at fap_quant 2 the lattice leaves no choice) makes its
    frame an intra frame, and the cheapest placement is searched again."""
    forced = must.copy()
    for _ in range(HAZARD_RETRIES + 1):
        points = None
        if placement == "fixed":
            starts = _fixed_starts(seq.frame_numbers, must, window)
        else:
            starts, points = _cheapest_starts(tracks, seq, *planned, forced, quant, window,
                                              opt.access_points and not packetised)
        periods = _period_plans(tracks, seq, starts, quant, opt)
        if periods is None:
            return None
        plan, coded, mask = periods
        # a container times each access unit by its frame: code the last frame, so that
        # the track's duration (last unit + 1 frame) stays the input's
        coded[-1] |= packetised
        try:
            return _encode_plan(seq, plan, coded, mask, starts, points, quant, tracks, opt,
                                fba_options, packetised, window)
        except FapRangeError as exc:
            if placement == "fixed" or exc.frame is None:
                return None
            row = int(np.flatnonzero(coded)[exc.frame])
            if forced[row]:
                return None
            forced[row] = True
    return None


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
        if opt.trellis:
            part = tracks.refine(int(a), part, quant, keep, opt.skip_frames)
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


def access_points(fn: np.ndarray, starts: np.ndarray, window: int) -> list[int]:
    """The fewest intra rows among ``starts`` (ascending, the first 0) that keep a random
    access point at least every ``window`` frame numbers, frame 0 (the object start code)
    counted: each is the last intra frame within ``window`` of the one before. (A choice
    of least estimated cost — start code plus the four tables an access point must send —
    was measured 1.2 % larger on the demo lip sync, the same on the talk.)"""
    points: list[int] = []
    last = 0
    for k, row in enumerate(starts):
        nxt = fn[starts[k + 1]] if k + 1 < len(starts) else None
        # take this intra frame if the next one (or the last frame) is out of reach
        if row and (fn[-1] if nxt is None else nxt) - fn[last] > window:
            points.append(int(row))
            last = int(row)
    return points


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


#: Estimated bits of an intra frame (plane header, fap_quant, mask, min/max flags; the
#: start code of an access point is ACCESS_BITS more), per low-level FAP of its mask (its
#: share of the min/max tables sent and of the mask), of a coded P frame's header and of
#: an arithmetic-coded segment's flush. Our measurement of what FbaWriter writes, INTRA_BITS
#: and INTRA_BITS_PER_FAP chosen on the talk (the middle of the plateau 60..80 × 12..18;
#: 40 or 90..100 +0.1..0.3 %, INTRA_BITS_PER_FAP 10 +0.5 %); only the placement uses them.
INTRA_BITS, INTRA_BITS_PER_FAP, P_BITS, SEGMENT_BITS = 70, 15, 4, 2
#: Estimated bits an access point adds to an intra frame: the plane start code and the
#: stuffing before it (4.5 bits on average). The placement search decides the access
#: points while its states (rows × rows in a window, 16 bytes each) stay within
#: ACCESS_STATES: 36 min at 30 fps with 2 s.
ACCESS_BITS, ACCESS_STATES = 37, 4_000_000


def model_sizes(quant: int) -> tuple[Ranges, np.ndarray, np.ndarray]:
    """The decoder's default ranges at ``quant`` (§4.7; blend/intensity ranges by §3.8)
    and the P and I model sizes of the viseme/expression tracks (1 for the others)."""
    ranges = Ranges()
    ranges.install_defaults_if_unset(max(quant, 1))
    p_size = np.ones(NUM_TRACKS, dtype=np.int64)
    i_size = np.ones(NUM_TRACKS, dtype=np.int64)
    p_size[NUM_LOW:] = ranges.ve_p_max - ranges.ve_p_min + 1
    i_size[NUM_LOW:] = ranges.ve_i_max - ranges.ve_i_min + 1
    return ranges, p_size, i_size


def _cheapest_starts(tracks: _Tracks, seq: FapSequence, plan: np.ndarray, coded: np.ndarray,
                     must: np.ndarray, quant: int, window: int, aware: bool
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """Intra rows that minimise the estimated bits (:func:`_place_intra`), and with
    ``aware`` the access points among them (None: to be picked afterwards)."""
    step, _ = tracks.lattice(quant)
    lev = np.zeros_like(plan)
    lev[1:] = (plan[1:] - plan[:-1]) // step
    lev[must] = 0
    fitted = np.zeros(NUM_TRACKS, dtype=np.bool_)
    fitted[:NUM_LOW] = True
    ranges, p_size, i_size = model_sizes(quant)
    # the I tables stay at the decoder's defaults (_minmax: an access point resets them,
    # so sending them rarely pays), so an intra symbol is priced over the default I range
    i_size[:NUM_LOW] = (ranges.i_max - ranges.i_min + 1)[2:]
    group = np.zeros(NUM_TRACKS, dtype=np.int64)
    group[_FAP1], group[_FAP2] = 1, 2
    fn = seq.frame_numbers
    # no access point is needed within reach of frame 0; and the search's states (rows ×
    # rows back to the last access point) are bounded: past that, the access points are
    # picked after the placement (access_points)
    aware &= fn[-1] - fn[0] > window and len(fn) * (min(window, len(fn)) + 1) <= ACCESS_STATES
    starts, points = _place_intra(lev, coded, tracks.active, fitted, p_size, i_size,
                                  RANGE_DELTA, max(quant, 1), tracks.x, tracks.budget, group,
                                  tracks.flags, float(INTRA_BITS), float(INTRA_BITS_PER_FAP),
                                  must, fn, window, float(ACCESS_BITS), aware)
    starts = np.array(starts, dtype=np.int64)
    return starts, (starts[np.array(points, dtype=bool) & (starts > 0)] if aware else None)


def _encode_plan(seq: FapSequence, plan: np.ndarray, coded: np.ndarray, mask: np.ndarray,
                 starts: np.ndarray, points: np.ndarray | None, quant: int, tracks: _Tracks,
                 opt: RateControlOptions, fba_options: FbaEncoderOptions, packetised: bool,
                 window: int) -> RateControlResult:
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

    access = None  # every intra frame is an access point (a container marks each one)
    if opt.access_points and not packetised:
        if points is None:
            points = np.array(access_points(seq.frame_numbers, starts, window), dtype=np.int64)
        access = set(np.searchsorted(rows, points).tolist())
    encoder = _PlannedEncoder(fba_options, sub_starts.tolist(), quants, allowed, opt.tables,
                              access)
    res = encoder.encode(sub, packetised=packetised)
    full = shown(hold_skipped(res.reconstruction, seq.frame_numbers - seq.frame_numbers[0]))
    return RateControlResult(res.data, full, rows, [int(rows[s]) for s in res.intra_frames],
                             res.quants, math.nan,  # checked once chosen
                             res.packets if packetised else [])
