"""Fuzz every reader through the command line: seeded, reproducible, in-process.

Every format we read (one row of :data:`FORMATS`) is mutated and fed to every command that
reads it, through ``mpeg4fa.cli.main`` in this process. Input ``i`` of a run is fully
determined by ``(--seed, i)``: the case is ``CASES[i % len(CASES)]`` (each (format,
command) pair repeated by its weight) and the mutation comes from ``Random(f"{seed}:{i}")``,
so ``--replay i`` writes and runs that one input again.

Counted per input: an *escape* is any exception leaving ``main()`` (also what reaches its
last-resort handler, recognised by its "please report" line), grouped by type and the
file:line of the raising frame; a *hang* is an input that takes longer than its case's
limit of CPU time (2 s, or 4 × the intact seed's for the slow commands; CPU time, through
``ITIMER_PROF``, so that a loaded machine does not make slow inputs look hung), plus a
watchdog in the parent that kills a worker making no progress for 30 s of its CPU time
(stuck in native code, where the signal cannot interrupt it) or 600 s of wall time (blocked). Peak
memory: every 16th input runs under ``tracemalloc`` (Python and numpy allocations), and the
report gives the largest peak and the largest excess over ``MEMORY_FACTOR`` × input size.

    python benchmarks/fuzz.py -n 100000 -j 2          # run, print, write docs/benchmarks.md
    python benchmarks/fuzz.py -n 2000 --quick         # the cheap cases only
    python benchmarks/fuzz.py --replay 1234 -o bad/   # one input, traceback shown
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import tracemalloc
import zlib
from collections import Counter
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "third_party"

#: Fixed allowance and factor of the memory target: peak ≤ ALLOWANCE + FACTOR × input size.
MEMORY_ALLOWANCE = 64 * 2**20
MEMORY_FACTOR = 64
#: Every n-th input runs under tracemalloc (it slows Python down ~2×).
MEMORY_SAMPLE = 16
#: A worker making no progress for this many CPU seconds is killed (a hang in native code).
WATCHDOG_S = 30.0
#: ... or silent this many times longer in wall-clock time without using the CPU.
WALL_BACKSTOP = 20

# -- seeds ---------------------------------------------------------------------------------


def _quiet(argv: list[str]) -> int:
    from mpeg4fa.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(argv)


def _short_fap(src: Path, dst: Path, frames: int) -> Path:
    """The first ``frames`` frames of ``src`` (render cases stay fast)."""
    from mpeg4fa.fap.fapfile import read_fap, write_fap

    write_fap(read_fap(src).slice(0, frames), dst)
    return dst


def _encoded(mode: str, src: str) -> Callable[[Seeds], Path]:
    def make(s: Seeds) -> Path:
        out = s.work / f"seed-{mode}.{'rfap' if mode == 'raw' else 'fba'}"
        extra = ["--drop-other"] if mode == "raw" else []
        assert _quiet(["encode", str(s[src]), "-o", str(out), "--mode", mode, *extra]) == 0
        return out
    return make


def _speech(s: Seeds) -> Path:
    """The first half second of a lip-sync test clip."""
    from mpeg4fa.speech.audio import load_audio, save_wav

    wav = s.work / "speech.wav"
    save_wav(wav, load_audio(ROOT / "tests" / "data" / "lipsync" / "rp_m_170_00.flac")[:8000])
    return wav


def _muxed(ext: str) -> Callable[[Seeds], Path]:
    def make(s: Seeds) -> Path:
        out = s.work / f"seed.{ext}"
        assert _quiet(["mux", "--faps", str(s["fba-short"]), "--speech", str(s["wav"]),
                       "-o", str(out)]) == 0
        return out
    return make


def _asset(field: str) -> Callable[[Seeds], Path]:
    def make(s: Seeds) -> Path:
        from mpeg4fa.container.files import read_talk

        out = s.work / field
        out.write_bytes(getattr(read_talk(s["vrt"]).head, field))
        return out
    return make


def _generic_head(suffix: str) -> Callable[[Seeds], Path]:
    def make(s: Seeds) -> Path:
        head = s.work / f"head-{suffix}" / f"head.{suffix}"
        head.parent.mkdir(exist_ok=True)
        assert _quiet(["head", "generic", "-o", str(head)]) == 0
        return head
    return make


ANGER = DATA / "fap" / "vreng" / "anger.fap"
#: How each seed is made (on first use): third-party files where we have them, else what
#: our own commands write from them.
SEED_MAKERS: dict[str, Callable[[Seeds], Path]] = {
    "fap": lambda s: DATA / "fap" / "crystal" / "7_basic_emotion.fap",
    "fap-anger": lambda s: ANGER,
    "fap-short": lambda s: _short_fap(ANGER, s.work / "short.fap", 3),
    "fba": lambda s: DATA / "fba" / "visage-ref" / "vreng_anger.q8.fba",
    "epf": lambda s: DATA / "fba" / "visage-ref" / "vreng_anger.q8.epf",
    "fba-short": _encoded("arith", "fap-short"),
    "dct": _encoded("dct", "fap-anger"),
    "raw": _encoded("raw", "fap-anger"),
    "wav": _speech,
    "vrt": _muxed("vrt"),
    "asf": _muxed("asf"),
    "mp4": _muxed("mp4"),
    "head-blob": _asset("model"),
    "texture": _asset("texture"),
    "alpha": _asset("alpha"),
    "c3d": lambda s: DATA / "c3d" / "sample16_basketball.c3d",
    "c3d-face": lambda s: _face_c3d(s.work / "face.c3d"),
    "markers": lambda s: ROOT / "mpeg4fa" / "data" / "markersets" / "paper23.json",
    "head-ply": _generic_head("ply"),
    "head-json": lambda s: s["head-ply"].with_suffix(".json"),
    "head-obj": _generic_head("obj"),
    "photo": lambda s: ROOT / "mpeg4fa" / "data" / "head" / "grace_hopper.jpg",
    "points": lambda s: ROOT / "mpeg4fa" / "data" / "head" / "grace_hopper.json",
    "conformance": lambda s: _mini_conformance(s.work / "conformance"),
}


class Seeds:
    """Seed files by name, made in ``work`` when first asked for."""

    def __init__(self, work: Path) -> None:
        self.work = work
        work.mkdir(parents=True, exist_ok=True)
        self._paths: Seeds = {}

    def __getitem__(self, name: str) -> Path:
        if name not in self._paths:
            self._paths[name] = SEED_MAKERS[name](self)
        return self._paths[name]


def _face_c3d(path: Path) -> Path:
    """A short synthetic capture with the paper's 23 markers (compensate runs on it)."""
    from mpeg4fa.capture.c3d_io import C3DData, write_c3d
    from mpeg4fa.capture.synthetic import generate

    cap = generate(duration=0.5, rate=60.0)  # longer than the default 0.3 s smoothing window
    write_c3d(C3DData(cap.points, cap.labels, cap.rate), path)
    return path


