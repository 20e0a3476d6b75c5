"""The curated public surface (issue #20 item 5): every public module — one whose dotted
name has no part starting with ``_`` — says what it exports in ``__all__``, and every name
listed there exists (lazy names of a facade's ``__getattr__`` included)."""

from __future__ import annotations

import importlib
from pathlib import Path

import mpeg4fa

PACKAGE = Path(mpeg4fa.__file__).resolve().parent


def public_modules() -> list[str]:
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if not any(p.startswith("_") for p in parts):
            names.append(".".join(parts))
    return names


def test_the_walk_sees_the_package():
    modules = public_modules()
    assert {"mpeg4fa", "mpeg4fa.probe", "mpeg4fa.fap.fba.decoder", "mpeg4fa.cli.inspect"} \
        <= set(modules)
    assert not any(part.startswith("_") for m in modules for part in m.split("."))


def test_every_public_module_lists_names_that_exist():
    missing, undefined = [], []
    for name in public_modules():
        module = importlib.import_module(name)
        exported = getattr(module, "__all__", None)
        if exported is None:
            missing.append(name)
            continue
        assert len(set(exported)) == len(exported), f"{name}: a name listed twice"
        undefined += [f"{name}.{n}" for n in exported if not hasattr(module, n)]
    assert missing == []
    assert undefined == []
