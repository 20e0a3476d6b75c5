"""Huffman tables of the *mpeg4fa DCT profile* (FAP DCT mode, coding_type 1).

OUR DESIGN, NOT THE STANDARD'S: the MPEG-4 DCT-mode tables are NOT FOUND (facts §5). These
were trained by ``python -m mpeg4fa._tools.dct_train`` on 24 sequences (the third-party
``.fap`` files and synthetic speech-like motion) at fap_quant (2, 4, 8, 16, 31). Generated file:
edit the trainer, not this file. Replacing this one module with the standard's tables (same
names) switches the codec to them; the syntax is in ``docs/formats/fap-dct.md``.

Codewords are canonical (see ``dct.huffman``): each table is its symbols and code lengths.
"""

from mpeg4fa.fap.dct.huffman import HuffmanCode

__all__ = ["AC", "DC_DIFF", "END_OF_BLOCK", "ESCAPE", "ESCAPE_RUN_BITS", "INTRA_DC"]

#: AC symbol ending a track's coefficients.
END_OF_BLOCK = "EOB"
#: Escape symbol: a DC difference or AC (run, level) outside the table follows, its value
#: size coded (an INTRA_DC category and its mantissa bits).
ESCAPE = "ESC"
#: Width of an escaped AC run.
ESCAPE_RUN_BITS = 4

#: Intra DC size categories: category c is followed by c mantissa bits.
INTRA_DC = HuffmanCode(
    "INTRA_DC",
    (
        0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15,
    ),
    (
        2, 4, 4, 3, 3, 3, 3, 4, 5, 6, 7, 10, 10, 9, 9, 9,
    ),
)

#: Inter DC difference magnitudes (a sign bit follows a non-zero one).
DC_DIFF = HuffmanCode(
    "DC_DIFF",
    (
        0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
        24, 25, 26, 27, 28, 29, 30, 31, ESCAPE,
    ),
    (
        2, 4, 4, 5, 5, 5, 5, 5, 6, 6, 6, 6, 6, 6, 6, 7, 7, 7, 7, 7, 7, 7, 7, 7, 7, 7, 8, 8, 8,
        8, 8, 8, 2,
    ),
)

#: AC (run, |level|) pairs (a sign bit follows), END_OF_BLOCK and ESCAPE.
AC = HuffmanCode(
    "AC",
    (
        END_OF_BLOCK, ESCAPE, (0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (0, 6), (0, 7), (0, 8),
        (0, 9), (0, 10), (0, 11), (0, 12), (0, 13), (0, 14), (0, 15), (0, 16), (0, 17), (0, 18),
        (0, 19), (0, 20), (0, 21), (0, 22), (0, 23), (0, 24), (0, 25), (0, 26), (0, 27),
        (0, 28), (0, 29), (0, 30), (0, 31), (1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (1, 6),
        (1, 7), (1, 8), (1, 9), (1, 10), (1, 11), (1, 12), (1, 13), (1, 14), (1, 15), (1, 16),
        (1, 17), (1, 18), (1, 19), (1, 20), (1, 21), (1, 22), (1, 23), (1, 24), (1, 25),
        (1, 26), (1, 27), (1, 28), (1, 29), (1, 30), (1, 31), (2, 1), (2, 2), (2, 3), (2, 4),
        (2, 5), (2, 6), (2, 7), (2, 8), (2, 9), (2, 10), (2, 11), (2, 12), (2, 13), (3, 1),
        (3, 2), (3, 3), (3, 4), (3, 5), (3, 6), (3, 7), (3, 8), (4, 1), (4, 2), (4, 3), (4, 4),
        (5, 1), (5, 2), (6, 1), (6, 2), (7, 1), (7, 2), (7, 4), (7, 7), (7, 15), (8, 1), (9, 1),
        (10, 1), (11, 1), (12, 1), (13, 1), (14, 1),
    ),
    (
        4, 4, 2, 3, 4, 4, 5, 5, 6, 6, 6, 6, 6, 7, 7, 7, 7, 7, 7, 7, 7, 8, 8, 8, 8, 8, 8, 8, 8,
        9, 9, 9, 9, 4, 6, 7, 8, 9, 10, 10, 10, 11, 12, 12, 12, 13, 13, 13, 13, 14, 14, 14, 14,
        14, 14, 15, 15, 15, 16, 15, 16, 15, 15, 16, 6, 9, 11, 12, 13, 14, 14, 15, 16, 16, 16,
        16, 16, 7, 11, 13, 15, 16, 16, 16, 16, 8, 13, 15, 16, 9, 14, 10, 16, 11, 16, 16, 16, 16,
        12, 12, 13, 13, 13, 14, 14,
    ),
)
