"""A lower bound on the size of any FBA predictive stream that keeps an error budget.

:func:`rate_bound` answers "how small can a stream of this sequence be under this syntax,
at this ``fap_quant``, within ``max_error`` steps, with an access point at least every
``intra_seconds``?" — whatever an encoder chooses (intra frames, masks, min/max tables,
skipped frames, levels at ties). It is a shortest path over intra placements whose period
costs are *lower bounds* of what any encoder must write for that period:

* **forced levels** — at fap_quant 2 and budget 1 the window ``x ± QP`` is exactly one
  lattice step wide, so the shown value of every FAP is the one lattice point in its
  window (two only at ties, value exactly between two points); selects and flags are
  exact. So a frame where some coded track's window shares no level with the frame
  before must be coded (the *definite* frames), and its symbols are the level changes
  (fixed where neither frame is a tie; else *free*: any difference of the two windows).
  More coded frames only add symbols, and the adaptive model's total cost
  ``log2(m (m+1) … (m+N-1)) - Σ log2 c!`` (§4.5) only grows with every symbol added
  (removing one symbol ``s`` saves ``log2((m + N - 1) / c_s) >= 0``), so the definite
  frames' symbols bound the symbol bits. A free symbol costs at least
  ``log2((m + N + i) / (c + 1 + i))`` with ``c`` the largest fixed count among its
  candidates and ``i`` the free symbols counted before it;
* **the coder** — a symbol's coded interval is at most ``f/T + 2^-14`` of the current one
  (truncation, registers ≥ 2^14 wide after renormalisation, §4.3), and a segment writes one
  bit per renormalisation plus 2 for the flush, more than ``-log2`` of the product of its
  intervals: so a segment costs ``max(2, ⌊c⌋ + 1)`` bits for a symbol information ``c``;
* **masks** — a FAP whose input stays within ``2·budget`` over a period (FAP 1/2: selects
  and flags constant, blend/intensities too) is left out for free (any held value would
  do); otherwise it is in the mask;
* **tables** — at an access point (frame 0 too) the decoder has the default ranges: each
  of the four tables is either sent (18 marker bits + 5 per masked FAP) with the tightest
  ranges or held at the defaults, whichever is cheaper; at other intra frames the
  tightest ranges are free (as if held from before);
* **fixed syntax** — start codes (32 bits and ≥ 1 stuffing bit; 32 for the object start
  code, 33 for the end code), the intra header (47 bits without a frame rate at 30 fps),
  per coded P frame 4 header bits and the raw FAP 1/2 flag bits.

Two numbers: ``strict`` uses per period only the total information of each segment type
(``max(2 N, C)``, ``N`` the fewest coded frames), which holds for every encoder;
``rounded`` charges every segment of the fewest coded frames its ``max(2, ⌊c⌋ + 1)``
bits and the skip counts, with ties resolved greedily (the likeliest symbol so far) — a
bound for encoders that code no frame more than they must, the near-ideal encoder the
strict bound is far below. The method and the numbers: docs/formats/fba.md (rate control,
*A lower bound*).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.fba.rate_control import NUM_LOW, NUM_TRACKS, _Tracks, model_sizes
from mpeg4fa.fap.fba.syntax import DEFAULT_FRAME_RATE
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import GROUP_BOUNDS

__all__ = ["RateBound", "rate_bound"]

#: Fixed bits: intra header (is_intra, paramset, is_frame_rate, is_time_code, skip flag,
#: fap_quant, 10 × (marker + mask type), gender, coding_type, 4 min/max flags), a P
#: header (is_intra, paramset, skip flag), a start code with its least stuffing, the
#: object start code, the end code with its least stuffing, a min/max table's markers.
INTRA_FIXED, P_HEADER, START_CODE, OBJECT_START, END = 47, 4, 33, 32, 33
TABLE_MARKERS, TABLE_CODE = 18, 5
_EPS = 2.0 ** -14  # the coder's largest interval excess per symbol (§4.3)
_LN2 = math.log(2.0)


@dataclass
class RateBound:
    """What :func:`rate_bound` found (bits over the sequence, and the placements that reach
    each bound)."""

    strict_bits: float
    rounded_bits: float
    coder_bits: float
    seconds: float
    strict_intra: list[int]
    rounded_intra: list[int]
    coder_intra: list[int]

    @property
    def strict_kbps(self) -> float:
        return self.strict_bits / self.seconds / 1000.0

    @property
    def rounded_kbps(self) -> float:
        return self.rounded_bits / self.seconds / 1000.0

    @property
    def coder_kbps(self) -> float:
        return self.coder_bits / self.seconds / 1000.0


@numba.njit(cache=True)
def _lg2_rising(m, n):
    return (math.lgamma(m + n) - math.lgamma(m)) / _LN2


@numba.njit(cache=True)
def _lg2_fact(c):
    return math.lgamma(c + 1.0) / _LN2


@numba.njit(cache=True)
def _rng(v, q):
    """The range (levels) of the tightest 5-bit code holding ``v >= 0`` levels (§3.4)."""
    return -(-v * q // 60) * 60 // q


@numba.njit(cache=True)
def _ins(a, b, lo, hi, kind, flags, active):
    """Which tracks a period ``[a, b)`` must code. Left out, a track shows the value it had
    at ``a - 1`` (0 before it was ever sent), a level of that frame's window (all our
    values lie on the lattice of fap_quant ``q``): so it may be left out only if one level
    lies in the windows of ``a - 1 .. b - 1`` (from frame 0: level 0 in those of
    ``0 .. b - 1``; ``a - 1`` left out of the input mask: those of ``a .. b - 1``). FAP 1 /
    FAP 2 (``kind`` 1 / 2) as a whole, flags unchanged too, and always in the first
    period."""
    k = lo.shape[1]
    inn = np.zeros(k, dtype=np.bool_)
    grp = np.zeros(3, dtype=np.bool_)
    for j in range(k):
        if not active[a, j]:
            continue
        first = a - 1 if a > 0 and active[a - 1, j] else a
        top = hi[first, j] if a > 0 else 0
        bot = lo[first, j] if a > 0 else 0
        for t in range(first, b):
            top = min(top, hi[t, j])
            bot = max(bot, lo[t, j])
        if bot > top or (a == 0 and kind[j] > 0):
            if kind[j] == 0:
                inn[j] = True
            else:
                grp[kind[j]] = True
    for t in range(max(a, 1), b):
        if flags[t, 0] != flags[t - 1, 0]:
            grp[1] = True
        if flags[t, 1] != flags[t - 1, 1] or flags[t, 2] != flags[t - 1, 2]:
            grp[2] = True
    for g in (1, 2):
        grp[g] &= active[a, NUM_LOW + 3 * (g - 1)]
    for j in range(k):
        if active[a, j] and kind[j] > 0:
            inn[j] = grp[kind[j]]
    return inn, grp


@numba.njit(cache=True)
def _coded(a, b, lo, hi, inn, grp, flags):
    """The fewest coded P frames of ``[a, b)`` (greedy: hold while every coded track's
    windows since the last coded frame share a level, which is optimal for runs with this
    hereditary property) and the definite frames (a coded track's window shares no level
    with the frame before's, or a flag of a coded group changes)."""
    k = lo.shape[1]
    hlo = lo[a].copy()
    hhi = hi[a].copy()
    coded = np.zeros(b - a, dtype=np.bool_)
    definite = np.zeros(b - a, dtype=np.bool_)
    for t in range(a + 1, b):
        need = ((grp[1] and flags[t, 0] != flags[t - 1, 0])
                or (grp[2] and (flags[t, 1] != flags[t - 1, 1] or flags[t, 2] != flags[t - 1, 2])))
        sure = need
        for j in range(k):
            if inn[j]:
                if max(hlo[j], lo[t, j]) > min(hhi[j], hi[t, j]):
                    need = True
                if lo[t, j] > hi[t - 1, j] or hi[t, j] < lo[t - 1, j]:
                    sure = True
        coded[t - a] = need
        definite[t - a] = sure
        for j in range(k):
            if need:
                hlo[j] = lo[t, j]
                hhi[j] = hi[t, j]
            else:
                hlo[j] = max(hlo[j], lo[t, j])
                hhi[j] = min(hhi[j], hi[t, j])
    return coded, definite


@numba.njit(cache=True)
def _intra_level(lo, hi):
    """The level of a window whose tightest I range is smallest (nearest 0)."""
    if lo <= 0 <= hi:
        return 0
    return lo if lo > 0 else hi


@numba.njit(cache=True)
def _model_strict(sym, free_lo, free_hi, m, off):
    """Lower bound of the bits of fixed symbols ``sym`` and free symbols (candidate
    intervals ``free_lo..free_hi``) from a uniform adaptive model of ``m`` symbols."""
    n = sym.shape[0]
    counts = np.zeros(2 * off + 1)
    for s in sym:
        counts[s + off] += 1
    total = _lg2_rising(m, n)
    for c in counts:
        if c > 1:
            total -= _lg2_fact(c)
    nf = free_lo.shape[0]
    for i in range(nf):
        best = 0.0
        for s in range(free_lo[i], free_hi[i] + 1):
            if -off <= s <= off:
                best = max(best, counts[s + off])
        total += math.log2((m + n + i) / (best + 1 + i))
    # the coder's truncation: each symbol's interval at most f/T + 2^-14
    total -= (n + nf) * _EPS * (m + n + nf) / _LN2
    return max(total, 0.0)


@numba.njit(cache=True)
def _symbol_bits(f, t):
    return -math.log2(f / t + _EPS)


_Q1, _Q2, _Q3 = 16384, 32768, 49152  # the coder's quarter points (§4.1)


@numba.njit(cache=True)
def _code(low, high, cum_hi, cum_lo, tot):
    """Code the symbol of interval ``[cum_lo, cum_hi)`` of ``tot`` (§4.3): the new
    ``low``, ``high`` and the renormalisations (each one bit of output)."""
    r = high - low + 1
    high = low + r * cum_hi // tot - 1
    low = low + r * cum_lo // tot
    steps = 0
    while True:
        if high < _Q2:
            pass
        elif low >= _Q2:
            low -= _Q2
            high -= _Q2
        elif low >= _Q1 and high < _Q3:
            low -= _Q1
            high -= _Q1
        else:
            break
        low = 2 * low
        high = 2 * high + 1
        steps += 1
    return low, high, steps


@numba.njit(cache=True)
def _segment(c, rounded):
    """Bits of a segment of symbol information ``c``: one per renormalisation (more than
    ``c - 2``) plus the 2-bit flush, an integer (rounded) or just ``max(2, c)``."""
    return max(2.0, math.floor(c) + 1.0) if rounded else max(2.0, c)


@numba.njit(cache=True)
def _uniform_bits(idx, sizes):
    """Bits of one segment of uniform (I) symbols ``idx`` of models of ``sizes`` written by
    the coder: its renormalisations plus the 2-bit flush."""
    low, high, bits = 0, 65535, 2
    for i in range(idx.shape[0]):
        low, high, steps = _code(low, high, sizes[i] - idx[i], sizes[i] - idx[i] - 1, sizes[i])
        bits += steps
    return float(bits)


@numba.njit(cache=True)
def _p_bits(sym, nrows, inn, kind, grp, size, p_lo, psize):
    """The coder's bits of the P segments of ``nrows`` frames (symbols ``sym[track, row]``,
    levels; model ``size`` with ``p_lo`` levels below 0 for a low-level track, symmetric for
    the viseme/expression fields), each adaptive model uniform at the start (§4.5)."""
    k = sym.shape[0]
    base = np.zeros(k, dtype=np.int64)
    for j in range(k):
        base[j] = p_lo[j] if kind[j] == 0 else (psize[j] - 1) // 2
    # counts added to the uniform models, by symbol index (a few distinct ones per track)
    used = np.zeros((k, nrows), dtype=np.int64)
    nused = np.zeros(k, dtype=np.int64)
    extra = np.zeros((k, nrows), dtype=np.int64)
    total = 0.0
    for r in range(nrows):
        for g in range(3):
            if not (g == 0 or grp[g]):
                continue
            low, high, bits = 0, 65535, 2
            for j in range(k):
                if not inn[j] or kind[j] != g:
                    continue
                s = sym[j, r] + base[j]
                below = s  # uniform counts of the symbols before s, plus the added ones
                here = 1
                slot = -1
                for u in range(nused[j]):
                    if used[j, u] < s:
                        below += extra[j, u]
                    elif used[j, u] == s:
                        here += extra[j, u]
                        slot = u
                tot = size[j] + r
                # descending cumulative counts (§4.2): cum[s] = tot - below
                low, high, steps = _code(low, high, tot - below, tot - below - here, tot)
                bits += steps
                if slot < 0:
                    slot = nused[j]
                    used[j, slot] = s
                    nused[j] += 1
                extra[j, slot] += 1
            total += bits
    return total


@numba.njit(cache=True)
def _period(a, b, lo, hi, kind, flags, active, psize, isize, pdef_hi,
            pdef_lo, idef_hi, idef_lo, q, group_of, group_size, off, mode, n):
    """Bound of the bits of intra period ``[a, b)``: ``mode`` 0 the strict bound, 1 the
    per-segment bound on the fewest coded frames, 2 the coder's own bits for those frames'
    symbols; see the module docstring."""
    rounded = mode > 0
    k = lo.shape[1]
    inn, grp = _ins(a, b, lo, hi, kind, flags, active)
    coded, definite = _coded(a, b, lo, hi, inn, grp, flags)
    rows = np.flatnonzero(coded) + a
    nrows = rows.shape[0]
    # the intra frame: header, partial masks (strict: a group could be filled with FAPs
    # that cost nothing, except at an access point: 5 bits of table each at least)
    bits = float(INTRA_FIXED)
    at_access = START_CODE if a > 0 else 0.0  # and below: the strict mask bits
    in_group = np.zeros(group_size.shape[0], dtype=np.int64)
    act_group = np.zeros(group_size.shape[0], dtype=np.int64)
    for j in range(k):
        if active[a, j] and (kind[j] == 0 or j == NUM_LOW or j == NUM_LOW + 3):
            act_group[group_of[j]] += 1
            in_group[group_of[j]] += inn[j]
    nlow = 0
    for j in range(NUM_LOW):
        nlow += inn[j]
    for g in range(group_size.shape[0]):
        if 0 < in_group[g] < group_size[g]:
            if rounded or g == 0:
                bits += group_size[g]  # FAP 2 in the mask would cost its I symbols (> 2)
            else:
                at_access += min(group_size[g], TABLE_CODE * (group_size[g] - in_group[g]))
            # elsewhere the group could be filled with FAPs that cost nothing
    # chosen levels: rounded, greedily along the coded frames; strict: fixed or free
    lev = np.zeros((nrows + 1, k), dtype=np.int64)
    for j in range(k):
        if inn[j]:
            end = (rows[0] if nrows else b) if rounded else a + 1
            wlo, whi = lo[a, j], hi[a, j]
            for u in range(a, end):
                wlo = max(wlo, lo[u, j])
                whi = min(whi, hi[u, j])
            lev[0, j] = _intra_level(wlo, whi)
    counts = np.zeros((k, 2 * off + 1), dtype=np.int64)
    for r in range(nrows):
        end = rows[r + 1] if r + 1 < nrows else b
        for j in range(k):
            if not inn[j]:
                continue
            wlo, whi = lo[rows[r], j], hi[rows[r], j]
            for u in range(rows[r], end):
                wlo = max(wlo, lo[u, j])
                whi = min(whi, hi[u, j])
            pick = wlo
            for v in range(wlo, whi + 1):
                s, p = v - lev[r, j], pick - lev[r, j]
                if counts[j, s + off] > counts[j, p + off] or (
                        counts[j, s + off] == counts[j, p + off] and abs(s) < abs(p)):
                    pick = v
            lev[r + 1, j] = pick
            counts[j, pick - lev[r, j] + off] += 1
    # intra symbols (uniform I models): tight I ranges, or at an access point the
    # defaults or sent tables; one segment per coded group
    ibits = np.zeros(3)
    tight_i = np.zeros((k, 2), dtype=np.int64)
    for j in range(k):
        if inn[j] and kind[j] == 0:
            tight_i[j, 0] = _rng(max(lev[0, j], 0), q)
            tight_i[j, 1] = _rng(max(-lev[0, j], 0), q)
        elif inn[j]:
            ibits[kind[j]] += _symbol_bits(1.0, isize[j])
    for g in (1, 2):
        if grp[g] and mode == 2:
            first = NUM_LOW + 3 * (g - 1)
            last = NUM_LOW + 3 + 4 * (g - 1)
            bits += _uniform_bits(lev[0, first:last].copy(), isize[first:last].copy())
        elif grp[g]:
            bits += _segment(ibits[g], rounded)
    bits += (1 if grp[1] else 0) + (2 if grp[2] else 0)  # raw flag bits
    # per availability of the tightest ranges (bit 0: max side, bit 1: min side; else the
    # defaults): the low-level I segment, and below the P models
    icost = np.zeros(4)
    for combo in range(4):
        total = 0.0
        idx = np.zeros(nlow, dtype=np.int64)
        sizes = np.zeros(nlow, dtype=np.int64)
        i = 0
        for j in range(NUM_LOW):
            if inn[j]:
                top = tight_i[j, 0] if combo & 1 else idef_hi[j]
                bot = tight_i[j, 1] if combo >> 1 else idef_lo[j]
                total += _symbol_bits(1.0, top + bot + 1)
                idx[i] = lev[0, j] + bot
                sizes[i] = top + bot + 1
                i += 1
        icost[combo] = _uniform_bits(idx, sizes) if mode == 2 else _segment(total, rounded)
    # P symbols: rounded, those of the greedy levels; strict, the definite frames' fixed
    # symbols (the free ones bounded, _model_strict)
    nfix = np.zeros(k, dtype=np.int64)
    nfree = np.zeros(k, dtype=np.int64)
    fix = np.zeros((k, b - a), dtype=np.int64)
    flo = np.zeros((k, b - a), dtype=np.int64)
    fhi = np.zeros((k, b - a), dtype=np.int64)
    p_hi = np.zeros(k, dtype=np.int64)
    p_lo = np.zeros(k, dtype=np.int64)
    for j in range(k):
        if not inn[j]:
            continue
        if rounded:
            for r in range(nrows):
                fix[j, r] = lev[r + 1, j] - lev[r, j]
            nfix[j] = nrows
        else:
            for t in range(a + 1, b):
                if not definite[t - a]:
                    continue
                if lo[t - 1, j] == hi[t - 1, j] and lo[t, j] == hi[t, j]:
                    fix[j, nfix[j]] = lo[t, j] - lo[t - 1, j]
                    nfix[j] += 1
                else:
                    flo[j, nfree[j]] = lo[t, j] - hi[t - 1, j]
                    fhi[j, nfree[j]] = hi[t, j] - lo[t - 1, j]
                    nfree[j] += 1
        for i in range(nfix[j]):
            p_hi[j] = max(p_hi[j], fix[j, i])
            p_lo[j] = max(p_lo[j], -fix[j, i])
        p_hi[j] = _rng(p_hi[j], q)
        p_lo[j] = _rng(p_lo[j], q)
    pcost = np.zeros(4)
    size = np.zeros(k, dtype=np.int64)
    below = np.zeros(k, dtype=np.int64)
    for combo in range(4):
        total = 0.0
        for j in range(k):
            if inn[j] and kind[j] == 0:
                top = p_hi[j] if combo & 1 else pdef_hi[j]
                below[j] = p_lo[j] if combo >> 1 else pdef_lo[j]
                size[j] = top + below[j] + 1
            elif inn[j]:
                size[j] = psize[j]
        if mode == 2:
            total += _p_bits(fix, nrows, inn, kind, grp, size, below, psize)
        elif rounded:
            cnt = np.zeros((k, 2 * off + 1), dtype=np.int64)
            for r in range(nrows):
                seg = np.zeros(3)
                for j in range(k):
                    if inn[j]:
                        s = fix[j, r] + off
                        cnt[j, s] += 1
                        seg[kind[j]] += _symbol_bits(cnt[j, s], size[j] + r)
                for g in range(3):
                    if g == 0 or grp[g]:
                        total += _segment(seg[g], True)
        else:
            seg = np.zeros(3)
            for j in range(k):
                if inn[j]:
                    seg[kind[j]] += _model_strict(fix[j, :nfix[j]], flo[j, :nfree[j]],
                                                  fhi[j, :nfree[j]], size[j], off)
            for g in range(3):
                if g == 0 or grp[g]:
                    total += max(2.0 * nrows, seg[g])
        pcost[combo] = total
    bits += nrows * (P_HEADER + (1 if grp[1] else 0) + (2 if grp[2] else 0))
    if rounded:
        # skip counts: a 4-bit nibble per 15 frames skipped after a coded frame
        last = a
        for r in range(nrows + 1):
            nxt = rows[r] if r < nrows else b
            gap = nxt - last - 1
            if gap > 0 and nxt < n:  # frames after the last coded one need no count
                bits += 4 * (gap // 15 + 1)
            last = nxt
    table = (TABLE_MARKERS + TABLE_CODE * nlow) if nlow else np.inf
    return bits, bits + at_access, icost, pcost, table


@numba.njit(cache=True)
def _place(base, icost, pcost, table, n, window, fn, must, kind_at):
    """Shortest path over intra rows with an access point (state column 0) at least every
    ``window`` frame numbers and at the end. Period ``[a, a+d)`` costs ``base[a, d, acc]``
    plus its I and P model costs for the sides (I max, I min, P max, P min: bits of the
    state ``s``) whose tightest ranges are available, i.e. were sent (``table`` bits each)
    at an intra frame since the last access point, where the decoder has the defaults
    (§4.7). State: (row, rows back to the last access point, ``s``). Row ``b`` may start
    a period that is an access point only if ``kind_at[b]`` is 0 or 1, one that is not
    only if it is 0 or 2; every ``must`` row starts one."""
    w = base.shape[1]
    best = np.full((n + 1, w, 16), np.inf)
    back = np.full((n + 1, w, 16), -1, dtype=np.int64)
    best[0, 0, 0] = 0.0
    for a in range(n):
        for j in range(w):
            for s in range(16):
                here = best[a, j, s]
                if here == np.inf:
                    continue
                p = a - j
                for d in range(1, w):
                    b = a + d
                    if b > n or (b < n and fn[b] - fn[p] > window):
                        break
                    if b == n and fn[n - 1] - fn[p] > window:
                        break
                    for send in range(16):
                        if send & s:
                            continue
                        have = s | send
                        sent = (send & 1) + (send >> 1 & 1) + (send >> 2 & 1) + (send >> 3)
                        total = (here + base[a, d, 1 if j == 0 else 0] + icost[a, d, have & 3]
                                 + pcost[a, d, have >> 2] + (sent * table[a, d] if sent else 0.0))
                        code = (a * w + j) * 16 + s
                        if b == n:
                            if total < best[n, 0, 0]:
                                best[n, 0, 0] = total
                                back[n, 0, 0] = code
                            continue
                        if j + d < w and kind_at[b] in (0, 2) and total < best[b, j + d, have]:
                            best[b, j + d, have] = total
                            back[b, j + d, have] = code
                        if kind_at[b] <= 1 and total < best[b, 0, 0]:
                            best[b, 0, 0] = total
                            back[b, 0, 0] = code
                    if b == n or must[b]:
                        break
    return best[n, 0, 0], back


def rate_bound(seq: FapSequence, max_error: float = 1.0, intra_seconds: float = 2.0,
               quant: int = 2, intra: Sequence[int] | None = None,
               access: Sequence[int] | None = None) -> RateBound:
    """Lower bounds (module docstring) of the bits of any predictive FBA stream of ``seq``
    at ``fap_quant`` ``quant`` within ``max_error`` steps, with an access point at least
    every ``intra_seconds``. ``intra`` (rows, 0 first) and ``access`` (rows among them)
    fix the placement instead of searching it: the bound for one encoder's choice.
    Raises :class:`~mpeg4fa.errors.FapRangeError` if the lattice of ``quant`` cannot hold
    the budget."""
    n = len(seq)
    tracks = _Tracks(seq, max_error)
    step, lmax = tracks.lattice(quant)
    # the window of in-budget levels of every track and frame
    lo = np.ceil(np.maximum(tracks.x - tracks.budget, tracks.vmin) / step - 1e-9).astype(np.int64)
    hi = np.floor(np.minimum(tracks.x + tracks.budget, tracks.vmax) / step + 1e-9).astype(np.int64)
    bad = tracks.active & (lo > hi)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise FapRangeError(f"fap_quant {quant} has no level within {max_error} steps of the "
                            f"input at frame {row}", frame=row)
    lo[~tracks.active] = hi[~tracks.active] = 0
    kind = np.zeros(NUM_TRACKS, dtype=np.int64)
    kind[NUM_LOW:NUM_LOW + 3], kind[NUM_LOW + 3:] = 1, 2
    group_of = np.zeros(NUM_TRACKS, dtype=np.int64)
    for j in range(NUM_LOW):
        group_of[j] = int(np.searchsorted(GROUP_BOUNDS, j + 2, side="right")) - 1
    group_size = np.diff(np.array(GROUP_BOUNDS, dtype=np.int64))
    ranges, psize, isize = model_sizes(quant)
    pad = np.zeros(NUM_TRACKS - NUM_LOW, dtype=np.int64)
    pdef_hi = np.concatenate([ranges.p_max[2:], pad])
    pdef_lo = np.concatenate([-ranges.p_min[2:], pad])
    idef_hi = np.concatenate([ranges.i_max[2:], pad])
    idef_lo = np.concatenate([-ranges.i_min[2:], pad])
    off = int(2 * lmax.max()) + 2
    window = int(math.floor(intra_seconds * seq.frame_rate + 1e-9))
    fn = seq.frame_numbers.astype(np.int64)
    must = np.zeros(n + 1, dtype=np.bool_)
    must[1:n] = np.any(seq.mask[1:] != seq.mask[:-1], axis=1)
    kind_at = np.zeros(n + 1, dtype=np.int64)
    if intra is not None:
        kind_at[:] = 3  # no intra frame
        kind_at[np.asarray(intra, dtype=np.int64)] = 2
        kind_at[np.asarray(access if access is not None else [], dtype=np.int64)] = 1
    w = min(window, n) + 1
    fixed = OBJECT_START + END + (0 if seq.frame_rate == DEFAULT_FRAME_RATE else 13)
    out = []
    for mode in (0, 1, 2):
        base = np.full((n, w, 2), np.inf)
        icost = np.zeros((n, w, 4))
        pcost = np.zeros((n, w, 4))
        table = np.zeros((n, w))
        for a in range(n):
            for d in range(1, w):
                b = a + d
                if b > n or (b < n and fn[b] - fn[a] > window):
                    break
                (base[a, d, 0], base[a, d, 1], icost[a, d], pcost[a, d],
                 table[a, d]) = _period(a, b, lo, hi, kind, tracks.flags, tracks.active, psize,
                                        isize, pdef_hi, pdef_lo, idef_hi, idef_lo, quant,
                                        group_of, group_size, off, mode, n)
                if b < n and must[b]:
                    break
        total, back = _place(base, icost, pcost, table, n, window, fn, must, kind_at)
        starts = []
        state = back[n, 0, 0]
        while state >= 0:
            a, rest = divmod(int(state), w * 16)
            starts.append(a)
            state = back[a, rest // 16, rest % 16]
        out.append((total + fixed, starts[::-1]))
    seconds = (fn[-1] - fn[0] + 1) / seq.frame_rate
    return RateBound(out[0][0], out[1][0], out[2][0], seconds, out[0][1], out[1][1], out[2][1])
