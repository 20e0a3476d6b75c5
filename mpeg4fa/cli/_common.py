"""What several commands share: the check of an output path, the ``--emotion`` option and
its one parser, and the progress bar (on stderr, only when stderr is a terminal)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from mpeg4fa.errors import UsageError

if TYPE_CHECKING:
    from rich.progress import Progress


def writable(path: str | Path, what: str = "output") -> Path:
    """``path`` as a :class:`Path` if a file can be written there: its directory exists and
    it is not itself a directory. Checked before any work, so that a typo in ``-o`` fails
    at once and names the path."""
    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        why = "is not a directory" if parent.exists() else "does not exist"
        raise UsageError(f"{what} {path}: directory {parent} {why}")
    if path.is_dir():
        raise UsageError(f"{what} {path} is a directory, not a file")
    return path


def add_emotion_option(p: argparse.ArgumentParser) -> None:
    """``--emotion NAME[:INTENSITY][@START-END]`` (repeatable), parsed by
    :func:`emotion_spans`."""
    p.add_argument("--emotion", action="append", default=[],
                   metavar="NAME[:INTENSITY][@START-END]",
                   help="expression (joy, sadness, anger, fear, disgust, surprise) at "
                        "intensity 0..63 (default 63) for the clip or from START to END "
                        "seconds, e.g. joy:30 or anger:50@1.2-3; repeatable")


def emotion_spans(args: argparse.Namespace) -> list:
    """The parsed ``--emotion`` options, :class:`~mpeg4fa.speech.coarticulation.EmotionSpan`
    records (:class:`~mpeg4fa.speech.coarticulation.EmotionError` names a bad one)."""
    from mpeg4fa.speech.coarticulation import EmotionSpan

    return [EmotionSpan.parse(e) for e in args.emotion]


def progress_bar(quiet: bool = False) -> Progress:
    """A progress bar on stderr (stdout stays clean for reports and JSON); off when
    ``quiet`` or when stderr is not a terminal (a log file gets no bar). rich is imported
    here: ``encode`` and ``lipsync`` use this module but show no bar."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeRemainingColumn(), console=console, transient=True,
                    disable=quiet or not console.is_terminal)


def read_transcript(path: str | Path) -> str:
    """The text of a ``--text-file`` (UTF-8)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise UsageError(f"--text-file {path}: not UTF-8 text (byte {exc.start})") from None


@contextmanager
def progress_updates(quiet: bool, title: str) -> Iterator[Callable[[str, int, int], None]]:
    """A :func:`progress_bar` driven by ``update(step, done, total)`` calls (the callback
    :func:`mpeg4fa.pipeline.talk` and :func:`mpeg4fa.conformance.run_conformance` take);
    ``title`` shows until the first call."""
    with progress_bar(quiet) as bar:
        task = bar.add_task(title, total=None)

        def update(step: str, done: int, total: int) -> None:
            bar.update(task, description=step, completed=done, total=total)

        yield update


@contextmanager
def progress_steps(quiet: bool, total: int) -> Iterator[Callable[[str], None]]:
    """A progress bar over ``total`` steps: each call of the callback names the step that
    starts (the bar counts the ones finished)."""
    with progress_updates(quiet, "") as update:
        started = 0

        def step(what: str) -> None:
            nonlocal started
            update(what, started, total)
            started += 1

        yield step


@contextmanager
def drop_other_remedy() -> Iterator[None]:
    """Name the ``--drop-other`` option when a raw FAP stream cannot carry a FAP."""
    from mpeg4fa.errors import RawFapsError

    try:
        yield
    except RawFapsError as exc:
        raise RawFapsError(exc.frame, exc.fap, "--drop-other drops the others") from None


def add_rate_control_options(p: argparse.ArgumentParser, max_error: float | None) -> None:
    """``--max-error STEPS`` and ``--intra-seconds S`` of the rate-controlled FBA encoder
    (``max_error`` None: off unless given)."""
    default = ("default: the plain encoder" if max_error is None
               else f"default {max_error:g}, the error of fap_quant 2")
    p.add_argument("--max-error", type=float, default=max_error, metavar="STEPS",
                   help="arith: rate control, every value within STEPS quantiser steps (QP; 1 "
                        f"for blend/intensities) of the input, selects exact ({default})")
    p.add_argument("--intra-seconds", type=float, default=2.0, metavar="S",
                   help="rate control and dct: an intra frame at least every S seconds "
                        "(default 2)")
