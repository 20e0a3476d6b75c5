"""Orthographic and perspective look-at cameras.

A camera maps a model point ``p`` (mm) to view coordinates with the orthonormal look-at basis
``right, up, forward``: ``x = right·(p - eye)``, ``y = up·(p - eye)``, ``d = forward·(p - eye)``
(``d`` > 0 in front of the camera). In a ``width × height`` viewport with pixel ``(i, j)``
covering ``[i, i+1) × [j, j+1)`` and ``j`` growing downwards, a point lands at

* orthographic: ``(width/2 + k·x, height/2 - k·y)`` with ``k = height / self.height`` px/mm;
* perspective:  ``(width/2 + k·x/d, height/2 - k·y/d)`` with ``k = (height/2) / tan(fov_y/2)``.

Every quantity is computed with IEEE-754 binary64 ``+ − × ÷ √`` only, in a fixed order; the
tangent is a fixed Taylor evaluation (:func:`_tan`) rather than the platform's libm, so a camera
gives the same bits on every machine (see docs/conformance.md, render section).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import RenderError

__all__ = ["Camera", "Vec3"]

Vec3 = tuple[float, float, float]


def _vec(name: str, value: object) -> Vec3:
    try:
        x, y, z = (float(c) for c in value)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise RenderError(f"camera {name} must be three numbers, got {value!r}") from exc
    if not all(math.isfinite(c) for c in (x, y, z)):
        raise RenderError(f"camera {name} must be finite, got {value!r}")
    return (x, y, z)


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec3, what: str) -> Vec3:
    n = math.sqrt(_dot(a, a))
    if not n > 1e-12:
        raise RenderError(f"camera {what} is degenerate")
    return (a[0] / n, a[1] / n, a[2] / n)


@functools.lru_cache(maxsize=64)
def _tan(x: float) -> float:
    """tan(x) for 0 < x < π/2 from 30 Taylor terms of sin and cos, in a fixed order
    (above π/4 as 1 / tan(π/2 − x), where the series converges fast).

    libm's ``tan`` is not required to be correctly rounded and differs between platforms by
    an ulp now and then; this evaluation uses only IEEE-754 basic operations, so it does not.
    """
    if x > math.pi / 4:
        return 1.0 / _tan(math.pi / 2 - x)
    x2 = x * x
    s, c = x, 1.0
    ts, tc = x, 1.0
    for k in range(1, 31):
        ts = -ts * x2 / ((2 * k) * (2 * k + 1))
        tc = -tc * x2 / ((2 * k - 1) * (2 * k))
        s += ts
        c += tc
    return s / c


@dataclass(frozen=True)
class Camera:
    """A look-at camera; ``kind`` is ``"orthographic"`` or ``"perspective"``.

    ``height`` is the visible height in mm (orthographic), ``fov_y`` the vertical field of view
    in degrees (perspective). ``near`` (mm, along the view direction) clips what is closer.
    """

    kind: str
    eye: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    height: float = 250.0
    fov_y: float = 30.0
    near: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("orthographic", "perspective"):
            raise RenderError(f"camera kind must be orthographic or perspective, not {self.kind!r}")
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, _vec(name, getattr(self, name)))
        if not (math.isfinite(self.height) and self.height > 0):
            raise RenderError(f"orthographic height must be positive, got {self.height}")
        if not 0 < self.fov_y < 179:
            raise RenderError(f"fov_y must lie in (0, 179) degrees, got {self.fov_y}")
        if not (math.isfinite(self.near) and (self.near > 0 or self.kind == "orthographic")):
            raise RenderError(f"near plane must be positive for perspective, got {self.near}")
        self.basis()  # validates eye != target and up not parallel to the view direction

    @classmethod
    def orthographic(cls, eye: Vec3, target: Vec3, up: Vec3 = (0.0, 1.0, 0.0), *,
                     height: float, near: float = -1e6) -> Camera:
        """Parallel projection showing ``height`` mm vertically; by default nothing is clipped
        in front of the eye (``near`` = −1e6 mm)."""
        return cls("orthographic", eye, target, up, height=float(height), near=float(near))

    @classmethod
    def perspective(cls, eye: Vec3, target: Vec3, up: Vec3 = (0.0, 1.0, 0.0), *,
                    fov_y: float = 30.0, near: float = 1.0) -> Camera:
        """Pin-hole projection with vertical field of view ``fov_y`` degrees."""
        return cls("perspective", eye, target, up, fov_y=float(fov_y), near=float(near))

    @classmethod
    def frame_box(cls, lo: Vec3, hi: Vec3, *, kind: str = "orthographic",
                  direction: Vec3 = (0.0, 0.0, 1.0), up: Vec3 = (0.0, 1.0, 0.0),
                  margin: float = 1.1, aspect: float = 1.0, fov_y: float = 30.0) -> Camera:
        """A camera on the ``direction`` side of the box ``lo..hi`` (mm) looking at its centre,
        so that the box, enlarged by ``margin``, just fills a viewport of ``aspect`` =
        width / height."""
        lo, hi = _vec("box lo", lo), _vec("box hi", hi)
        if not all(h >= l for l, h in zip(lo, hi, strict=True)):
            raise RenderError(f"box hi {hi} must not be below lo {lo}")
        if not (margin > 0 and aspect > 0):
            raise RenderError("margin and aspect must be positive")
        centre = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2)
        d = _unit(_vec("direction", direction), "direction")
        # Half extents of the box along the camera axes (the box corners projected on them).
        probe = cls("orthographic", (centre[0] + d[0], centre[1] + d[1], centre[2] + d[2]),
                    centre, up, height=1.0)
        right, upv, fwd = probe.basis()
        half = [0.0, 0.0, 0.0]
        for cx in (lo[0], hi[0]):
            for cy in (lo[1], hi[1]):
                for cz in (lo[2], hi[2]):
                    q = _sub((cx, cy, cz), centre)
                    half = [max(half[0], abs(_dot(right, q))), max(half[1], abs(_dot(upv, q))),
                            max(half[2], abs(_dot(fwd, q)))]
        half_h = max(half[1], half[0] / aspect, 1e-6) * margin
        if kind == "orthographic":
            dist = half[2] * 2.0 + 100.0
            eye = (centre[0] + d[0] * dist, centre[1] + d[1] * dist, centre[2] + d[2] * dist)
            return cls.orthographic(eye, centre, up, height=2.0 * half_h)
        if kind == "perspective":
            dist = half_h / _tan(math.radians(fov_y) / 2.0) + half[2]
            eye = (centre[0] + d[0] * dist, centre[1] + d[1] * dist, centre[2] + d[2] * dist)
            return cls.perspective(eye, centre, up, fov_y=fov_y, near=max(dist * 1e-3, 1e-3))
        raise RenderError(f"camera kind must be orthographic or perspective, not {kind!r}")

    def basis(self) -> tuple[Vec3, Vec3, Vec3]:
        """The orthonormal ``(right, up, forward)`` look-at basis."""
        fwd = _unit(_sub(self.target, self.eye), "view direction (eye == target)")
        right = _unit(_cross(fwd, self.up), "up vector (parallel to the view direction)")
        return right, _cross(right, fwd), fwd

    def scale(self, height_px: int) -> float:
        """``k`` of the projection: px per mm (orthographic) or focal length in px."""
        if self.kind == "orthographic":
            return height_px / self.height
        return (height_px / 2.0) / _tan(math.radians(self.fov_y) / 2.0)

    def view_params(self, height_px: int) -> np.ndarray:
        """The 14 float64 numbers the rasteriser kernel needs: basis rows (9), eye (3), ``k``,
        and 1.0 for perspective / 0.0 for orthographic."""
        right, upv, fwd = self.basis()
        return np.array([*right, *upv, *fwd, *self.eye, self.scale(height_px),
                         1.0 if self.kind == "perspective" else 0.0], dtype=np.float64)

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Screen positions ``(N, 2)`` (px, y down) and view depth ``d`` of ``points`` (N, 3) mm,
        as ``(N, 3)`` float64 ``(sx, sy, d)`` — the same arithmetic as the rasteriser."""
        from mpeg4fa.render.rasterizer import project_points

        return project_points(np.asarray(points, dtype=np.float64).reshape(-1, 3),
                              self.view_params(height), float(width), float(height))
