"""Make docs/img/demo-strip.png: every 6th frame (0.2 s apart) of the first 2.4 s of the
demo MP4, with their times, from a finished `mpeg4fa demo -o DIR`.

Usage: python scripts/make_demo_strip.py [DIR]   (default demo-out)
"""

from __future__ import annotations

import sys
from pathlib import Path

import av
from PIL import Image, ImageDraw

STEP, COUNT, COLUMNS = 6, 12, 6


def main() -> None:
    src = Path(sys.argv[1] if len(sys.argv) > 1 else "demo-out") / "demo.mp4"
    frames = []
    with av.open(str(src)) as container:
        stream = container.streams.video[0]
        rate = float(stream.average_rate)
        for i, frame in enumerate(container.decode(stream)):
            if i % STEP == 0:
                frames.append((i / rate, frame.to_image()))
            if len(frames) == COUNT:
                break
    w, h = frames[0][1].size
    rows = -(-len(frames) // COLUMNS)
    sheet = Image.new("RGB", (COLUMNS * w, rows * (h + 16)), "white")
    draw = ImageDraw.Draw(sheet)
    for k, (t, img) in enumerate(frames):
        x, y = (k % COLUMNS) * w, (k // COLUMNS) * (h + 16)
        sheet.paste(img, (x, y + 16))
        draw.text((x + 4, y + 2), f"{t:.1f} s", fill="black")
    out = Path(__file__).resolve().parents[1] / "docs" / "img" / "demo-strip.png"
    sheet.save(out)
    print(out)


if __name__ == "__main__":
    main()
