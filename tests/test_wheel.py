"""The built wheel is complete: ``mpeg4fa conformance`` runs its bundled suite (package
data) from an installed copy, outside the repository."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile


def test_conformance_runs_from_the_installed_wheel(tmp_path, project_root):
    # build from a copy of what the wheel is made of (setuptools leaves build/ behind)
    src = tmp_path / "src"
    shutil.copytree(project_root / "mpeg4fa", src / "mpeg4fa",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(project_root / name, src / name)
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q",
                    "-w", str(dist)], check=True, capture_output=True)
    [wheel] = dist.glob("mpeg4fa-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:  # a pure-Python wheel installs by unpacking
        names = zf.namelist()
        zf.extractall(site)
    assert "mpeg4fa/py.typed" in names
    assert "mpeg4fa/conformance/suite/manifest.json" in names
    # numba's compiled kernels of the checkout (cache=True keys them by the source file's
    # stamp, which the wheel keeps), so that the run does not spend minutes recompiling
    package = project_root / "mpeg4fa"
    for cached in [*package.rglob("__pycache__/*.nbi"), *package.rglob("__pycache__/*.nbc")]:
        target = site / "mpeg4fa" / cached.relative_to(package)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(cached, target)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run(
        [sys.executable, "-c", "import sys, mpeg4fa; from mpeg4fa.cli import main; "
         "print(mpeg4fa.__file__, file=sys.stderr); sys.exit(main(['conformance', '--json']))"],
        cwd=elsewhere, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stderr.strip().startswith(str(site))  # the wheel's copy, not the checkout
    report = json.loads(out.stdout)
    assert report["directory"].startswith(str(site))
    assert report["failed"] == 0 and report["passed"] == report["entries"] >= 30
