"""Bit-exactness of the rasteriser: a fixed scene hashes to a committed value, and the compiled
kernels contain no fused multiply-add (which would change float rounding between CPUs)."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import textwrap

import numpy as np

from mpeg4fa.render import Camera, TexturedMesh, render


def scene() -> list[TexturedMesh]:
    """A procedural scene: a tilted, alpha-ramped, perspective-textured sheet in front of a
    plane that reaches behind the camera (near-plane clipping)."""
    yy, xx = np.mgrid[0:96, 0:128]
    tex = np.stack([(xx * 2) % 256, (yy * 5) % 256, ((xx // 8 + yy // 8) % 2) * 200 + 30],
                   axis=-1).astype(np.uint8)
    alpha = np.clip(np.abs(xx - 64) * 6, 0, 255).astype(np.uint8)
    t = np.linspace(0.0, 1.0, 9)
    u, v = np.meshgrid(t, t)
    sheet = np.stack([(u - 0.5) * 80, (0.5 - v) * 60, 20 * np.sin(u * 3) - 10 * v], axis=-1)
    idx = np.arange(81).reshape(9, 9)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    floor = np.array([[-400, -40, 300], [400, -40, 300], [400, -40, -900], [-400, -40, -900]])
    return [
        TexturedMesh(floor, [[0, 1, 2], [0, 2, 3]], [[0, 1], [1, 1], [1, 0], [0, 0]], tex),
        TexturedMesh(sheet.reshape(-1, 3), tris, np.stack([u.ravel(), v.ravel()], 1), tex,
                     alpha),
    ]


#: SHA-256 of the scene's frames; a change here changes every golden frame.
SCENE_SHA256 = {
    "perspective": "28d38b44d4479030f3001f944f03f510e0290d8a2bb270e3c875f4ce848ff450",
    "orthographic": "e3f4bfd4d41cc1cab7107c0416b168ea34c661687339ff6e2e14b08785c3a6ad",
}


def scene_digest(kind: str) -> str:
    if kind == "perspective":
        cam = Camera.perspective((30, 25, 160), (0, 0, 0), fov_y=50, near=2.0)
    else:
        cam = Camera.orthographic((30, 25, 160), (0, 0, 0), height=110.0)
    img = render(scene(), cam, 160, 120, background=(10, 20, 30))
    return hashlib.sha256(img.tobytes()).hexdigest()


def test_scene_hashes_are_the_committed_values():
    for kind, want in SCENE_SHA256.items():
        assert scene_digest(kind) == want, kind


def test_rendering_twice_gives_the_same_bits():
    assert scene_digest("perspective") == scene_digest("perspective")


_FMA = re.compile(r"\b(v?f(n)?m(add|sub)\w*|fml[as]\w*)\b", re.I)


def test_kernels_compile_without_fused_multiply_add(tmp_path):
    # Inspection needs a fresh compilation (cached machine code cannot be inspected), hence a
    # subprocess with its own numba cache directory.
    code = textwrap.dedent("""
        import numpy as np
        from mpeg4fa.render import rasterizer as r
        from mpeg4fa.render import TexturedMesh, Camera
        m = TexturedMesh(np.eye(3), [[0, 1, 2]], np.zeros((3, 2)), np.zeros((2, 2, 3), np.uint8))
        cam = Camera.perspective((0, 0, 5), (0, 0, 0))
        r.render([m], cam, 8, 8)
        r.render([TexturedMesh(m.vertices, m.triangles, m.uv, m.texture,
                               np.zeros((2, 2), np.uint8))], cam, 8, 8)
        r.render([TexturedMesh(m.vertices, m.triangles, m.uv, m.texture, smooth_edges=True)],
                 cam, 8, 8)
        cam.project(np.zeros((1, 3)), 8, 8)
        for f in (r._draw_mesh, r.project_points, r._mark_edge_pixels):
            for sig in f.signatures:
                print(f.inspect_asm(sig))
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout
    assert "roundsd" in out or "frintm" in out or len(out) > 10000  # real machine code
    assert not _FMA.findall(out)
