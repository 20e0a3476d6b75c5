"""Edge quality of the reference decoder (issue 22): the largest colour step across the mask
contour and inside the face, the seam over the photo's own steps, and the error of the
contour pixels against exact coverage, at every viseme (0–14) and expression (60 %), at
256² and 512² (definitions: mpeg4fa/_tools/render_quality.py and docs/benchmarks.md).

    .venv/bin/python benchmarks/render_quality.py [--json] [--sizes 256 512]
        [--section render-quality]
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa._tools.render_quality import FRAMES, TURNS, bounds, measure  # noqa: E402
from mpeg4fa.animation.individualise import default_head  # noqa: E402
from mpeg4fa.decoder.renderer import FaceRenderer  # noqa: E402

COLUMNS = ["frame", "size", "contour step", "seam", "turn step", "gap mm", "mouth step",
           "interior step", "(photo)", "outer err mean/max", "mouth err mean/max"]


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    parser.add_argument("--section", default="render-quality",
                        help="section of docs/benchmarks.md to write")
    args = parser.parse_args()
    head = default_head()
    result: dict = {"commit": _commit(), "machine": _report.machine(), "sizes": {}}
    rows = []
    for size in args.sizes:
        res = measure(FaceRenderer(head, size))
        result["sizes"][str(size)] = {k: dataclasses.asdict(q) for k, q in res.items()}
        for spec in FRAMES:
            q = res[spec]
            rows.append([TURNS.get(spec, spec), f"{size}²", q.contour_step, q.seam, q.turn_step,
                         f"{q.gap_mm:.1f}", q.mouth_step,
                         q.interior_step, q.interior_photo_step,
                         f"{q.outer_error_mean:.2f} / {q.outer_error_max}",
                         f"{q.mouth_error_mean:.2f} / {q.mouth_error_max}"])
        worst = {f: max(getattr(q, f) for q in res.values())
                 for f in ("contour_step", "seam", "turn_step", "gap_mm", "mouth_step",
                           "interior_step",
                           "interior_photo_step", "outer_error_max", "mouth_error_max")}
        rows.append(["**largest**", f"{size}²", worst["contour_step"], worst["seam"],
                     worst["turn_step"], f"{worst['gap_mm']:.1f}", worst["mouth_step"],
                     worst["interior_step"], worst["interior_photo_step"],
                     f"— / {worst['outer_error_max']}", f"— / {worst['mouth_error_max']}"])
        result["sizes"][str(size)]["largest"] = worst
    if args.json:
        _report.emit_json(result)
    else:
        _report.print_table("edge quality of the reference decoder", COLUMNS, rows)
    verdicts = []
    for size, data in result["sizes"].items():
        for turns in (False, True):
            specs = [k for k in FRAMES if (k in TURNS) == turns]
            for name, bound in bounds(int(size), specs[0]).items():
                got = max(data[k][name] for k in specs)
                verdicts.append(f"{size}² {'head turns' if turns else 'face'} "
                                f"{name.replace('_', ' ')} ≤ {bound}: {got:.4g} "
                                f"({'met' if got <= bound else 'NOT met'})")
    notes = (f"Commit {result['commit']}; default head, default camera, grey background; "
             "visemes at full blend, expressions at intensity 38 (60 % of 63), head turns at "
             "the limits of a talk. Steps and "
             "errors are max-over-RGB differences (0..255); bands and interior as defined in "
             "the section *Edge quality: definitions* above. Verdicts: "
             + "; ".join(verdicts) + ".")
    _report.update_section(args.section, _report.markdown_table(COLUMNS, rows) + "\n\n" + notes)


if __name__ == "__main__":
    main()
