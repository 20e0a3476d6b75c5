"""The ``mpeg4fa`` command line.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed ``argparse.Namespace`` and returning an exit code. Modules are discovered, so adding
a command never touches this file (modules whose name starts with ``_`` are helpers).

Every user mistake ends as one line on stderr, ``mpeg4fa CMD: error: ...``, and exit code 2:
argument errors (:class:`CliParser`), typed errors of the package and file-system errors.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from typing import NoReturn

from mpeg4fa.errors import Mpeg4faError

__all__ = ["CliParser", "build_parser", "command_names", "main"]


class CliParser(argparse.ArgumentParser):
    """An argument parser whose help shows plain text (the docstrings it reuses are RST:
    no double backticks on screen) and whose errors are one line."""

    def format_help(self) -> str:
        return super().format_help().replace("``", "")

    def format_usage(self) -> str:
        return super().format_usage().replace("``", "")

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def command_names() -> list[str]:
    """The discovered sub-command modules (a module ``x.py`` registers command ``x``)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser. When ``argv`` names a command, only that command's module is
    imported (the modules pull in numba, PyAV, scipy, ...: a command starts faster);
    otherwise every discovered sub-command is registered (for ``--help``)."""
    from mpeg4fa import __version__

    parser = CliParser(prog="mpeg4fa", description="MPEG-4 facial animation toolkit")
    parser.add_argument("--version", action="version", version=f"mpeg4fa {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = command_names()
    first = next((a for a in argv or () if not a.startswith("-")), None)
    for name in [first] if first in names else names:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _command(args: argparse.Namespace) -> str:
    """``talk``, or ``capture compensate`` for a command with actions."""
    action = getattr(args, f"{args.command.replace('-', '_')}_command", None)
    return f"{args.command} {action}" if action else args.command


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the process exit code (0 ok, 1 failure, 2 bad input)."""
    argv = sys.argv[1:] if argv is None else argv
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
