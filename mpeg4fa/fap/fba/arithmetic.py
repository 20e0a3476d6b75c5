"""The FBA adaptive arithmetic coder: 16-bit registers, descending cumulative tables.

Facts: ``mpeg4-fba-facts.md`` §4.1–§4.5 (coder and model update), §3.7 (the 22-zero marker
stuffing) and §3.6 (the decoder's 14-bit look-ahead). Python code drives it through
:class:`ModelSet` and the ``encode_segment`` / ``decode_segment`` kernels, which run as
plain Python on short streams and compiled by numba past :data:`SWITCH`'s threshold
(:mod:`mpeg4fa._kernels`).

Models. A model with ``n`` symbols is the slice ``cum[off : off + n + 1]`` of one flat
``int32`` array: ``cum[off + n] = 0`` and ``cum[off + k]`` is the sum of the frequencies of
symbols ``k .. n-1``, so ``cum[off]`` is the total and symbol ``s`` owns the interval
``[cum[off+s+1], cum[off+s])`` (§4.2). Frequencies are never stored: ``freq[k] = cum[k] -
cum[k+1]``.

Bit buffers. The encoder writes one bit per ``uint8`` element of a growable array (packed
to bytes once at the end); the decoder reads MSB-first from packed bytes. Both sides count
positions in raw bits, stuffing bits included, so the decoder's 14-bit rewind is exact.
"""

from __future__ import annotations

import numpy as np

from mpeg4fa._kernels import COMPILED, KernelSwitch, kernel
from mpeg4fa.errors import ParameterError

__all__ = ["ERR_STUFFING", "ERR_SYMBOL", "LOOKAHEAD_BITS", "MAX_FREQUENCY", "OK", "Q1", "Q2", "Q3",
           "SWITCH", "TOP", "ZERO_RUN_LIMIT", "ModelSet", "decode_segment", "encode_segment",
           "segment_capacity"]

TOP = 65535
Q1 = 16384
Q2 = 32768
Q3 = 49152
MAX_FREQUENCY = 16383
#: Bits the decoder has read beyond the end of a segment when its last symbol is decoded
#: (it preloads 16 bits; the encoder's flush emits at least 2): §3.6 ``adjust_bits``.
LOOKAHEAD_BITS = 14
#: After this many coder zeros a stuffing ``1`` is inserted (§3.7).
ZERO_RUN_LIMIT = 22

# Decoder status codes returned by the kernels (0 = fine).
OK = 0
ERR_STUFFING = 1  # a 0 where the 22-zero rule demands a stuffing 1 (V-DEC aborts here)
ERR_SYMBOL = 2  # the code value points outside the model (corrupt data)

#: Plain Python codes the first symbols of a process, numba the rest (decoding and coding
#: share the count). Chosen by measurement: ``benchmarks/startup.py --kernels`` (the
#: break-even of numba's import against plain Python's cost per symbol).
SWITCH = KernelSwitch("arithmetic coder", "symbols", threshold=120_000)


# -- models -----------------------------------------------------------------------------

class ModelSet:
    """A set of uniform adaptive models, one per id, built from symbol counts (§4.5).

    ``sizes[m]`` is the number of symbols of model ``m`` (0 = unused model). All models are
    rebuilt uniform by :meth:`reset` — the FBA coder does that at every intra frame.
    """

    __slots__ = ("cum", "nsym", "off")

    def __init__(self, sizes: np.ndarray) -> None:
        self.nsym = np.asarray(sizes, dtype=np.int64).copy()
        if np.any(self.nsym < 0):
            raise ParameterError("model sizes must be >= 0")
        self.off = np.zeros(self.nsym.shape[0], dtype=np.int64)
        if self.nsym.shape[0] > 1:
            np.cumsum(self.nsym[:-1] + 1, out=self.off[1:])
        # uniform: cum[off + k] = n - k (every frequency 1)
        starts = np.repeat(self.off, self.nsym + 1)
        sizes = np.repeat(self.nsym, self.nsym + 1)
        self.cum = (sizes - (np.arange(starts.shape[0]) - starts)).astype(np.int32)

    def copy(self) -> ModelSet:
        other = ModelSet.__new__(ModelSet)
        other.cum, other.nsym, other.off = self.cum.copy(), self.nsym.copy(), self.off.copy()
        return other

    def table(self, model: int) -> np.ndarray:
        """The cumulative table of ``model`` (a view, ``n + 1`` entries)."""
        base = self.off[model]
        return self.cum[base:base + self.nsym[model] + 1]


