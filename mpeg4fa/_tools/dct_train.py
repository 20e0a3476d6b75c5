"""Design of the DCT-mode Huffman tables by training (our tables, not the standard's).

Training material: every third-party ``.fap`` sequence under ``shared/data/fap`` plus
synthetic speech-like motion (:func:`speech_like`), each planned into segments at several
``fap_quant`` values. The symbol counts give optimal length-limited canonical codes
(:func:`mpeg4fa.fap.dct.huffman.limited_lengths`); symbols seen fewer than
:data:`MIN_COUNT` times stay out of the tables and are sent through the escape code.

Run ``python -m mpeg4fa._tools.dct_train [DATA_DIR]`` to rewrite ``mpeg4fa/fap/dct/tables.py``
(``--check`` only compares). The output is deterministic.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from mpeg4fa.fap.dct.huffman import limited_lengths
from mpeg4fa.fap.dct.model import ac_runs, plan_segments
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.sequence import FapSequence

#: fap_quant values the statistics are gathered at.
TRAIN_QUANTS: tuple[int, ...] = (2, 4, 8, 16, 31)
#: A symbol needs this many training occurrences to get its own code.
MIN_COUNT = 4
#: Longest codeword.
MAX_CODE_LENGTH = 16
#: Largest DC-difference magnitude and AC level magnitude with a code of their own; larger
#: ones always go through the escape code (keeps the tables small and not over-fitted).
MAX_DIRECT = 31
#: Width of an escaped AC run (fixed by the syntax, see dct.codec).
ESCAPE_RUN_BITS = 4
#: Intra DC size categories 0..15 cover |level| ≤ 32767.
INTRA_DC_CATEGORIES = 16
_RUNS = 15
#: The lip FAPs the synthetic sequences drive from visemes (jaw, inner and outer lips).
_LIP_FAPS = (3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60)
_EYELIDS = (19, 20, 21, 22)
_HEAD = (48, 49, 50)

TABLES_PY = Path(__file__).resolve().parents[1] / "fap" / "dct" / "tables.py"
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "third_party" / "fap"


def _smooth(targets: np.ndarray, alpha: float) -> np.ndarray:
    """Critically damped second-order follower of a step target (coarticulation-like)."""
    out = np.empty_like(targets, dtype=np.float64)
    pos = targets[0].astype(np.float64)
    vel = np.zeros_like(pos)
    for n, t in enumerate(targets):
        vel = vel + alpha * alpha * (t - pos) - 2 * alpha * vel
        pos = pos + vel
        out[n] = pos
    return out


def speech_like(frames: int, frame_rate: float = 30.0, *, seed: int = 0,
                lips: bool = True) -> FapSequence:
    """Synthetic talking-head motion: visemes with blends (FAP 1), a slowly changing
    expression (FAP 2), blinks (FAPs 19-22), smooth head rotation (48-50) and, if ``lips``,
    jaw and lip FAPs following per-viseme targets. Integer FAPU values."""
    rng = np.random.default_rng(seed)
    seq = FapSequence.empty(frames, frame_rate, name=f"speech_like_{seed}")
    dt = 1.0 / frame_rate
    # visemes of 70-220 ms; around each boundary a smoothstep cross-fade over ±40 ms:
    # select1 is the dominant viseme, select2 the one it fades with (itself outside the
    # fades), blend = 63 × the dominant's weight (a common coarticulation model)
    vis: list[int] = []
    while len(vis) < frames:
        vis += [int(rng.integers(0, 15))] * max(2, int(rng.uniform(0.07, 0.22) * frame_rate))
    vis_arr = np.array(vis[:frames])
    sel1, sel2 = vis_arr.copy(), vis_arr.copy()
    weight = np.ones(frames)
    times = np.arange(frames) * dt
    for c in np.flatnonzero(np.diff(vis_arr)) + 1:
        b = (c - 0.5) * dt
        near = np.abs(times - b) < 0.04
        x = np.clip((times[near] - (b - 0.04)) / 0.08, 0, 1)
        w_next = x * x * (3 - 2 * x)
        nxt = w_next >= 0.5
        sel1[near] = np.where(nxt, vis_arr[c], vis_arr[c - 1])
        sel2[near] = np.where(nxt, vis_arr[c - 1], vis_arr[c])
        weight[near] = np.where(nxt, w_next, 1 - w_next)
    seq.viseme[:, 0], seq.viseme[:, 1] = sel1, sel2
    seq.viseme[:, 2] = np.rint(weight * 63)
    # expression: one of 7, held 2-6 s, intensity easing in and out
    n = 0
    while n < frames:
        dur = int(rng.uniform(2, 6) * frame_rate)
        e, peak = int(rng.integers(0, 7)), int(rng.integers(20, 64))
        ramp = np.sin(np.linspace(0, np.pi, dur)) * peak
        seq.expression[n:n + dur, 0] = e
        seq.expression[n:n + dur, 1] = np.round(ramp[:frames - n])
        n += dur
    # blinks every 2-6 s: close in 2 frames, open in 4
    lids = np.zeros(frames)
    n = int(rng.uniform(0.5, 2) * frame_rate)
    shape = np.array([500, 1000, 1000, 750, 500, 250])
    while n < frames:
        lids[n:n + len(shape)] = shape[:frames - n]
        n += int(rng.uniform(2, 6) * frame_rate)
    lids += rng.normal(0, 3, frames)
    for f in _EYELIDS:
        seq.values[:, f - 1] = np.round(lids * (1.0 if f < 21 else 0.4))
    # head: sum of slow sinusoids, up to ~0.15 rad (AU = 1e-5 rad)
    time = np.arange(frames) * dt
    for f in _HEAD:
        amp, freq, phase = rng.uniform(2000, 15000, 3), rng.uniform(0.05, 0.6, 3), \
            rng.uniform(0, 2 * np.pi, 3)
        head = (amp[:, None] * np.sin(2 * np.pi * freq[:, None] * time + phase[:, None])).sum(0)
        seq.values[:, f - 1] = np.round(head)
    seq.mask[:, [0, 1] + [f - 1 for f in _EYELIDS + _HEAD]] = True
    if lips:
        targets = rng.uniform(-1, 1, (15, len(_LIP_FAPS))) * 300
        targets[:, 0] = np.abs(targets[:, 0]) * 2  # open_jaw is unidirectional
        targets[0] = 0  # silence
        track = _smooth(targets[vis_arr], 0.45)
        for j, f in enumerate(_LIP_FAPS):
            seq.values[:, f - 1] = np.round(track[:, j])
        seq.mask[:, [f - 1 for f in _LIP_FAPS]] = True
    return seq


def training_sequences(data_dir: Path = DEFAULT_DATA) -> list[FapSequence]:
    """The third-party sequences (sorted by path) followed by the synthetic ones."""
    seqs = [read_fap(p) for p in sorted(data_dir.rglob("*.fap"))]
    for seed in range(4):
        seqs.append(speech_like(1800, 30.0, seed=seed, lips=False))
        seqs.append(speech_like(1500, 25.0, seed=100 + seed, lips=True))
    return seqs


def count_symbols(seqs: list[FapSequence]) -> tuple[Counter, Counter, Counter]:
    """Counts of intra DC categories, |DC difference| and AC (run, |level|) / EOB symbols."""
    intra, diff, ac = Counter(), Counter(), Counter()
    for seq in seqs:
        for q in TRAIN_QUANTS:
            previous = None
            for seg in plan_segments(seq, q):
                dc = seg.levels[:, 0]
                # every segment could have been intra: all DC levels train the intra table
                intra.update(int(abs(v)).bit_length() for v in dc)
                if not seg.intra and previous is not None:
                    diff.update(int(abs(d)) for d in dc - previous)
                previous = dc
                for row in seg.levels[:, 1:]:
                    pairs = ac_runs(row)
                    ac.update((r, abs(v)) for r, v in pairs)
                    if not pairs or sum(r + 1 for r, _ in pairs) < _RUNS:
                        ac["EOB"] += 1
    return intra, diff, ac


def design(intra: Counter, diff: Counter, ac: Counter) -> dict[str, tuple[list, list[int]]]:
    """Alphabets and code lengths of the three tables from the symbol counts."""
    intra_syms = list(range(INTRA_DC_CATEGORIES))
    intra_len = limited_lengths([intra[c] + 0.5 for c in intra_syms], MAX_CODE_LENGTH)
    top = 0
    while top < MAX_DIRECT and diff[top + 1] >= MIN_COUNT:
        top += 1
    diff_syms: list = list(range(top + 1))
    escaped = sum(c for m, c in diff.items() if m > top)
    diff_len = limited_lengths([diff[m] + 0.5 for m in diff_syms] + [escaped + 0.5],
                               MAX_CODE_LENGTH)
    pairs = sorted(k for k, c in ac.items()
                   if k != "EOB" and k[1] <= MAX_DIRECT and (c >= MIN_COUNT or k[1] == 1))
    pairs = sorted(set(pairs) | {(r, 1) for r in range(_RUNS)})
    escaped = sum(c for k, c in ac.items() if k != "EOB" and k not in pairs)
    ac_syms: list = ["EOB", "ESC", *pairs]
    ac_len = limited_lengths([ac["EOB"] + 0.5, escaped + 0.5] + [ac[k] + 0.5 for k in pairs],
                             MAX_CODE_LENGTH)
    return {"INTRA_DC": (intra_syms, intra_len), "DC_DIFF": (diff_syms + ["ESC"], diff_len),
            "AC": (ac_syms, ac_len)}


def _literal(symbols: list) -> list[str]:
    names = {"EOB": "END_OF_BLOCK", "ESC": "ESCAPE"}
    return [names[s] if isinstance(s, str) else repr(s) for s in symbols]


def _wrap(items: list[str], indent: str = " " * 8) -> str:
    out, line = [], indent
    for item in items:
        piece = item + ", "
        if len(line) + len(piece) > 97:
            out.append(line.rstrip())
            line = indent
        line += piece
    out.append(line.rstrip())
    return "\n".join(out)


def render_module(tables: dict[str, tuple[list, list[int]]], n_sequences: int) -> str:
    """The source of ``dct/tables.py`` for the designed ``tables``."""
    parts = [f'''"""Huffman tables of the *mpeg4fa DCT profile* (FAP DCT mode, coding_type 1).

