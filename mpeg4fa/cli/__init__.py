"""The ``mpeg4fa`` command line.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the
parsed ``argparse.Namespace`` and returning an exit code. Modules are discovered, so adding
a command never touches this file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from mpeg4fa.errors import Mpeg4faError


def command_names() -> list[str]:
    """The discovered sub-command modules (a module ``x.py`` registers command ``x``)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser. When ``argv`` names a command, only that command's module is
    imported (the modules pull in numba, PyAV, scipy, ...: a command starts faster);
    otherwise every discovered sub-command is registered (for ``--help``)."""
    from mpeg4fa import __version__

    parser = argparse.ArgumentParser(
        prog="mpeg4fa", description="MPEG-4 facial animation toolkit")
    parser.add_argument("--version", action="version", version=f"mpeg4fa {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = command_names()
    first = next((a for a in argv or () if not a.startswith("-")), None)
    for name in [first] if first in names else names:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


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
        print(f"mpeg4fa {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"mpeg4fa {args.command}: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
