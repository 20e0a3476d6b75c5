"""Deterministic software rendering of textured meshes (the reference decoder's pixels).

``render(meshes, camera, width, height, background=None)`` draws a list of
:class:`TexturedMesh` through a :class:`Camera` into an ``(height, width, 3)`` uint8 frame;
the same input gives the same bits on every machine (see :mod:`mpeg4fa.render.rasterizer`).
"""

from mpeg4fa.errors import RenderError
from mpeg4fa.render.camera import Camera
from mpeg4fa.render.composite import (
    DEFAULT_BACKGROUND,
    fit_background,
    load_background,
    make_background,
)
from mpeg4fa.render.mesh import TexturedMesh
from mpeg4fa.render.rasterizer import RenderCache, render

__all__ = ["DEFAULT_BACKGROUND", "Camera", "RenderCache", "RenderError", "TexturedMesh",
           "fit_background", "load_background", "make_background", "render"]
