"""Reference-decoder speed: frames per second of the default head at 256², 512² and 1024²,
split into deformation (FAPs → meshes, mpeg4fa.animation) and rasterisation
(meshes → pixels, mpeg4fa.render).

Times are CPU time of this process (``time.process_time``), i.e. one core's work, so that a
busy shared machine does not count other processes' time; each is the best of ``--repeat``
passes (other processes still slow ours down through shared caches and clock). ``--json`` prints
``{"fps": {"256": …, "512": …, "1024": …}, "deform_ms": …, "raster_ms": {…}, …}`` (the
still-head case; ``still_head`` and ``turning_head`` hold both).

    .venv/bin/python benchmarks/render.py [--json] [--frames N]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.animation.individualise import default_head  # noqa: E402
from mpeg4fa.decoder.renderer import FaceRenderer  # noqa: E402
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams  # noqa: E402
from mpeg4fa.render import RenderCache, render  # noqa: E402

SIZES = (256, 512, 1024)
TARGET_FPS = {256: 300.0, 1024: 30.0}


def workload(n: int, turning: bool) -> list[FapFrame]:
    """``n`` frames cycling through the visemes and expressions, the jaw and the eyelids,
    with the head still or turning (±0.3 rad about the neck, FAP 49)."""
    frames = []
    for i in range(n):
        yaw = int(30000 * np.sin(i / 7.0)) if turning else 0  # AU = 1e-5 rad
        frames.append(FapFrame.from_dict(
            {3: 40 * (i % 5), 19: 20 * (i % 3), 20: 20 * (i % 3), 49: yaw},
            viseme=VisemeParams(i % 15, (i + 1) % 15, 32),
            expression=ExpressionParams(i % 7, 40)))
    return frames


def _best_ms(work, count: int, repeat: int) -> float:
    """CPU ms per item of ``work()`` (which does ``count`` items), best of ``repeat`` runs."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        work()
        best = min(best, (time.process_time() - t0) / count * 1000)
    return best


def _timed(n_frames: int, turning: bool, repeat: int) -> tuple[float, dict[int, float], int]:
    """Deformation ms/frame and rasterisation ms/frame per size, in the steady state, as the
    decoder (FaceRenderer) runs: image plane split into its unmoving part and the rest, a
    fresh layer cache per size, warmed by two frames outside the timing (that records the
    layers of what does not change, as the first frames of a long render do)."""
    renderer = FaceRenderer(default_head())
    frames = workload(n_frames, turning)
    renderer.frame(frames[0])  # numba compilation / cache load outside the timing
    meshes: list = []

    def deform() -> None:
        meshes[:] = [renderer.animator.meshes(f, split_plane=True) for f in frames]

    deform_ms = _best_ms(deform, n_frames, repeat)
    raster_ms = {}
    for size in SIZES:
        cache = RenderCache(capacity=8)  # as FaceRenderer: every mesh of a frame
        for k in range(2):
            render(meshes[k], renderer.camera, size, size, cache=cache)
        reps = max(8, round(n_frames * (256 / size) ** 2))

        def draw(size: int = size, cache: RenderCache = cache, reps: int = reps) -> None:
            for k in range(reps):
                render(meshes[k % n_frames], renderer.camera, size, size, cache=cache)

        raster_ms[size] = _best_ms(draw, reps, repeat)
    return deform_ms, raster_ms, sum(len(m.triangles) for m in meshes[0])


def measure(n_frames: int, repeat: int = 3) -> dict:
    result: dict = {"frames": n_frames, "repeat": repeat,
                    "targets_fps": {str(s): t for s, t in TARGET_FPS.items()},
                    "machine": _report.machine()}
    for name, turning in (("still_head", False), ("turning_head", True)):
        deform_ms, raster_ms, triangles = _timed(n_frames, turning, repeat)
        result[name] = {
            "fps": {str(s): 1000.0 / (deform_ms + raster_ms[s]) for s in SIZES},
            "deform_ms": deform_ms,
            "raster_ms": {str(s): raster_ms[s] for s in SIZES},
        }
        result["triangles"] = triangles
    # the headline numbers: a talking head without head motion (the paper's use)
    result["fps"] = result["still_head"]["fps"]
    result["deform_ms"] = result["still_head"]["deform_ms"]
    result["raster_ms"] = result["still_head"]["raster_ms"]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--frames", type=int, default=60, help="frames per measurement")
    parser.add_argument("--repeat", type=int, default=3, help="passes; the best counts")
    args = parser.parse_args()
    result = measure(args.frames, args.repeat)
    columns = ["head", "size", "fps", "deform ms", "raster ms", "target fps"]
    rows = [[name.replace("_", " "), f"{s}²", result[name]["fps"][str(s)],
             result[name]["deform_ms"], result[name]["raster_ms"][str(s)],
             TARGET_FPS.get(s, "—")]
            for name in ("still_head", "turning_head") for s in SIZES]
    if args.json:
        _report.emit_json(result)
    else:
        _report.print_table("mpeg4fa reference decoder (default head, one core)", columns,
                            rows)
    notes = (
        f"Default head ({result['triangles']} triangles: image plane without its fully "
        "transparent cells, mask, interior — mouth and eyeballs —, glasses overlay), "
        f"perspective camera, {result['frames']} frames cycling visemes, expressions, jaw "
        "and eyelids, decoded as `FaceRenderer` does (image plane split into its unmoving "
        "part and the rest). *still head*: no head rotation (the whole image plane is "
        "composited from cached fragment layers, `RenderCache`, recorded before the timing); "
        "*turning head*: a ±17° yaw every frame (the plane's unmoving part comes from its "
        "layer, the rest is rasterised every frame). CPU time of one process (one core) on a "
        f"shared 2-core machine, best of {result['repeat']} passes. *deform* = FAPs → meshes "
        "(mpeg4fa.animation), *raster* = meshes → pixels (mpeg4fa.render); the mask's and "
        "the mouth cavity's contours are anti-aliased (16 samples in the pixels their "
        "boundary edges cross, issue 22). Targets: ≥ 300 "
        "fps at 256², ≥ 30 fps at 1024² (the paper: 300 fps with OpenGL hardware, 20 fps in "
        "software). Verdicts at 256²: "
        + "; ".join(f"{name.replace('_', ' ')} {result[name]['fps']['256']:.0f} fps "
                    f"({'met' if result[name]['fps']['256'] >= TARGET_FPS[256] else 'NOT met'})"
                    for name in ("still_head", "turning_head"))
        + f" (load average during the run {os.getloadavg()[0]:.1f} on 2 cores).")
    _report.update_section("render", _report.markdown_table(columns, rows) + "\n\n" + notes)


if __name__ == "__main__":
    main()
