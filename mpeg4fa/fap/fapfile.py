"""ASCII FAP files (``.fap``, versions 2.0, 2.1 and 2.2; facts §10.1).

Layout: ``#`` comment lines anywhere; a header line ``<version> <name> <frame rate>
<frame count>``; then per frame a *mask line* of 68 zeros and ones and a *data line* holding
the frame number and the values of the masked FAPs in FAP order — FAP 1 as four numbers
(viseme_select1, viseme_select2, viseme_blend, viseme_def), FAP 2 as six (expression_select1,
expression_intensity1, expression_select2, expression_intensity2, init_face, expression_def),
every low-level FAP as one number in FAPU.

Reading accepts LF or CRLF, spaces or tabs, integer or decimal values and 0- or 1-based frame
numbers; it streams (:class:`FapFileReader` never holds more than one frame). Writing always
produces version 2.1 in one canonical form, so a file we wrote round-trips byte for byte.

Our choices (docs/conformance.md): version 2.0 values are taken as they are (VREng's ÷20 is
its own heuristic, facts §10.1); the frame count in the header must match the frames present.
"""

from __future__ import annotations

import io
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from mpeg4fa.errors import FapFileError, ParameterError
from mpeg4fa.fap.sequence import (
    EXPRESSION_FIELDS,
    VISEME_FIELDS,
    ExpressionParams,
    FapFrame,
    FapSequence,
    VisemeParams,
)
from mpeg4fa.fap.tables import FAPS, NUM_FAPS

__all__ = ["PROBER", "SUPPORTED_VERSIONS", "VALUES_PER_FAP", "WRITE_VERSION", "FapFileHeader",
           "FapFileReader", "describe_sequence", "dumps_fap", "format_number", "frame_record",
           "iter_fap", "loads_fap", "read_fap", "write_fap"]

SUPPORTED_VERSIONS = ("2.0", "2.1", "2.2")
WRITE_VERSION = "2.1"
#: Numbers a masked FAP contributes to a data line (FAP 1: 4, FAP 2: 6, others: 1).
VALUES_PER_FAP = np.array([4, 6] + [1] * (NUM_FAPS - 2), dtype=np.int64)
_INT_RE = re.compile(r"^[+-]?\d+$")
_FLOAT_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class FapFileHeader:
    """The header line: version string, sequence name, frame rate (fps), frame count."""

    version: str
    name: str
    frame_rate: float
    frame_count: int


def _tokens(line: str) -> list[tuple[str, int]]:
    """Whitespace-separated tokens with their 1-based columns."""
    return [(m.group(), m.start() + 1) for m in re.finditer(r"\S+", line)]