@kernel
def _update(cum: np.ndarray, base: int, n: int, s: int) -> None:
    """Adaptive update after coding symbol ``s`` (§4.5): halve at the limit, then count."""
    if cum[base] == MAX_FREQUENCY:
        total = 0
        old_next = 0  # the old cum[k + 1] (cum[k + 1] itself is already rewritten)
        for k in range(n - 1, -1, -1):
            old = int(cum[base + k])
            total += (old - old_next + 1) // 2
            old_next = old
            cum[base + k] = total
        cum[base + n] = 0
    if COMPILED:
        for k in range(s + 1):
            cum[base + k] += 1
    else:  # one vectorised add: 2-3 times faster in plain Python, a view too many in numba
        cum[base:base + s + 1] += 1


# -- encoder ----------------------------------------------------------------------------

@kernel(inline=True)
def _put_coder_bit(bits: np.ndarray, pos: int, zerorun: int, bit: int):
    """Append one coder bit through the 22-zero stuffing filter (§3.7); (pos, zerorun)."""
    if zerorun == ZERO_RUN_LIMIT:
        bits[pos] = 1
        pos += 1
        zerorun = 0
    bits[pos] = bit
    pos += 1
    return pos, (0 if bit else zerorun + 1)


@kernel(inline=True)
def _put_with_pending(bits: np.ndarray, pos: int, zerorun: int, pending: int, bit: int):
    """A bit followed by the deferred opposite bits (V-ENC ``bit_opp_bits``)."""
    pos, zerorun = _put_coder_bit(bits, pos, zerorun, bit)
    for _ in range(pending):
        pos, zerorun = _put_coder_bit(bits, pos, zerorun, 1 - bit)
    return pos, zerorun


@kernel
def encode_segment(bits: np.ndarray, pos: int, cum: np.ndarray, off: np.ndarray,
                   nsym: np.ndarray, models: np.ndarray, symbols: np.ndarray,
                   adapt: bool) -> int:
    """Code ``symbols[i]`` with model ``models[i]`` as one segment, then flush (§4.3).

    Writes bits from ``bits[pos]`` on (the caller guarantees room, see
    :func:`segment_capacity`) and returns the new position. Returns ``-1 - i`` if symbol
    ``i`` is outside its model (nothing useful is written then). With ``adapt`` the models
    are updated after each symbol (§4.5).
    """
    low = 0
    high = TOP
    pending = 0
    zerorun = 0
    for i in range(symbols.shape[0]):
        m = int(models[i])
        s = int(symbols[i])
        n = int(nsym[m])
        if s < 0 or s >= n:
            return -1 - i
        base = int(off[m])
        length = high - low + 1
        total = int(cum[base])
        high = low - 1 + (length * int(cum[base + s])) // total
        low = low + (length * int(cum[base + s + 1])) // total
        while True:
            if high < Q2:
                pos, zerorun = _put_with_pending(bits, pos, zerorun, pending, 0)
                pending = 0
            elif low >= Q2:
                pos, zerorun = _put_with_pending(bits, pos, zerorun, pending, 1)
                pending = 0
                low -= Q2
                high -= Q2
            elif low >= Q1 and high < Q3:
                pending += 1
                low -= Q1
                high -= Q1
            else:
                break
            low = 2 * low
            high = 2 * high + 1
        if adapt:
            _update(cum, base, n, s)
    # encoder_flush: one more pending bit, then the bit selecting the quarter of low.
    pos, zerorun = _put_with_pending(bits, pos, zerorun, pending + 1, 0 if low < Q1 else 1)
    return pos