OUR DESIGN, NOT THE STANDARD'S: the MPEG-4 DCT-mode tables are NOT FOUND (facts §5). These
were trained by ``python -m mpeg4fa._tools.dct_train`` on {n_sequences} sequences (the third-party
``.fap`` files and synthetic speech-like motion) at fap_quant {TRAIN_QUANTS}. Generated file:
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
ESCAPE_RUN_BITS = {ESCAPE_RUN_BITS}
''']
    docs = {"INTRA_DC": "Intra DC size categories: category c is followed by c mantissa bits.",
            "DC_DIFF": "Inter DC difference magnitudes (a sign bit follows a non-zero one).",
            "AC": "AC (run, |level|) pairs (a sign bit follows), END_OF_BLOCK and ESCAPE."}
    for name in ("INTRA_DC", "DC_DIFF", "AC"):
        syms, lengths = tables[name]
        parts.append(f"""
#: {docs[name]}
{name} = HuffmanCode(
    "{name}",
    (
{_wrap(_literal(syms))}
    ),
    (
{_wrap([str(n) for n in lengths])}
    ),
)
""")
    return "".join(parts)


def tables_markdown() -> str:
    """The published tables (``dct/tables.py``) and the inverse-transform matrix as the
    markdown of ``docs/formats/fap-dct.md`` between its ``BEGIN tables``/``END tables``
    markers."""
    from mpeg4fa.fap.dct import tables as dct_tables
    from mpeg4fa.fap.dct.transform import INT_BASIS

    def name(sym) -> str:
        if isinstance(sym, tuple):
            return f"({sym[0]}, {sym[1]})"
        return {"EOB": "EOB", "ESC": "ESC"}.get(sym, str(sym))

    parts = []
    for title, table, what in (
            ("INTRA_DC", dct_tables.INTRA_DC, "size category c"),
            ("DC_DIFF", dct_tables.DC_DIFF, "abs(DC difference)"),
            ("AC", dct_tables.AC, "(run, abs(level))")):
        rows = table.table_rows()
        lines = [f"#### {title} ({len(rows)} codes)", "", f"| {what} | bits | codeword |",
                 "|---|---|---|"]
        lines += [f"| {name(sym)} | {n} | `{code}` |" for sym, n, code in rows]
        parts.append("\n".join(lines))
    basis = ["#### INT_BASIS (row k = coefficient, column n = frame)", "", "```"]
    basis += [" ".join(f"{v:6d}" for v in row) for row in INT_BASIS]
    basis.append("```")
    parts.append("\n".join(basis))
    return "\n\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="?", type=Path, default=DEFAULT_DATA,
                        help="folder of third-party .fap files (default: shared/data/fap)")
    parser.add_argument("--check", action="store_true",
                        help="only report whether dct/tables.py matches the training")
    parser.add_argument("--markdown", action="store_true",
                        help="print the published tables as markdown and stop")
    args = parser.parse_args(argv)
    if args.markdown:
        print(tables_markdown())
        return 0
    seqs = training_sequences(args.data)
    source = render_module(design(*count_symbols(seqs)), len(seqs))
    if args.check:
        same = TABLES_PY.exists() and TABLES_PY.read_text() == source
        print("dct/tables.py is up to date" if same else "dct/tables.py differs from training")
        return 0 if same else 1
    TABLES_PY.write_text(source)
    print(f"wrote {TABLES_PY}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