class FapFileReader:
    """Stream the frames of a ``.fap`` file: ``header`` first, then iterate :class:`FapFrame`.

    ``source`` is a path or an open text stream; ``name`` labels errors when a stream is given.
    """

    def __init__(self, source: str | Path | IO[str], name: str | None = None) -> None:
        if isinstance(source, (str, Path)):
            self.path = str(source)
            # newline="" keeps CR so that CRLF files are read exactly; we strip it per line.
            self._fh: IO[str] = open(source, encoding="latin-1", newline="")  # noqa: SIM115
            self._owns = True
        else:
            self.path = name or getattr(source, "name", "<stream>")
            self._fh = source
            self._owns = False
        self._line_no = 0
        self._frames_read = 0
        self._last_number: int | None = None
        self.header = self._read_header()

    # -- context management ---------------------------------------------------------------
    def close(self) -> None:
        if self._owns:
            self._fh.close()

    def __enter__(self) -> FapFileReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- parsing --------------------------------------------------------------------------
    def _error(self, message: str, column: int | None = None,
               line: int | None = None) -> FapFileError:
        return FapFileError(message, path=self.path, line=line or self._line_no, column=column)

    def _next_line(self) -> str | None:
        """The next non-comment, non-blank line (without its line end), or None at EOF."""
        while True:
            try:
                raw = self._fh.readline()
            except UnicodeDecodeError as exc:
                raise self._error(f"undecodable bytes: {exc.reason}") from None
            if not raw:
                return None
            self._line_no += 1
            line = raw.rstrip("\r\n")
            stripped = line.strip()
            if stripped and not stripped.startswith("#"):
                return line

    def _read_header(self) -> FapFileHeader:
        line = self._next_line()
        if line is None:
            raise FapFileError("empty file: no FAP header line", path=self.path, line=1)
        toks = _tokens(line)
        if len(toks) < 4:
            raise self._error("header must be '<version> <name> <frame rate> <frame count>'",
                              column=1)
        version, vcol = toks[0]
        if version not in SUPPORTED_VERSIONS:
            raise self._error(f"unsupported FAP file version {version!r} "
                              f"(expected one of {', '.join(SUPPORTED_VERSIONS)})", column=vcol)
        rate_tok, rate_col = toks[-2]
        count_tok, count_col = toks[-1]
        if not _FLOAT_RE.match(rate_tok) or not float(rate_tok) > 0:
            raise self._error(f"frame rate {rate_tok!r} is not a positive number",
                              column=rate_col)
        if not _INT_RE.match(count_tok) or int(count_tok) < 0:
            raise self._error(f"frame count {count_tok!r} is not a non-negative integer",
                              column=count_col)
        name = line[toks[1][1] - 1:toks[-2][1] - 1].strip()
        return FapFileHeader(version, name, float(rate_tok), int(count_tok))

    def _parse_mask(self, line: str) -> np.ndarray:
        toks = _tokens(line)
        if len(toks) != NUM_FAPS:
            col = toks[min(len(toks), NUM_FAPS)][1] if len(toks) > NUM_FAPS else len(line) + 1
            raise self._error(f"mask line has {len(toks)} entries, expected {NUM_FAPS}",
                              column=col)
        mask = np.zeros(NUM_FAPS, dtype=bool)
        for k, (tok, col) in enumerate(toks):
            if tok not in ("0", "1"):
                raise self._error(f"mask entry {tok!r} for FAP {k + 1} is not 0 or 1",
                                  column=col)
            mask[k] = tok == "1"
        return mask

    def _integer(self, tok: str, col: int, what: str) -> int:
        if _INT_RE.match(tok):
            return int(tok)
        raise self._error(f"{what}: {tok!r} is not an integer", column=col)

    def _number(self, tok: str, col: int, what: str) -> int | float:
        if _INT_RE.match(tok):
            return int(tok)
        if _FLOAT_RE.match(tok):
            return float(tok)
        raise self._error(f"{what}: {tok!r} is not a number", column=col)

    def _parse_data(self, line: str, mask: np.ndarray, mask_line: int) -> FapFrame:
        toks = _tokens(line)
        expected = 1 + int(VALUES_PER_FAP[mask].sum())
        if len(toks) != expected:
            col = toks[expected][1] if len(toks) > expected else len(line) + 1
            raise self._error(
                f"data line has {len(toks) - 1} values after the frame number, the mask of "
                f"line {mask_line} needs {expected - 1}", column=col)
        number = self._integer(*toks[0], "frame number")
        if number < 0:
            raise self._error(f"frame number {number} is negative", column=toks[0][1])
        if self._last_number is not None and number <= self._last_number:
            raise self._error(f"frame number {number} does not follow {self._last_number}",
                              column=toks[0][1])
        pos = 1
        viseme = expression = None
        if mask[0]:
            viseme = VisemeParams(*(self._integer(t, c, f"FAP 1 {f}")
                                    for (t, c), f in zip(toks[1:5], VISEME_FIELDS,
                                                         strict=True)))
            pos = 5
        if mask[1]:
            expression = ExpressionParams(*(
                self._integer(t, c, f"FAP 2 {f}")
                for (t, c), f in zip(toks[pos:pos + 6], EXPRESSION_FIELDS, strict=True)))
            pos += 6
        for (tok, col) in toks[1:pos]:
            if not -2**31 <= int(tok) < 2**31:
                raise self._error(f"FAP 1/2 value {tok} does not fit 32 bits", column=col)
        low = [(k, *toks[pos + j]) for j, k in enumerate(np.flatnonzero(mask[2:]) + 2)]
        nums = [self._number(t, c, f"FAP {k + 1} ({FAPS[k].name})") for k, t, c in low]
        decimal = any(isinstance(v, float) for v in nums)
        values = np.zeros(NUM_FAPS, dtype=np.float64 if decimal else np.int64)
        for (k, _, col), v in zip(low, nums, strict=True):
            if not decimal and not -2**31 <= v < 2**31:
                raise self._error(f"FAP {k + 1} value {v} does not fit 32 bits", column=col)
            values[k] = v
        if not decimal:
            values = values.astype(np.int32)
        self._last_number = number
        return FapFrame(values, mask, viseme, expression, number)

    def __iter__(self) -> Iterator[FapFrame]:
        while True:
            line = self._next_line()
            if line is None:
                break
            mask_line = self._line_no
            mask = self._parse_mask(line)
            data = self._next_line()
            if data is None:
                raise self._error("file ends after a mask line: data line missing",
                                  line=mask_line)
            if self._frames_read >= self.header.frame_count:
                raise self._error(f"more frames than the {self.header.frame_count} the header "
                                  "declares", line=mask_line)
            frame = self._parse_data(data, mask, mask_line)
            self._frames_read += 1
            yield frame
        if self._frames_read != self.header.frame_count:
            raise self._error(f"file ends after {self._frames_read} frames; the header "
                              f"declares {self.header.frame_count}", line=self._line_no + 1)