def _mini_conformance(path: Path) -> Path:
    """A copy of the bundled suite reduced to the smallest entry of each checker kind."""
    src = ROOT / "mpeg4fa" / "conformance" / "suite"
    manifest = json.loads((src / "manifest.json").read_text())
    keep, kinds = [], {"render-golden"}  # (renders 256² frames: too slow for a fuzz case)
    for entry in sorted(manifest["entries"], key=lambda e: (src / e["stream"]).stat().st_size
                        if "stream" in e else 1 << 30):
        if entry["kind"] not in kinds:
            kinds.add(entry["kind"])
            keep.append(entry)
    manifest["entries"] = keep
    for entry in keep:
        for key in ("source", "stream", "expected"):
            if isinstance(entry.get(key), str) and (src / entry[key]).is_file():
                (path / entry[key]).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(src / entry[key], path / entry[key])
    (path / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return path


# -- mutations -----------------------------------------------------------------------------

_BIG = (0, 1, 0x7F, 0xFF, 0x7FFF, 0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF, 0x80000000)


def _length_like(data: bytes, rng: random.Random) -> bytes:
    """Replace a 2- or 4-byte word that reads as a plausible size or count (1..len) in
    either byte order by a huge, zero or off-by-one value: declared sizes and counts."""
    b = bytearray(data)
    for _ in range(64):
        width = rng.choice((2, 4))
        if len(b) <= width:
            break
        i = rng.randrange(len(b) - width)
        order = rng.choice(("little", "big"))
        v = int.from_bytes(b[i:i + width], order)
        if 1 <= v <= len(b):
            new = rng.choice((*_BIG, v + 1, v - 1, 2 * v, v + len(b), 16 * len(b)))
            b[i:i + width] = (new % (1 << 8 * width)).to_bytes(width, order)
            return bytes(b)
    return _flip(data, rng)


def _flip(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[:rng.randrange(len(data))]


def _insert(data: bytes, rng: random.Random) -> bytes:
    i = rng.randrange(len(data) + 1)
    return data[:i] + rng.randbytes(rng.randint(1, 64)) + data[i:]


def _ff_run(data: bytes, rng: random.Random) -> bytes:
    i = rng.randrange(len(data))
    n = rng.choice((1, 2, 4, 8, 64, 512))
    return data[:i] + b"\xff" * n + data[i + n:]


def _number_token(data: bytes, rng: random.Random) -> bytes:
    """Text formats: replace a number by an extreme one (counts, sizes, indices, rates)."""
    spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?", data[:200_000])]
    if not spans:
        return _flip(data, rng)
    a, b = rng.choice(spans)
    new = rng.choice((b"0", b"-1", b"99999999999", b"2147483648", b"1e309", b"nan", b"-0",
                      b"1e-320", b"65536", b"4294967296", b"3.5", b""))
    return data[:a] + new + data[b:]


MUTATORS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "truncate": _truncate, "bit flips": _flip, "insert": _insert, "0xFF run": _ff_run,
    "length field": _length_like, "number": _number_token,
}
BINARY_MUTATORS = ("truncate", "bit flips", "insert", "0xFF run", "length field")
TEXT_MUTATORS = (*BINARY_MUTATORS, "number")


def mutate(data: bytes, rng: random.Random, text: bool) -> tuple[str, bytes]:
    """One mutation of ``data`` (sometimes two stacked); returns its name too."""
    names = TEXT_MUTATORS if text else BINARY_MUTATORS
    name = rng.choice(names)
    out = MUTATORS[name](data, rng) if data else rng.randbytes(rng.randint(1, 16))
    if rng.random() < 0.2 and out:
        second = rng.choice(names)
        out, name = MUTATORS[second](out, rng), f"{name}+{second}"
    return name, out


# -- formats × commands --------------------------------------------------------------------


@dataclasses.dataclass
class Format:
    """One row: what is mutated (``seed``), how the mutated bytes become the command's
    input (``place``: writes them and returns the input path), and the commands that
    read it (``{in}`` is the input, ``{out}`` a scratch output, ``{s:NAME}`` another seed),
    each with a weight (share of the inputs) and whether it is cheap (``--quick``)."""

    name: str
    seed: str
    commands: list[tuple[str, int, bool]]
    text: bool = False
    suffix: str = ""
    place: Callable[[bytes, Path, Seeds], Path] | None = None
    slow: bool = False
    #: structure-aware for a head blob: mutate its inflated payload (where the counts and
    #: sizes are), then deflate it again behind a header declaring the new size
    deflated: bool = False


def _beside(name: str) -> Callable[[bytes, Path, Seeds], Path]:
    """Mutate one side file of a head (labels JSON, texture) next to an intact mesh."""
    def place(data: bytes, work: Path, seeds: Seeds) -> Path:
        d = work / "h"
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(seeds["head-ply"].parent, d)
        (d / name).write_bytes(data)
        return d / "head.ply"
    return place


def _in_container(field: str) -> Callable[[bytes, Path, Seeds], Path]:
    """Put the mutated bytes into a VRT stream as one head asset (blob, texture, alpha):
    the structure around it stays valid, so the asset's own parser is reached."""
    def place(data: bytes, work: Path, seeds: Seeds) -> Path:
        from mpeg4fa.container.files import read_talk
        from mpeg4fa.container.vrt import write_vrt

        talk = _cached_talk(seeds["vrt"], read_talk)
        talk = dataclasses.replace(talk, head=dataclasses.replace(talk.head, **{field: data}))
        out = work / "asset.vrt"
        write_vrt(talk, out)
        return out
    return place


_TALKS: dict[Path, object] = {}


def _cached_talk(path: Path, read: Callable) -> object:
    if path not in _TALKS:
        _TALKS[path] = read(path)
    return _TALKS[path]


def _conformance_file(rel: str | None) -> Callable[[bytes, Path, Seeds], Path]:
    def place(data: bytes, work: Path, seeds: Seeds) -> Path:
        d = work / "conf"
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(seeds["conformance"], d)
        target = rel or _first_stream(d)
        (d / target).write_bytes(data)
        return d
    return place


def _first_stream(d: Path) -> str:
    entry = json.loads((d / "manifest.json").read_text())["entries"][0]
    return entry["stream"]


R = "render {in} -o {out}/frames --size 24 -q"
FORMATS: list[Format] = [
    Format("fap", "fap", [("inspect {in}", 6, True), ("decode {in} -o {out}/o.fap", 6, True),
                          ("encode {in} -o {out}/o.fba", 2, False)], text=True, suffix=".fap"),
    Format("fap (render)", "fap-short", [(R, 1, False)], text=True, suffix=".fap"),
    Format("fba arith", "fba", [("inspect {in} --show-frames", 6, True),
                                ("decode {in} -o {out}/o.fap", 6, True),
                                ("decode --resync {in} -o {out}/o.fap", 2, True)],
           suffix=".fba"),
    Format("fba arith (render)", "fba-short", [(R, 1, False)], suffix=".fba"),
    Format("fba dct", "dct", [("inspect {in} --show-frames", 6, True),
                              ("decode {in} -o {out}/o.fap", 6, True),
                              ("decode --resync {in} -o {out}/o.fap", 2, True)], suffix=".fba"),
    Format("raw fap", "raw", [("inspect {in}", 4, True), ("decode {in} -o {out}/o.fap", 4, True)],
           suffix=".rfap"),
    Format("vrt", "vrt", [("inspect {in} --show-frames", 5, True),
                          ("demux {in} -o {out}/dx", 5, False), (R, 1, False)], suffix=".vrt"),
    Format("asf", "asf", [("inspect {in} --show-frames", 5, True),
                          ("demux {in} -o {out}/dx", 5, False), (R, 1, False)], suffix=".asf"),
    Format("mp4", "mp4", [("inspect {in}", 5, True), ("decode {in} -o {out}/o.fap", 5, True),
                          ("demux {in} -o {out}/dx", 5, False), (R, 1, False)], suffix=".mp4"),
    Format("head blob (in vrt)", "head-blob", [("demux {in} -o {out}/dx", 1, False)],
           place=_in_container("model")),
    Format("head blob payload (in vrt)", "head-blob", [("demux {in} -o {out}/dx", 2, False)],
           place=_in_container("model"), deflated=True),
    Format("texture jpeg (in vrt)", "texture", [("demux {in} -o {out}/dx", 1, False)],
           place=_in_container("texture")),
    Format("alpha png (in vrt)", "alpha", [("demux {in} -o {out}/dx", 1, False)],
           place=_in_container("alpha")),
    Format("c3d", "c3d", [("inspect {in}", 4, True)], suffix=".c3d"),
    Format("c3d (compensate)", "c3d-face",
           [("capture compensate {in} --markers paper23 -o {out}/o.c3d --report {out}/r.json",
             2, False)],
           suffix=".c3d"),
    Format("marker-set json", "markers",
           [("capture compensate {s:c3d-face} --markers {in} -o {out}/o.c3d "
             "--report {out}/r.json", 2, False)], text=True, suffix=".json"),
    Format("ply head", "head-ply", [("head show {in}", 1, False)], place=_beside("head.ply")),
    Format("obj head", "head-obj", [("head show {in}", 1, False)], text=True,
           place=lambda d, w, s: _write_obj(d, w, s)),
    Format("head labels json", "head-json", [("head show {in}", 2, False)], text=True,
           place=_beside("head.json")),
    Format("points json", "points", [("head build {s:photo} {in} -o {out}/b.ply", 1, False)],
           text=True, suffix=".json", slow=True),
    Format("epf", "epf", [("encode {s:fap-anger} --epf {in} -o {out}/o.fba", 3, True)],
           text=True, suffix=".epf"),
    Format("conformance manifest", "conformance",
           [("conformance {in}", 1, False)], text=True, place=_conformance_file("manifest.json"),
           slow=True),
    Format("conformance stream", "conformance", [("conformance {in}", 1, False)],
           place=_conformance_file(None), slow=True),
    Format("audio (lipsync)", "wav", [("lipsync {in} --text hello -o {out}/l.fap", 1, False)],
           suffix=".wav", slow=True),
]


def _write_obj(data: bytes, work: Path, seeds: Seeds) -> Path:
    d = work / "hobj"
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(seeds["head-obj"].parent, d)
    (d / "head.obj").write_bytes(data)
    return d / "head.obj"


@dataclasses.dataclass
class Case:
    fmt: Format
    command: str
    quick: bool


#: Cheap cases get this many times their weight (the slow commands, render, conformance,
#: lip sync, run 10–50 × longer per input).
QUICK_BOOST = 6


def cases(quick: bool = False) -> list[Case]:
    """Every (format, command), repeated by weight; ``quick``: the cheap ones only."""
    out = []
    for fmt in FORMATS:
        for command, weight, cheap in fmt.commands:
            if cheap or not quick:
                out += [Case(fmt, command, cheap)] * (weight * (QUICK_BOOST if cheap else 1))
    return out


def seed_bytes(fmt: Format, seeds: Seeds) -> bytes:
    p = seeds[fmt.seed]
    if p.is_dir():
        rel = "manifest.json" if fmt.text else _first_stream(p)
        return (p / rel).read_bytes()
    data = p.read_bytes()
    return zlib.decompress(data[10:]) if fmt.deflated else data


def materialise(fmt: Format, data: bytes, work: Path, seeds: Seeds) -> Path:
    if fmt.deflated:
        header = bytearray(seeds["head-blob"].read_bytes()[:10])
        header[6:10] = len(data).to_bytes(4, "little")
        data = bytes(header) + zlib.compress(data)
    if fmt.place is not None:
        return fmt.place(data, work, seeds)
    path = work / f"input{fmt.suffix}"
    path.write_bytes(data)
    return path


def argv_for(command: str, path: Path, out: Path, seeds: Seeds) -> list[str]:
    def sub(tok: str) -> str:
        tok = tok.replace("{in}", str(path)).replace("{out}", str(out))
        return re.sub(r"\{s:([\w-]+)\}", lambda m: str(seeds[m.group(1)]), tok)
    return [sub(t) for t in command.split()]


# -- running -------------------------------------------------------------------------------


class Hang(BaseException):
    """Raised by SIGPROF in a running command (BaseException: no reader catches it)."""


def _alarm(*_: object) -> None:
    raise Hang


@dataclasses.dataclass
class Outcome:
    index: int
    case: str
    mutation: str
    size: int
    seconds: float
    escape: str | None = None        # "Type at file:line" when an exception left main()
    hang: bool = False
    peak: int | None = None          # bytes (tracemalloc), sampled inputs only
    exit_code: int | None = None


def _place(exc: BaseException) -> str:
    """file:line of the raising frame; when that is outside the package (the standard
    library, numpy), the deepest package frame too (where our reader called it)."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "?"
    ours = [f for f in frames if f.filename.startswith(str(ROOT / "mpeg4fa"))]
    last = frames[-1]
    place = f"{os.path.relpath(last.filename, ROOT)}:{last.lineno}"
    if ours and ours[-1] is not last:
        place += f" via {os.path.relpath(ours[-1].filename, ROOT)}:{ours[-1].lineno}"
    return place


class Fuzzer:
    """Seeds, the case list and a scratch directory; :meth:`run_one` runs input ``i``."""

    def __init__(self, seed: int = 20261219, quick: bool = False,
                 work: Path | None = None) -> None:
        self.seed = seed
        self.work = work or Path(tempfile.mkdtemp(prefix="mpeg4fa-fuzz-"))
        self.seeds = Seeds(self.work / "seeds")
        self.cases = cases(quick)
        self._seed_data: dict[str, bytes] = {}
        self._limits: dict[str, float] = {}

    def input(self, index: int) -> tuple[Case, str, bytes]:
        case = self.cases[index % len(self.cases)]
        rng = random.Random(f"{self.seed}:{index}")
        key = case.fmt.name
        if key not in self._seed_data:
            self._seed_data[key] = seed_bytes(case.fmt, self.seeds)
        name, data = mutate(self._seed_data[key], rng, case.fmt.text)
        return case, name, data

    def limit(self, case: Case) -> float:
        """CPU seconds an input of ``case`` may take: 2 s, or for the slow commands 4 × what
        the intact seed takes. The first call per case runs the intact seed once as a
        warm-up (imports, numba's cache, lazy tables: not the input's cost) and checks that
        it passes — a case whose seed fails would test nothing. The warm-up also runs the
        seed with the numba-compiled kernels, so that the input at which the process's
        kernel switch hands over to numba (``mpeg4fa._kernels``) does not pay for loading
        them."""
        from mpeg4fa import _kernels

        key = f"{case.fmt.name}|{case.command}"
        if key not in self._limits:
            with _kernels.forced("numba"):
                self._call(case, seed_bytes(case.fmt, self.seeds))
            code, err = self._call(case, seed_bytes(case.fmt, self.seeds))
            if code != 0:
                raise RuntimeError(f"the intact seed of {key} fails: {err.strip()}")
            self._limits[key] = 2.0
            if case.fmt.slow or not case.quick:
                t0 = time.process_time()
                self._call(case, seed_bytes(case.fmt, self.seeds))
                self._limits[key] = max(2.0, 4 * (time.process_time() - t0))
        return self._limits[key]

    def _call(self, case: Case, data: bytes) -> tuple[int | None, str]:
        from mpeg4fa.cli import main

        out = self.work / "out"
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir()
        path = materialise(case.fmt, data, self.work, self.seeds)
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(argv_for(case.command, path, out, self.seeds))
        return code, err.getvalue()

    def run_one(self, index: int, memory: bool | None = None) -> Outcome:
        case, mutation, data = self.input(index)
        limit = self.limit(case)
        memory = index % MEMORY_SAMPLE == 0 if memory is None else memory
        outcome = Outcome(index, f"{case.fmt.name}: {case.command.split(' {')[0]}", mutation,
                          len(data), 0.0)
        old = signal.signal(signal.SIGPROF, _alarm)
        if memory:
            tracemalloc.start()
        t0 = time.process_time()
        try:
            signal.setitimer(signal.ITIMER_PROF, limit)
            outcome.exit_code, stderr = self._call(case, data)
            signal.setitimer(signal.ITIMER_PROF, 0)
            if "please report" in stderr:
                outcome.escape = "last-resort handler: " + stderr.strip().splitlines()[-1]
        except Hang:
            outcome.hang = True
        except SystemExit as exc:  # argparse on arguments a mutation cannot reach
            outcome.exit_code = exc.code if isinstance(exc.code, int) else 2
        except BaseException as exc:  # noqa: BLE001 — counting escapes is the point
            signal.setitimer(signal.ITIMER_PROF, 0)
            if isinstance(exc, KeyboardInterrupt):
                raise
            outcome.escape = f"{type(exc).__name__} at {_place(exc)}"
        finally:
            signal.setitimer(signal.ITIMER_PROF, 0)
            signal.signal(signal.SIGPROF, old)
            outcome.seconds = time.process_time() - t0
            if memory:
                outcome.peak = tracemalloc.get_traced_memory()[1]
                tracemalloc.stop()
        return outcome

    def close(self) -> None:
        shutil.rmtree(self.work, ignore_errors=True)


@dataclasses.dataclass
class Summary:
    """What a run found (merged over workers)."""

    inputs: int = 0
    escapes: Counter = dataclasses.field(default_factory=Counter)
    escape_examples: dict = dataclasses.field(default_factory=dict)
    hangs: Counter = dataclasses.field(default_factory=Counter)
    hang_examples: dict = dataclasses.field(default_factory=dict)
    per_case: Counter = dataclasses.field(default_factory=Counter)
    case_seconds: Counter = dataclasses.field(default_factory=Counter)
    per_mutation: Counter = dataclasses.field(default_factory=Counter)
    exit_codes: Counter = dataclasses.field(default_factory=Counter)
    peak: int = 0
    peak_size: int = 0
    peak_case: str = ""
    worst_excess: int = -2**62
    memory_samples: int = 0
    seconds: float = 0.0
    slowest: float = 0.0

    def add(self, o: Outcome) -> None:
        self.inputs += 1
        self.per_case[o.case] += 1
        self.case_seconds[o.case] += o.seconds
        self.per_mutation[o.mutation.split("+")[0]] += 1
        self.exit_codes[str(o.exit_code)] += 1
        self.slowest = max(self.slowest, o.seconds)
        if o.escape:
            key = f"{o.escape} ({o.case})"
            self.escapes[key] += 1
            self.escape_examples.setdefault(key, o.index)
        if o.hang:
            self.hangs[o.case] += 1
            self.hang_examples.setdefault(o.case, o.index)
        if o.peak is not None:
            self.memory_samples += 1
            if o.peak > self.peak:
                self.peak, self.peak_size, self.peak_case = o.peak, o.size, o.case
            self.worst_excess = max(self.worst_excess, o.peak - MEMORY_FACTOR * o.size)

    def merge(self, other: dict) -> None:
        for key, value in other.items():
            mine = getattr(self, key)
            if isinstance(mine, Counter):
                mine.update(value)
            elif isinstance(mine, dict):
                for k, v in value.items():
                    mine.setdefault(k, v)
            elif key in ("peak",) and value > self.peak:
                self.peak, self.peak_size, self.peak_case = (
                    value, other["peak_size"], other["peak_case"])
            elif key in ("worst_excess", "slowest"):
                setattr(self, key, max(mine, value))
            elif key in ("inputs", "memory_samples", "seconds"):
                setattr(self, key, mine + value)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def memory_ok(self) -> bool:
        return self.worst_excess <= MEMORY_ALLOWANCE


def run_range(fuzzer: Fuzzer, start: int, stop: int, step: int = 1,
              progress: Callable[[Outcome], None] | None = None) -> Summary:
    """Inputs ``start, start+step, ...`` below ``stop`` in this process."""
    summary = Summary()
    t0 = time.perf_counter()
    for index in range(start, stop, step):
        outcome = fuzzer.run_one(index)
        summary.add(outcome)
        if progress:
            progress(outcome)
    summary.seconds = time.perf_counter() - t0
    return summary


def _worker(args: argparse.Namespace) -> None:
    """``--worker START STOP STEP``: run a slice, one JSON line per input (the watchdog's
    heartbeat), the summary last."""
    start, stop, step = args.worker
    fuzzer = Fuzzer(args.seed, args.quick)
    try:
        def beat(o: Outcome) -> None:
            print(json.dumps({"done": o.index}), flush=True)
        summary = run_range(fuzzer, start, stop, step, beat)
        print(json.dumps({"summary": summary.as_dict()}), flush=True)
    finally:
        fuzzer.close()


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (Linux ``/proc``; 0 elsewhere or once it
    has gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _supervised_worker(start: int, n: int, jobs: int, seed: int, quick: bool,
                       total: Summary, lock: threading.Lock) -> int | None:
    """Run one worker from input ``start``; None when it finished its slice, else the
    input it was on when the watchdog killed it (or it died)."""
    cmd = [sys.executable, __file__, "--worker", str(start), str(n), str(jobs),
           "--seed", str(seed)] + (["--quick"] if quick else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)  # noqa: S603
    state = {"last": time.monotonic(), "current": start, "done": False}

    def read() -> None:
        for line in proc.stdout:
            msg = json.loads(line)
            state["last"] = time.monotonic()
            if "done" in msg:
                state["current"] = msg["done"] + jobs
            else:
                with lock:
                    total.merge(msg["summary"])
                state["done"] = True
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    beat = (state["last"], _cpu_seconds(proc.pid))
    while proc.poll() is None:
        time.sleep(1)
        if beat[0] != state["last"]:
            beat = (state["last"], _cpu_seconds(proc.pid))
        # a worker's first input also builds the seeds and loads numba's cache
        grace = WATCHDOG_S * (4 if state["current"] == start else 1)
        # CPU time, so that a loaded machine does not count as a hang; wall time only as a
        # backstop for a worker that waits on nothing without using the CPU
        if (_cpu_seconds(proc.pid) - beat[1] > grace
                or time.monotonic() - state["last"] > WALL_BACKSTOP * grace):
            proc.kill()
            break
    proc.wait()
    reader.join()
    return None if state["done"] else state["current"]


def run_parallel(n: int, jobs: int, seed: int, quick: bool, first: int = 0) -> Summary:
    """Inputs ``first`` to ``n − 1`` over ``jobs`` worker processes; a worker silent for
    :data:`WATCHDOG_S` is killed, its current input counted as a hang, and a new worker
    resumes after it."""
    total = Summary()
    lock = threading.Lock()

    def supervise(first: int) -> None:
        start = first
        while start < n:
            stuck = _supervised_worker(start, n, jobs, seed, quick, total, lock)
            if stuck is None:
                return
            with lock:
                total.inputs += 1
                key = f"worker killed (input {stuck})"
                total.hangs[key] += 1
                total.hang_examples.setdefault(key, stuck)
            start = stuck + jobs

    threads = [threading.Thread(target=supervise, args=(first + j,)) for j in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return total


# -- report --------------------------------------------------------------------------------


NOTES = """How to read these figures (our choices where the issue was silent):

* An *escape* is an exception leaving `mpeg4fa.cli.main()` (what a user sees as a
  traceback), keyed by type and the file:line of the raising frame (plus the deepest frame
  of the package when the raise is in the standard library or numpy). `main()` has no
  catch-all handler: only `Mpeg4faError` and missing/unreadable files become one line.
* A *hang* is an input using more than 2 s of CPU (4 × the intact seed's CPU time for the
  slow commands: render, conformance, lipsync, demux, capture, head), measured with
  `ITIMER_PROF` so that the shared machine's load does not count, or a worker silent for
  30 s of its CPU time or 600 s of wall time (killed by the parent's watchdog; CPU time too,
  so that a loaded machine cannot stall a slow input past it).
* Memory: `tracemalloc` (Python objects and numpy arrays) on every 16th input; the target
  is peak ≤ 64 MiB + 64 × input size (the in-memory `FapSequence` of a text frame can be
  ~40 × its bytes).
* Mutations: truncation, 1–8 bit flips, 1–64 inserted random bytes, runs of 0xFF, a 2- or
  4-byte word that reads as a plausible size or count (either byte order) set to 0, ±1,
  2 × or huge values, and in text formats a number token set to an extreme; 20 % of inputs
  stack two mutations. Structure-aware rows: head-model blobs are mutated inflated (counts
  and sizes inside the zlib payload) and deflated again behind a consistent header; blobs,
  textures and alpha tables are embedded in an otherwise valid VRT stream.
* Each (format, command) row first runs its intact seed, which must succeed."""


def report(s: Summary, n_cases: int, seed: int, write: bool) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from _report import markdown_table, print_table, update_section

    rows = [["inputs tried", s.inputs, "≥ 100,000"],
            ["(format, command) cases", n_cases, "every format × every command"],
            ["escapes from main()", sum(s.escapes.values()), "0"],
            ["hangs (> 2 s CPU, or 4 × seed's; watchdog: 30 s CPU / 600 s wall)",
             sum(s.hangs.values()),
             "0"],
            ["slowest input, CPU s", round(s.slowest, 2), ""],
            ["peak traced memory, MiB", round(s.peak / 2**20, 1),
             f"≤ {MEMORY_ALLOWANCE // 2**20} MiB + {MEMORY_FACTOR} × input"],
            ["input size at that peak, KiB", round(s.peak_size / 1024, 1), ""],
            [f"worst peak − {MEMORY_FACTOR} × input, MiB", round(s.worst_excess / 2**20, 1),
             f"≤ {MEMORY_ALLOWANCE // 2**20}"],
            ["memory samples (every 16th input)", s.memory_samples, ""],
            ["wall time, s (summed over workers)", round(s.seconds), ""]]
    print_table("fuzz", ["figure", "value", "target"], rows)
    found = [[k, v, s.escape_examples[k]] for k, v in s.escapes.most_common()]
    found += [[f"hang: {k}", v, s.hang_examples[k]] for k, v in s.hangs.most_common()]
    if found:
        print_table("escapes and hangs", ["what (place)", "count", "first input"], found)
    per_case = [[k, v, round(1000 * s.case_seconds[k] / v, 1)]
                for k, v in sorted(s.per_case.items())]
    print_table("cases", ["case", "inputs", "CPU ms per input"], per_case)
    ok = not s.escapes and not s.hangs and s.inputs >= 100_000 and s.memory_ok
    verdict = ("**Verdict: meets the targets** (0 escapes, 0 hangs, ≥ 100,000 inputs, memory "
               "within the allowance)." if ok else
               "**Verdict: does not meet the targets** (see the figures).")
    if write:
        md = (f"`python benchmarks/fuzz.py -n {s.inputs} --seed {seed}` — every reader through "
              "`mpeg4fa.cli.main` in-process; mutations: "
              + ", ".join(f"{k} {v}" for k, v in sorted(s.per_mutation.items()))
              + ".\n\n" + markdown_table(["figure", "value", "target"], rows) + "\n\n"
              + (markdown_table(["escape or hang (place)", "count", "first input"], found)
                 + "\n\n" if found else "")
              + "Inputs per case:\n\n"
              + markdown_table(["case", "inputs", "CPU ms per input"], per_case)
              + "\n\nExit codes: " + ", ".join(f"{k}: {v}" for k, v in
                                               sorted(s.exit_codes.items()))
              + "\n\n" + NOTES + "\n\n" + verdict)
        update_section("fuzz", md)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=2000, help="inputs to try")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="worker processes (≤ 2 here)")
    ap.add_argument("--seed", type=int, default=20261219)
    ap.add_argument("--quick", action="store_true", help="only the cheap cases")
    ap.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    ap.add_argument("--chunk", type=int, default=0,
                    help="with -j: run and report in chunks of this many inputs (the figures "
                         "so far survive an interrupted run)")
    ap.add_argument("--replay", type=int, help="run one input with its traceback")
    ap.add_argument("-o", "--keep", type=Path, help="with --replay: keep the input here")
    ap.add_argument("--worker", type=int, nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        _worker(args)
        return 0
    if args.replay is not None:
        fuzzer = Fuzzer(args.seed, args.quick)
        case, mutation, data = fuzzer.input(args.replay)
        path = materialise(case.fmt, data, fuzzer.work, fuzzer.seeds)
        argv_ = argv_for(case.command, path, fuzzer.work / "out", fuzzer.seeds)
        (fuzzer.work / "out").mkdir(exist_ok=True)
        print(f"input {args.replay}: {case.fmt.name}, {mutation}, {len(data)} bytes")
        print("mpeg4fa " + " ".join(argv_))
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            (args.keep / f"input{case.fmt.suffix}").write_bytes(data)
        from mpeg4fa.cli import main as cli_main

        try:
            print("exit code", cli_main(argv_))
        finally:
            fuzzer.close()
        return 0
    n_cases = len({(c.fmt.name, c.command) for c in cases(args.quick)})
    if args.jobs > 1:
        summary = Summary()
        chunk = args.chunk or args.n
        for lo in range(0, args.n, chunk):
            part = run_parallel(min(args.n, lo + chunk), args.jobs, args.seed, args.quick, lo)
            summary.merge(part.as_dict())
            if lo + chunk < args.n:
                report(summary, n_cases, args.seed, write=not args.no_write)
    else:
        fuzzer = Fuzzer(args.seed, args.quick)
        try:
            summary = run_range(fuzzer, 0, args.n)
        finally:
            fuzzer.close()
    report(summary, n_cases, args.seed, write=not args.no_write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