def segment_capacity(n_symbols: int) -> int:
    """An upper bound of the bits one segment of ``n_symbols`` can produce.

    Each symbol narrows the interval by at most ``MAX_FREQUENCY`` (< 2^14), so it costs at
    most 15 bits; stuffing adds one bit per 22; the flush at most 2 plus pending bits.
    """
    return 2 * (16 * n_symbols + 8) + 16


# -- decoder ----------------------------------------------------------------------------
# The decoder keeps its registers in locals (a state array would cost a memory round trip
# per bit); helpers return updated tuples and are inlined.

@kernel(inline=True)
def _get_coder_bit(buf: np.ndarray, nbits: int, pos: int, zerorun: int):
    """One bit through the stuffing filter (§3.7, V-DEC ``bit_out_psc_layer``).

    Returns (bit, pos, zerorun, stuffing_error). Bits past the end of the data read as 0
    without the stuffing check: only the look-ahead of a last segment gets there, and
    look-ahead bits never change a decoded symbol.
    """
    bit = 0
    if pos < nbits:
        bit = (int(buf[pos >> 3]) >> (7 - (pos & 7))) & 1
    pos += 1
    bad = False
    if zerorun == ZERO_RUN_LIMIT:
        bad = bit == 0 and pos <= nbits
        bit = 0
        if pos < nbits:
            bit = (int(buf[pos >> 3]) >> (7 - (pos & 7))) & 1
        pos += 1
        zerorun = 1 if bit == 0 else 0
    elif bit == 0:
        zerorun += 1
    else:
        zerorun = 0
    return bit, pos, zerorun, bad


@kernel
def decode_segment(buf: np.ndarray, nbits: int, pos: int, cum: np.ndarray, off: np.ndarray,
                   nsym: np.ndarray, models: np.ndarray, adapt: bool,
                   out: np.ndarray) -> tuple[int, int]:
    """Decode one segment: symbol ``i`` with model ``models[i]`` into ``out[i]`` (§4.4).

    Starts with a fresh coder at bit ``pos`` (16 bits preloaded), updates the models when
    ``adapt``. Returns ``(new_pos, status)``; ``new_pos`` is after the 14-bit rewind (§3.6),
    i.e. the first bit after the segment.
    """
    low = 0
    high = TOP
    zerorun = 0
    code = 0
    for _ in range(16):
        bit, pos, zerorun, bad = _get_coder_bit(buf, nbits, pos, zerorun)
        if bad:
            return pos, ERR_STUFFING
        code = 2 * code + bit
    for i in range(models.shape[0]):
        m = int(models[i])
        base = int(off[m])
        n = int(nsym[m])
        length = high - low + 1
        total = int(cum[base])
        t = ((code - low + 1) * total - 1) // length
        if t < 0 or t >= total:
            # the code value left [low, high]: only corrupt data gets here
            return pos, ERR_SYMBOL
        # smallest k >= 1 with cum[k] <= t (cum strictly decreasing: all freqs >= 1)
        lo = 1
        hi = n
        while lo < hi:
            mid = (lo + hi) >> 1
            if cum[base + mid] <= t:
                hi = mid
            else:
                lo = mid + 1
        s = lo - 1
        high = low - 1 + (length * int(cum[base + s])) // total
        low = low + (length * int(cum[base + s + 1])) // total
        while True:
            if high < Q2:
                pass
            elif low >= Q2:
                code -= Q2
                low -= Q2
                high -= Q2
            elif low >= Q1 and high < Q3:
                code -= Q1
                low -= Q1
                high -= Q1
            else:
                break
            low = 2 * low
            high = 2 * high + 1
            bit, pos, zerorun, bad = _get_coder_bit(buf, nbits, pos, zerorun)
            if bad:
                return pos, ERR_STUFFING
            code = 2 * code + bit
        out[i] = s
        if adapt:
            _update(cum, base, n, s)
    return pos - LOOKAHEAD_BITS, OK
