"""The record the rasteriser draws: a triangle mesh with one RGB texture and optional alpha."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import RenderError

__all__ = ["TexturedMesh"]


@dataclass
class TexturedMesh:
    """A textured triangle mesh in model space.

    * ``vertices`` — ``(V, 3)`` float32, millimetres;
    * ``triangles`` — ``(T, 3)`` int32 indices into ``vertices``;
    * ``uv`` — ``(V, 2)`` float32 texture coordinates in [0, 1], ``v = 0`` at the top row
      of ``texture`` (image convention, not OpenGL's);
    * ``texture`` — ``(H, W, 3)`` uint8 RGB;
    * ``alpha`` — ``(H, W)`` uint8 or ``None`` (opaque); it multiplies the pixel coverage when
      the mesh is composited over what lies behind it;
    * ``smooth_edges`` — anti-alias the mesh's boundary edges (edges of one triangle only:
      its contour and holes): the pixels they cross are sampled at 16 points with exact
      coverage and depth, and get the mean of the samples (:mod:`mpeg4fa.render.rasterizer`).

    Arrays are converted to these dtypes (C-contiguous) on construction; shapes and index
    ranges are checked and a :class:`RenderError` names what is wrong.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    texture: np.ndarray
    alpha: np.ndarray | None = None
    smooth_edges: bool = False

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32)
        self.uv = np.ascontiguousarray(self.uv, dtype=np.float32)
        self.texture = np.ascontiguousarray(self.texture)
        self.smooth_edges = bool(self.smooth_edges)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise RenderError(f"vertices must be (V, 3), got {self.vertices.shape}")
        n = self.vertices.shape[0]
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise RenderError(f"triangles must be (T, 3), got {self.triangles.shape}")
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= n):
            raise RenderError(f"triangle indices must lie in 0..{n - 1}")
        if self.uv.shape != (n, 2):
            raise RenderError(f"uv must be ({n}, 2), got {self.uv.shape}")
        if not (np.isfinite(self.vertices).all() and np.isfinite(self.uv).all()):
            raise RenderError("vertices and uv must be finite")
        if (self.texture.dtype != np.uint8 or self.texture.ndim != 3
                or self.texture.shape[2] != 3 or 0 in self.texture.shape):
            raise RenderError(f"texture must be a non-empty (H, W, 3) uint8 array, got "
                              f"{self.texture.shape} {self.texture.dtype}")
        if self.alpha is not None:
            self.alpha = np.ascontiguousarray(self.alpha)
            if self.alpha.dtype != np.uint8 or self.alpha.shape != self.texture.shape[:2]:
                raise RenderError(f"alpha must be {self.texture.shape[:2]} uint8, got "
                                  f"{self.alpha.shape} {self.alpha.dtype}")

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lo, hi)`` of the vertices, mm (float64)."""
        if not len(self.vertices):
            raise RenderError("an empty mesh has no bounds")
        v = self.vertices.astype(np.float64)
        return v.min(axis=0), v.max(axis=0)
