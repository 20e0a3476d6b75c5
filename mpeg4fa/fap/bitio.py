"""Bit-level I/O for the FBA bitstream: MSB-first reader and writer, start-code helpers,
and the 22-zero marker-stuffing filter as reusable classes.

Facts: ``mpeg4-fba-facts.md`` §1.3 (``next_start_code`` stuffing, ``nextbits_bytealigned``)
and §3.7 (stuffing). Fixed-length fields go through :class:`BitWriter` / :class:`BitReader`
directly; bits produced by an entropy coder go through :class:`StuffingWriter` /
:class:`StuffingReader` (the arithmetic coder has its own kernel copy of the same rule in
:mod:`mpeg4fa.fap.fba.arithmetic`).

The reader is ours rather than ``bitstring``: the decoder reads a handful of fields per
frame from Python and hands the byte buffer to kernels for the coded segments, so it
needs a plain ``uint8`` array and an integer bit position (numbers in ``docs/benchmarks.md``).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.errors import BitReadError, ParameterError

__all__ = ["ZERO_RUN_LIMIT", "BitReader", "BitWriter", "StuffingReader", "StuffingWriter"]

#: After this many entropy-coded zeros a stuffing ``1`` follows (§3.7).
ZERO_RUN_LIMIT = 22


class BitWriter:
    """Append-only MSB-first bit buffer (one bit per ``uint8`` element until packed)."""

    __slots__ = ("bits", "pos")

    def __init__(self, capacity: int = 4096) -> None:
        self.bits = np.zeros(max(capacity, 64), dtype=np.uint8)
        self.pos = 0

    def reserve(self, extra: int) -> np.ndarray:
        """Make room for ``extra`` more bits; returns the (possibly new) bit array."""
        need = self.pos + extra
        if need > self.bits.shape[0]:
            grown = np.zeros(max(need, 2 * self.bits.shape[0]), dtype=np.uint8)
            grown[:self.pos] = self.bits[:self.pos]
            self.bits = grown
        return self.bits

    def write(self, nbits: int, value: int) -> None:
        """Append the ``nbits`` low bits of ``value``, MSB first."""
        if nbits <= 0:
            return
        if value < 0 or value >> nbits:
            raise ParameterError(f"value {value} does not fit in {nbits} bits")
        self.reserve(nbits)
        shifts = np.arange(nbits - 1, -1, -1, dtype=np.int64)
        self.bits[self.pos:self.pos + nbits] = (value >> shifts) & 1
        self.pos += nbits

    def write_flag(self, flag: bool | int) -> None:
        self.reserve(1)
        self.bits[self.pos] = 1 if flag else 0
        self.pos += 1

    def write_bits(self, bits: np.ndarray) -> None:
        """Append an array of 0/1 values."""
        self.reserve(bits.shape[0])
        self.bits[self.pos:self.pos + bits.shape[0]] = bits
        self.pos += bits.shape[0]

    @property
    def free_in_byte(self) -> int:
        """Bits still free in the current byte: 8 when byte aligned (V-ENC ``outcnt``)."""
        return 8 - (self.pos & 7)

    def next_start_code(self) -> None:
        """Stuff to the next byte boundary (§1.3): ``0`` then ``1``s, or ``0x7F`` if aligned."""
        r = self.free_in_byte
        self.write(r, (1 << (r - 1)) - 1)

    def to_bytes(self) -> bytes:
        """The bits packed MSB first; a partial last byte is padded with zeros."""
        return np.packbits(self.bits[:self.pos]).tobytes()


class BitReader:
    """MSB-first reader over immutable bytes with a settable bit position."""

    __slots__ = ("buf", "data", "nbits", "pos")

    def __init__(self, data: bytes | bytearray | memoryview, pos: int = 0) -> None:
        self.data = bytes(data)
        self.buf = np.frombuffer(self.data, dtype=np.uint8)
        self.nbits = 8 * len(self.data)
        self.pos = pos

    @property
    def remaining(self) -> int:
        return self.nbits - self.pos

    def peek(self, nbits: int, at: int | None = None) -> int:
        """The ``nbits`` bits at ``at`` (default: the current position) without consuming."""
        start = self.pos if at is None else at
        end = start + nbits
        if start < 0 or end > self.nbits:
            raise BitReadError(f"{nbits}-bit read past the end of the data ({self.nbits} bits)",
                               bit_offset=start)
        if nbits == 0:
            return 0
        first, last = start >> 3, (end + 7) >> 3
        value = int.from_bytes(self.data[first:last], "big")
        return (value >> (8 * last - end)) & ((1 << nbits) - 1)

    def read(self, nbits: int) -> int:
        value = self.peek(nbits)
        self.pos += nbits
        return value

    def read_flag(self) -> bool:
        return bool(self.read(1))

    def read_bits(self, nbits: int) -> np.ndarray:
        """The next ``nbits`` bits as a ``uint8`` array of 0/1 (consumed)."""
        start, end = self.pos, self.pos + nbits
        if end > self.nbits:
            raise BitReadError(f"{nbits}-bit read past the end of the data ({self.nbits} bits)",
                               bit_offset=start)
        first = start >> 3
        bits = np.unpackbits(self.buf[first:(end + 7) >> 3])[start - 8 * first:end - 8 * first]
        self.pos = end
        return bits

    def aligned_position(self) -> int:
        """Where ``next_start_code`` stuffing would end: the next byte boundary, or one whole
        byte further when already aligned (V-BUF: the reader assumes the ``0x7F`` byte)."""
        return (self.pos | 7) + 1

    def nextbits_bytealigned(self, nbits: int = 32) -> int | None:
        """The ``nbits`` bits after the stuffing (§1.3), or None if the data ends before."""
        at = self.aligned_position()
        if at + nbits > self.nbits:
            return None
        return self.peek(nbits, at)

    def next_start_code(self) -> None:
        """Consume the stuffing up to :meth:`aligned_position`."""
        self.pos = self.aligned_position()

    def find_start_code(self, codes: tuple[int, ...], start: int) -> int | None:
        """Bit position of the first byte-aligned 32-bit value in ``codes`` at or after bit
        ``start`` (used to resynchronise), or None."""
        byte = (start + 7) >> 3
        while True:
            byte = self.data.find(b"\x00\x00\x01", byte)
            if byte < 0 or byte + 4 > len(self.data):
                return None
            if int.from_bytes(self.data[byte:byte + 4], "big") in codes:
                return 8 * byte
            byte += 1


class StuffingWriter:
    """Writes entropy-coded bits through the 22-zero rule (§3.7, V-ENC ``bit_in_psc_layer``).

    Call :meth:`reset` where the coder restarts (the FBA coder does at every flush).
    """

    __slots__ = ("writer", "zerorun")

    def __init__(self, writer: BitWriter) -> None:
        self.writer = writer
        self.zerorun = 0

    def reset(self) -> None:
        self.zerorun = 0

    def put(self, bit: int) -> None:
        if self.zerorun == ZERO_RUN_LIMIT:
            self.writer.write_flag(1)
            self.zerorun = 0
        self.writer.write_flag(bit)
        self.zerorun = 0 if bit else self.zerorun + 1


class StuffingReader:
    """Reads entropy-coded bits, dropping the stuffing ``1`` after 22 zeros (§3.7)."""

    __slots__ = ("reader", "zerorun")

    def __init__(self, reader: BitReader) -> None:
        self.reader = reader
        self.zerorun = 0

    def reset(self) -> None:
        self.zerorun = 0

    def get(self) -> int:
        bit = self.reader.read(1)
        if self.zerorun == ZERO_RUN_LIMIT:
            if bit == 0:
                raise BitReadError("marker-bit stuffing error (0 after 22 zeros)",
                                   bit_offset=self.reader.pos - 1)
            bit = self.reader.read(1)
            self.zerorun = 1 if bit == 0 else 0
        else:
            self.zerorun = 0 if bit else self.zerorun + 1
        return bit
