"""Contact sheets of the reference decoder: every viseme, every expression and head turns of
the default head at 256², labelled — ``docs/img/visemes.png``, ``docs/img/expressions.png``
and ``docs/img/head-turns.png``.

    python -m mpeg4fa._tools.contact_sheet [OUT_DIR] [--size 512]

(``--size``: pictures of that many pixels a side instead, to look at the details.)
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from mpeg4fa.decoder.renderer import DEFAULT_SIZE, FaceRenderer
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams
from mpeg4fa.fap.tables import EXPRESSIONS, MAX_BLEND, MAX_INTENSITY, VISEMES

LABEL_PX = 18
DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img"


def sheet(pictures: list[np.ndarray], labels: list[str], columns: int) -> Image.Image:
    """Pictures in a grid, each with its label in a strip above it (white on black)."""
    h, w = pictures[0].shape[:2]
    rows = math.ceil(len(pictures) / columns)
    out = Image.new("RGB", (columns * w, rows * (h + LABEL_PX)), (0, 0, 0))
    draw = ImageDraw.Draw(out)
    for k, (pic, label) in enumerate(zip(pictures, labels, strict=True)):
        x, y = (k % columns) * w, (k // columns) * (h + LABEL_PX)
        draw.text((x + 4, y + 3), label, fill=(255, 255, 255))
        out.paste(Image.fromarray(pic), (x, y + LABEL_PX))
    return out


def _degrees_au(deg: float) -> int:
    """An angle in degrees as FAP angle units (1e-5 rad)."""
    return round(math.radians(deg) * 1e5)


def viseme_sheet(renderer: FaceRenderer) -> Image.Image:
    pics, labels = [], []
    for v in VISEMES:
        frame = FapFrame.from_dict({}, viseme=VisemeParams(v.number, v.number, MAX_BLEND))
        pics.append(renderer.frame(frame))
        labels.append(f"{v.number} {v.name} ({' '.join(v.examples) or 'silence'})")
    return sheet(pics, labels, 5)


def expression_sheet(renderer: FaceRenderer) -> Image.Image:
    pics, labels = [], []
    for e in EXPRESSIONS:
        frame = FapFrame.from_dict({}, expression=ExpressionParams(e.number, MAX_INTENSITY))
        pics.append(renderer.frame(frame))
        labels.append(f"{e.number} {e.name} (intensity {MAX_INTENSITY})")
    return sheet(pics, labels, 4)


#: The head turns of the head-turn sheet: the limits a talk uses (issue 22: yaw ±20°,
#: pitch ±15°, roll ±10°), one axis at a time, then two corners with all three at once.
HEAD_TURNS: tuple[tuple[str, dict[int, float]], ...] = (
    ("yaw -20", {49: -20.0}), ("yaw +20", {49: 20.0}),
    ("pitch -15", {48: -15.0}), ("pitch +15", {48: 15.0}),
    ("roll -10", {50: -10.0}), ("roll +10", {50: 10.0}),
    ("yaw -20 pitch -15 roll -10", {49: -20.0, 48: -15.0, 50: -10.0}),
    ("yaw +20 pitch +15 roll +10", {49: 20.0, 48: 15.0, 50: 10.0}),
)


def head_turn_frame(degrees: dict[int, float], **high: object) -> FapFrame:
    """A frame turning the head by ``degrees`` (FAP number 48..50 → degrees)."""
    return FapFrame.from_dict({fap: _degrees_au(deg) for fap, deg in degrees.items()}, **high)


def head_turn_sheet(renderer: FaceRenderer) -> Image.Image:
    pics, labels = [renderer.frame(None)], ["neutral"]
    for name, degrees in HEAD_TURNS:
        pics.append(renderer.frame(head_turn_frame(degrees)))
        labels.append(name + " deg")
    talk = {"viseme": VisemeParams(10, 10, MAX_BLEND),
            "expression": ExpressionParams(1, MAX_INTENSITY)}
    pics.append(renderer.frame(head_turn_frame({49: 20.0, 48: -10.0}, **talk)))
    labels.append("joy, aa, yaw +20 pitch -10")
    return sheet(pics, labels, 5)


def main(argv: list[str] | None = None) -> int:
    from mpeg4fa.animation.individualise import default_head

    parser = argparse.ArgumentParser(description="Write the decoder's contact sheets.")
    parser.add_argument("directory", nargs="?", default=str(DOCS_IMG))
    parser.add_argument("--size", type=int, default=DEFAULT_SIZE, help="picture side, px")
    args = parser.parse_args(argv)
    out = Path(args.directory)
    out.mkdir(parents=True, exist_ok=True)
    renderer = FaceRenderer(default_head(), args.size)
    viseme_sheet(renderer).save(out / "visemes.png", optimize=True)
    expression_sheet(renderer).save(out / "expressions.png", optimize=True)
    head_turn_sheet(renderer).save(out / "head-turns.png", optimize=True)
    print(f"wrote {out / 'visemes.png'}, {out / 'expressions.png'} and "
          f"{out / 'head-turns.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
