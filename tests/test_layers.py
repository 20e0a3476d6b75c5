"""The package's layers only point down (docs/architecture.md, "Layers").

Every ``import`` statement of every module (at module top or inside a function: a lazy
import is still a dependency) is mapped from the importing module's layer to the imported
module's layer; an import of a higher layer, or of a different package on the same layer,
fails the test. Importing the root package itself (``import mpeg4fa``,
``from mpeg4fa import __version__``) is not an edge: Python has imported it before any of
its submodules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import mpeg4fa

PACKAGE = Path(mpeg4fa.__file__).resolve().parent

#: Bottom to top; packages on one line are peers and do not import each other.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "packet"),
    ("_bytes", "_kernels"),  # the bounds-checked byte reader, LEB128, text/JSON files │
    #                         kernels run as plain Python or numba
    ("probe",),           # format detection and the ``inspect`` registry
    ("fap",),
    ("fdp",),
    ("render",),          # the rasteriser: meshes, camera, pixels
    ("capture", "speech", "animation"),
    ("container",),
    ("decoder",),         # FAP frames + head + speech → pictures, MP4
    ("conformance", "pipeline"),
    ("web", "_tools"),
    ("cli",),
    ("",),                # mpeg4fa itself: __init__ (mpeg4fa.open, mpeg4fa.talk), __main__
]
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def top_package(module: str) -> str:
    """``mpeg4fa.fap.fba.decoder`` → ``fap``; ``mpeg4fa`` / ``mpeg4fa.__main__`` → ``""``."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return ""
    return parts[1]


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every mpeg4fa module that ``path`` imports."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base == "mpeg4fa":  # from mpeg4fa import fap (a module), __version__ (not)
                out += [(node.lineno, f"mpeg4fa.{a.name}") for a in node.names
                        if (PACKAGE / a.name).is_dir() or (PACKAGE / f"{a.name}.py").exists()]
            else:
                out.append((node.lineno, base))
    return sorted((line, m) for line, m in out if m.startswith("mpeg4fa."))


def upward_edges() -> list[str]:
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        src = top_package(module_name(path))
        for line, target in imported_modules(path):
            dst = top_package(target)
            if dst not in RANK:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {target} has no layer")
            elif dst != src and RANK[dst] >= RANK[src]:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {src or 'mpeg4fa'} "
                           f"imports {target} (layer {RANK[dst]} ≥ {RANK[src]})")
    return bad


def test_every_package_has_a_layer():
    packages = {p.name for p in PACKAGE.iterdir()
                if (p / "__init__.py").exists() or (p.suffix == ".py" and p.stem != "__init__")}
    packages = {p.removesuffix(".py") for p in packages} - {"__main__"}
    assert packages <= set(RANK), packages - set(RANK)


def test_imports_only_point_down():
    assert upward_edges() == []


def test_the_checker_sees_lazy_and_relative_imports(tmp_path, monkeypatch):
    """The walk finds imports inside functions and resolves ``from .. import``: a module of
    ``fap`` importing ``render`` lazily is reported."""
    fake = tmp_path / "mpeg4fa"
    (fake / "fap").mkdir(parents=True)
    for init in (fake / "__init__.py", fake / "fap" / "__init__.py"):
        init.write_text("")
    (fake / "fap" / "bad.py").write_text(
        "def f():\n    from mpeg4fa.decoder import renderer\n    from ..cli import main\n"
        "from . import tables\n")
    monkeypatch.setattr(f"{__name__}.PACKAGE", fake)
    assert imported_modules(fake / "fap" / "bad.py") == [
        (2, "mpeg4fa.decoder"), (3, "mpeg4fa.cli"), (4, "mpeg4fa.fap")]
    assert [e.split(": ", 1)[1] for e in upward_edges()] == [
        f"fap imports mpeg4fa.decoder (layer {RANK['decoder']} ≥ {RANK['fap']})",
        f"fap imports mpeg4fa.cli (layer {RANK['cli']} ≥ {RANK['fap']})"]
