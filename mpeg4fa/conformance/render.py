"""Golden frames: SHA-256 of selected frames of every golden FAP stream of the conformance
suite, decoded by the reference decoder at 256×256 with the default head.

``frames.json`` of the suite (written by ``python -m mpeg4fa._tools.render_golden --write``) lists,
for each FAP stream named by an entry of the suite's ``manifest.json``, the stream's own
SHA-256 and the SHA-256 of the RGB bytes (row-major, ``(256, 256, 3)`` uint8) of frames
0, n/4, n/2, 3n/4 and n − 1. :func:`check` is the conformance checker of kind
``render-golden`` (one manifest entry ``{"kind": "render-golden", "frames": "frames.json",
"checker_module": "mpeg4fa.conformance.render"}``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from mpeg4fa._bytes import read_json
from mpeg4fa.conformance.runner import Check, load_manifest, register_checker, resolve
from mpeg4fa.decoder.renderer import DEFAULT_SIZE, FaceRenderer, held_frames
from mpeg4fa.errors import FileFormatError
from mpeg4fa.fap.codecs import decode_any
from mpeg4fa.render.composite import DEFAULT_BACKGROUND

__all__ = ["FRAMES_FILE", "STREAM_KINDS", "check", "default_renderer", "frame_digest",
           "golden_streams", "load_frames", "selected_frames", "stream_digests"]

FRAMES_FILE = "frames.json"
#: Manifest kinds whose entries carry a FAP stream, and how to decode it.
STREAM_KINDS: dict[str, str] = {
    "fba-golden": "strict", "raw-golden": "strict", "dct-golden": "strict",
    "fba-epf": "strict", "fba-resync": "resync", "dct-resync": "resync",
}


def selected_frames(n: int) -> list[int]:
    """The frame indices whose pictures are hashed: 0, n/4, n/2, 3n/4, n − 1."""
    return sorted({0, n // 4, n // 2, (3 * n) // 4, max(n - 1, 0)}) if n else []


def frame_digest(picture) -> str:
    return hashlib.sha256(picture.tobytes()).hexdigest()


def stream_digests(renderer: FaceRenderer, data: bytes, errors: str) -> tuple[int, dict]:
    """Frame count and ``{index: sha256}`` of the selected frames of one FAP stream."""
    seq = decode_any(data, errors)
    wanted = set(selected_frames(len(seq)))
    digests = {}
    for i, frame in enumerate(held_frames(seq)):
        if i in wanted:
            digests[str(i)] = frame_digest(renderer.frame(frame))
    return len(seq), digests


def golden_streams(root: Path) -> list[tuple[str, str, str]]:
    """``(name, path relative to root, errors mode)`` of every FAP stream in the manifest."""
    out = []
    for entry in load_manifest(root)["entries"]:
        errors = STREAM_KINDS.get(entry.get("kind", ""))
        rel = entry.get("stream") or entry.get("fba")
        if errors and rel:
            out.append((str(entry.get("name") or rel), rel, errors))
    return out


def default_renderer() -> FaceRenderer:
    """The golden-frame decoder: default head, default camera, grey, 256×256."""
    from mpeg4fa.animation.individualise import default_head

    return FaceRenderer(default_head(), DEFAULT_SIZE, background=DEFAULT_BACKGROUND)


def load_frames(path: Path) -> dict:
    golden = read_json(path)
    if not isinstance(golden, dict) or not isinstance(golden.get("streams"), list) \
            or golden.get("size") != DEFAULT_SIZE:
        raise FileFormatError(f"not a {DEFAULT_SIZE}×{DEFAULT_SIZE} golden-frame file",
                              path=str(path))
    return golden


def check(entry: dict, root: Path) -> list[Check]:
    """Checker of kind ``render-golden``: one check per stream of the golden-frame file."""
    golden = load_frames(resolve(root, entry.get("frames", FRAMES_FILE)))
    renderer = default_renderer()
    checks = []
    for item in golden["streams"]:
        path = resolve(root, item["stream"])
        if not path.exists():
            checks.append(Check(item["name"], None, f"stream {item['stream']} not available"))
            continue
        data = path.read_bytes()
        if hashlib.sha256(data).hexdigest() != item["stream_sha256"]:
            checks.append(Check(item["name"], False, "stream bytes changed since the golden "
                                                     "frames were made"))
            continue
        n, digests = stream_digests(renderer, data, item["errors"])
        bad = [k for k, v in item["selected"].items() if digests.get(k) != v]
        detail = (f"{len(digests)} of {n} frames identical" if not bad and n == item["frames"]
                  else f"frames {', '.join(bad)} differ" if bad else f"{n} frames, expected "
                  f"{item['frames']}")
        checks.append(Check(item["name"], not bad and n == item["frames"], detail))
    return checks


register_checker("render-golden", check)