def iter_fap(source: str | Path | IO[str]) -> Iterator[FapFrame]:
    """Iterate the frames of a ``.fap`` file without loading it whole."""
    with FapFileReader(source) as reader:
        yield from reader


def read_fap(source: str | Path | IO[str], name: str | None = None) -> FapSequence:
    """Read a whole ``.fap`` file (path or text stream) into a :class:`FapSequence`.

    Values are kept as written: int32 when every value is an integer, else float64.
    """
    with FapFileReader(source, name) as reader:
        frames = list(reader)
        header = reader.header
    seq = FapSequence.from_frames(frames, header.frame_rate, name=header.name)
    seq.meta["fap_version"] = header.version
    return seq


def loads_fap(text: str, name: str = "<string>") -> FapSequence:
    """Parse ``.fap`` text; ``name`` labels errors."""
    return read_fap(io.StringIO(text), name)


def format_number(value: float | int) -> str:
    """Canonical text of one value: integers without a point, decimals in shortest form."""
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def dumps_fap(seq: FapSequence, name: str | None = None) -> str:
    """The canonical version-2.1 text of ``seq`` (LF line ends, single spaces)."""
    seq.validate(codable=False)
    title = (name or seq.name or "mpeg4fa").strip() or "mpeg4fa"
    title = "_".join(title.split())
    out = [f"{WRITE_VERSION} {title} {format_number(seq.frame_rate)} {len(seq)}"]
    values = seq.values
    for i in range(len(seq)):
        m = seq.mask[i]
        out.append(" ".join("1" if b else "0" for b in m))
        fields = [str(int(seq.frame_numbers[i]))]
        if m[0]:
            fields += [str(int(v)) for v in seq.viseme[i]]
        if m[1]:
            fields += [str(int(v)) for v in seq.expression[i]]
        row = values[i]
        fields += [format_number(row[k]) for k in np.flatnonzero(m[2:]) + 2]
        out.append(" ".join(fields))
    return "\n".join(out) + "\n"


def write_fap(seq: FapSequence, target: str | Path | IO[str], name: str | None = None) -> None:
    """Write ``seq`` as a canonical version-2.1 ``.fap`` file (path or text stream)."""
    text = dumps_fap(seq, name)
    if isinstance(target, (str, Path)):
        # Latin-1 like the reader: a name with 8-bit bytes read from a file is written back
        # byte for byte (everything else in the file is ASCII)
        try:
            data = text.encode("latin-1")
        except UnicodeEncodeError as exc:
            raise ParameterError(f"sequence name {name or seq.name!r}: a .fap file is 8-bit "
                                 f"text (Latin-1), not {exc.object[exc.start]!r}") from None
        Path(target).write_bytes(data)
    else:
        target.write(text)


# -- inspect ------------------------------------------------------------------------------
def frame_record(frame: FapFrame, index: int) -> dict:
    """One frame as JSON-ready data: index, frame number and FAP number → value."""
    values: dict[str, object] = {}
    if frame.viseme is not None:
        values["1"] = dict(zip(VISEME_FIELDS, frame.viseme.as_tuple(), strict=True))
    if frame.expression is not None:
        values["2"] = dict(zip(EXPRESSION_FIELDS, frame.expression.as_tuple(), strict=True))
    for k in np.flatnonzero(frame.mask[2:]) + 2:
        v = frame.values[k]
        values[str(k + 1)] = float(v) if frame.values.dtype.kind == "f" else int(v)
    return {"index": index, "frame_number": frame.frame_number, "values": values}


def describe_sequence(seq: FapSequence) -> dict:
    """Summary fields shared by every FAP-carrying format: rate, counts, FAPs and ranges."""
    used = seq.faps_used()
    mins: dict[str, float | int] = {}
    maxs: dict[str, float | int] = {}
    for n in used:
        k = n - 1
        if n <= 2:
            continue
        col = seq.values[seq.mask[:, k], k]
        cast = float if seq.is_decimal else int
        mins[str(n)], maxs[str(n)] = cast(col.min()), cast(col.max())
    return {
        "frame_rate": seq.frame_rate,
        "frame_count": len(seq),
        "duration": seq.duration,
        "faps_used": used,
        "min": mins,
        "max": maxs,
    }


def _probe(path: str, show_frames: bool) -> dict:
    seq = read_fap(path)
    info = {"format": "fap", "filename": path, "version": seq.meta["fap_version"],
            "name": seq.name, "size": Path(path).stat().st_size}
    info.update(describe_sequence(seq))
    if show_frames:
        info["frames"] = [frame_record(f, i) for i, f in enumerate(seq)]
    return info


def _make_prober():
    from mpeg4fa.probe import Prober

    return Prober("fap", _probe, read_fap)


PROBER = _make_prober()
