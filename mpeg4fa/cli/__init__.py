"""The ``mpeg4fa`` command line.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed ``argparse.Namespace`` and returning an exit code (modules whose name starts with
``_`` are helpers). :data:`COMMANDS` lists them with their one-line summaries, so that
``mpeg4fa --help`` imports no command module and a command imports only its own (the
modules pull in numpy, numba, PyAV, scipy, ...: issue #15, an instant start).

Every user mistake ends as one line on stderr, ``mpeg4fa CMD: error: ...``, and exit code 2:
argument errors (:class:`CliParser`), typed errors of the package and file-system errors.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Any, NoReturn

from mpeg4fa.errors import Mpeg4faError

__all__ = ["COMMANDS", "CliParser", "build_parser", "command_names", "main"]


class CliParser(argparse.ArgumentParser):
    """An argument parser whose help shows plain text (the docstrings it reuses are RST:
    no double backticks on screen) and whose errors are one line."""

    def format_help(self) -> str:
        return super().format_help().replace("``", "")

    def format_usage(self) -> str:
        return super().format_usage().replace("``", "")

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: Every sub-command (module ``mpeg4fa.cli.NAME``) and its summary in ``mpeg4fa --help``.
COMMANDS: dict[str, str] = {
    "capture": "motion capture: head-motion compensation, C3D → FAP",
    "conformance": "run a conformance suite (golden streams)",
    "decode": "decode a FAP stream (or a container's FAP track) to a FAP file",
    "demo": "run the main job on the embedded speech and portrait",
    "demux": "split a .vrt, .asf or .mp4 into its streams",
    "encode": "encode FAPs as an FBA bitstream or a raw FAP stream",
    "head": "build, export and describe head models",
    "info": "print a reference table (FAPs, visemes, ...)",
    "inspect": "describe a .fap/.fba/.vrt/.asf/.mp4/.c3d file (like ffprobe)",
    "lipsync": "speech (+ optional transcript) → FAP stream (.fap or .fba)",
    "mux": "mux FAPs, speech and a head into .vrt, .asf or .mp4",
    "render": "render FAPs to video, PNG frames or a still picture",
    "serve": "serve .vrt and .mp4 talks and the browser player over HTTP",
    "talk": "speech in, talking head out (.vrt, .asf, .mp4)",
}


def command_names() -> list[str]:
    """The sub-commands (a module ``x.py`` registers command ``x``)."""
    return sorted(COMMANDS)


class _Commands(argparse._SubParsersAction):
    """The sub-command action: every command's summary comes from :data:`COMMANDS`."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        return super().add_parser(name, help=COMMANDS[name], **kwargs)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser. Only the module of the command ``argv`` names is imported;
    the others are listed by name and summary (what ``mpeg4fa --help`` shows)."""
    from mpeg4fa import __version__

    parser = CliParser(prog="mpeg4fa", description="MPEG-4 facial animation toolkit")
    parser.add_argument("--version", action="version", version=f"mpeg4fa {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", action=_Commands)
    first = next((a for a in argv or () if not a.startswith("-")), None)
    for name in COMMANDS:
        if name == first:
            importlib.import_module(f"{__name__}.{name}").register(sub)
        else:
            sub.add_parser(name, add_help=False)
    return parser


def _command(args: argparse.Namespace) -> str:
    """``talk``, or ``capture compensate`` for a command with actions."""
    action = getattr(args, f"{args.command.replace('-', '_')}_command", None)
    return f"{args.command} {action}" if action else args.command


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the process exit code (0 ok, 1 failure, 2 bad input)."""
    argv = sys.argv[1:] if argv is None else argv
    # Our choice (issue #15, an instant start): numpy's bundled OpenBLAS starts one thread
    # per core when numpy is imported (~0.05 s wall, ~0.1 s CPU on 2 cores). No command
    # does linear algebra big enough to gain from them (the largest systems are the RBF
    # fits over the ~100 feature points), so the command line runs OpenBLAS on one thread
    # unless the user's environment says otherwise. Must precede numpy's first import.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except Mpeg4faError as exc:
        message = str(exc)
    except (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
            PermissionError) as exc:
        # Some libraries (PyAV writing a file) raise these without a file name.
        where = f": {exc.filename}" if exc.filename else ""
        message = f"{exc.strerror or exc}{where}"
    except BrokenPipeError:
        # The reader of our output went away (``mpeg4fa inspect X | head``): not an error.
        # Point stdout at /dev/null so that the interpreter's final flush stays quiet.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        return 130
    print(f"mpeg4fa {_command(args)}: error: {message}", file=sys.stderr)
    return 2
