"""Reference-decoder speed: frames per second of the default head at 256², 512² and 1024²,
split into deformation (FAPs → meshes, mpeg4fa.animation) and rasterisation
(meshes → pixels, mpeg4fa.render).

Times are CPU time of this process (``time.process_time``), i.e. one core's work, so that a
busy shared machine does not count other processes' time. ``--json`` prints
``{"fps": {"256": …, "512": …, "1024": …}, "deform_ms": …, "raster_ms": {…}, …}``.

    .venv/bin/python benchmarks/render.py [--json] [--frames N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams  # noqa: E402
from mpeg4fa.fdp.head_model import default_head  # noqa: E402
from mpeg4fa.render import render  # noqa: E402
from mpeg4fa.render.decoder import FaceRenderer  # noqa: E402

SIZES = (256, 512, 1024)
TARGET_FPS = {256: 300.0, 1024: 30.0}


def workload(n: int) -> list[FapFrame]:
    """``n`` frames cycling through the visemes and expressions, the jaw and a head turn."""
    frames = []
    for i in range(n):
        yaw = int(30000 * np.sin(i / 7.0))  # ±0.3 rad (FAP 49, AU = 1e-5 rad)
        frames.append(FapFrame.from_dict(
            {3: 40 * (i % 5), 19: 20 * (i % 3), 20: 20 * (i % 3), 49: yaw},
            viseme=VisemeParams(i % 15, (i + 1) % 15, 32),
            expression=ExpressionParams(i % 7, 40)))
    return frames


def measure(n_frames: int) -> dict:
    renderer = FaceRenderer(default_head())
    frames = workload(n_frames)
    renderer.frame(frames[0])  # numba compilation / cache load outside the timing
    t0 = time.process_time()
    meshes = [renderer.animator.meshes(f) for f in frames]
    deform_ms = (time.process_time() - t0) / n_frames * 1000
    raster_ms = {}
    for size in SIZES:
        render(meshes[0], renderer.camera, size, size)
        reps = max(1, round(n_frames * (256 / size) ** 2))
        t0 = time.process_time()
        for k in range(reps):
            render(meshes[k % n_frames], renderer.camera, size, size)
        raster_ms[size] = (time.process_time() - t0) / reps * 1000
    fps = {str(s): 1000.0 / (deform_ms + raster_ms[s]) for s in SIZES}
    return {
        "fps": fps,
        "deform_ms": deform_ms,
        "raster_ms": {str(s): raster_ms[s] for s in SIZES},
        "raster_fps": {str(s): 1000.0 / raster_ms[s] for s in SIZES},
        "triangles": sum(len(m.triangles) for m in meshes[0]),
        "frames": n_frames,
        "targets_fps": {str(s): t for s, t in TARGET_FPS.items()},
        "machine": _report.machine(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--frames", type=int, default=60, help="frames per measurement")
    args = parser.parse_args()
    result = measure(args.frames)
    columns = ["size", "fps", "deform ms", "raster ms", "raster-only fps", "target fps"]
    rows = [[f"{s}²", result["fps"][str(s)], result["deform_ms"], result["raster_ms"][str(s)],
             result["raster_fps"][str(s)], TARGET_FPS.get(s, "—")] for s in SIZES]
    if args.json:
        _report.emit_json(result)
    else:
        _report.print_table("mpeg4fa reference decoder (default head, one core)", columns,
                            rows)
    _report.update_section("render", _report.markdown_table(columns, rows) + (
        f"\n\nDefault head ({result['triangles']} triangles: image plane, mouth cavity, mask), "
        f"perspective camera, {result['frames']} frames cycling visemes, expressions, jaw, "
        "eyelids and a ±17° head turn. CPU time of one process (one core). *deform* = FAPs → "
        "meshes (mpeg4fa.animation, the same for every size), *raster* = meshes → pixels "
        "(mpeg4fa.render). Targets: ≥ 300 fps at 256², ≥ 30 fps at 1024² (the paper: 300 fps "
        "with OpenGL hardware, 20 fps in software)."))


if __name__ == "__main__":
    main()
