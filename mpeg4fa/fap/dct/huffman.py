"""Canonical Huffman codes for the DCT FAP mode: design from counts, encode, decode.

A code is given by its symbols (in table order) and one code length per symbol; codewords
are assigned canonically (shorter codes first, ties in table order, each codeword the
previous one plus one, shifted left when the length grows — the JPEG/DEFLATE rule). So a
table is fully described by its lengths, which is what ``dct/tables.py`` publishes.

Design (:func:`limited_lengths`) is the package-merge algorithm, which gives optimal code
lengths under a maximum length.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

from mpeg4fa.errors import ParameterError

__all__ = ["HuffmanCode", "limited_lengths"]


def limited_lengths(weights: Sequence[float], max_length: int) -> list[int]:
    """Optimal prefix-code lengths for ``weights`` (all > 0) with no length above
    ``max_length`` (package-merge, Larmore & Hirschberg 1990)."""
    n = len(weights)
    if n == 0:
        return []
    if n == 1:
        return [1]
    if (1 << max_length) < n:
        raise ParameterError(f"{n} symbols do not fit in codes of at most {max_length} bits")
    leaves = sorted((w, (i,)) for i, w in enumerate(weights))
    packages: list[tuple[float, tuple[int, ...]]] = list(leaves)
    for _ in range(max_length - 1):
        paired = [(packages[j][0] + packages[j + 1][0], packages[j][1] + packages[j + 1][1])
                  for j in range(0, len(packages) - 1, 2)]
        packages = sorted(leaves + paired, key=lambda p: p[0])
    lengths = [0] * n
    for _, members in packages[:2 * n - 2]:
        for i in members:
            lengths[i] += 1
    return lengths


@dataclass(frozen=True)
class HuffmanCode:
    """A canonical prefix code over ``symbols`` with the given code ``lengths`` (bits)."""

    name: str
    symbols: tuple[Hashable, ...]
    lengths: tuple[int, ...]
    codes: dict = field(init=False, repr=False, compare=False)
    _first: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.symbols) != len(self.lengths):
            raise ParameterError(f"{self.name}: {len(self.symbols)} symbols, "
                             f"{len(self.lengths)} lengths")
        if any(n < 1 for n in self.lengths):
            raise ParameterError(f"{self.name}: every code length must be at least 1")
        if sum(2.0 ** -n for n in self.lengths) > 1.0:
            raise ParameterError(f"{self.name}: lengths violate the Kraft inequality")
        order = sorted(range(len(self.symbols)), key=lambda i: (self.lengths[i], i))
        codes: dict = {}
        ordered = tuple(self.symbols[i] for i in order)
        max_len = max(self.lengths)
        # per length n: (first codeword of length n, rank of its symbol in `ordered`, count)
        first = [[0, 0, 0] for _ in range(max_len + 1)]
        code, prev_len = 0, self.lengths[order[0]]
        for rank, i in enumerate(order):
            n = self.lengths[i]
            code <<= n - prev_len
            prev_len = n
            codes[self.symbols[i]] = (code, n)
            if first[n][2] == 0:
                first[n][0], first[n][1] = code, rank
            first[n][2] += 1
            code += 1
        object.__setattr__(self, "codes", codes)
        object.__setattr__(self, "_first", (tuple(map(tuple, first)), ordered))

    @property
    def max_length(self) -> int:
        return max(self.lengths)

    def code(self, symbol: Hashable) -> tuple[int, int]:
        """``(codeword, length)`` of ``symbol``; KeyError if it is not in the table."""
        return self.codes[symbol]

    def __contains__(self, symbol: Hashable) -> bool:
        return symbol in self.codes

    def decode(self, read_bit: Callable[[], int]) -> Hashable | None:
        """The next symbol, reading one bit at a time with ``read_bit``; None if the bits
        read form no codeword of the table (an incomplete code was hit)."""
        first, ordered = self._first
        code = 0
        for n in range(1, len(first)):
            code = (code << 1) | read_bit()
            start, rank, count = first[n]
            if count and start <= code < start + count:
                return ordered[rank + code - start]
        return None

    def table_rows(self) -> list[tuple[Hashable, int, str]]:
        """``(symbol, length, codeword as a bit string)`` in canonical order (for docs)."""
        rows = sorted(self.codes.items(), key=lambda kv: (kv[1][1], kv[1][0]))
        return [(s, n, format(c, f"0{n}b")) for s, (c, n) in rows]
