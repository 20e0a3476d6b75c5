"""Write or verify the golden frames of the conformance suite (``frames.json``, checked by
:mod:`mpeg4fa.conformance.render`): ``python -m mpeg4fa._tools.render_golden [DIR] --write``."""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from mpeg4fa.conformance.render import (
    FRAMES_FILE,
    check,
    default_renderer,
    golden_streams,
    stream_digests,
)
from mpeg4fa.conformance.runner import DEFAULT_DIR, resolve
from mpeg4fa.decoder.renderer import DEFAULT_SIZE
from mpeg4fa.render.composite import DEFAULT_BACKGROUND


def build(root: Path = DEFAULT_DIR) -> dict:
    """The content of ``frames.json`` for the suite at ``root``."""
    renderer = default_renderer()
    streams = []
    for name, rel, errors in golden_streams(root):
        data = resolve(root, rel).read_bytes()
        n, digests = stream_digests(renderer, data, errors)
        streams.append({"name": name, "stream": rel, "errors": errors,
                        "stream_sha256": hashlib.sha256(data).hexdigest(), "frames": n,
                        "selected": digests})
    return {"suite": "mpeg4fa reference-decoder golden frames", "version": 1,
            "generator": "python -m mpeg4fa._tools.render_golden --write",
            "size": DEFAULT_SIZE, "head": "default", "camera": "default perspective",
            "background": list(DEFAULT_BACKGROUND), "streams": streams}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write or verify the suite's frames.json.")
    parser.add_argument("directory", nargs="?", default=str(DEFAULT_DIR))
    parser.add_argument("--write", action="store_true", help="regenerate the file")
    args = parser.parse_args(argv)
    root = Path(args.directory)
    if args.write:
        (root / FRAMES_FILE).write_text(json.dumps(build(root), indent=1) + "\n")
        print(f"wrote {root / FRAMES_FILE}")
        return 0
    results = check({"frames": FRAMES_FILE}, root)
    for c in results:
        print(f"{'pass' if c.passed else 'NOT RUN' if c.passed is None else 'FAIL'}  {c.label}: "
              f"{c.detail}")
    return 0 if results and all(c.passed is True for c in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
