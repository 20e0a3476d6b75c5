"""Backgrounds for compositing: a flat colour, an image array or an image file.

The face is composited over the background by the rasteriser itself
(``display = α·projected + (1 − α)·background`` with α the mesh alpha, paper Section 2);
this module only produces the ``(height, width, 3)`` uint8 buffer it starts from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageColor, UnidentifiedImageError

from mpeg4fa.errors import RenderError

__all__ = ["DEFAULT_BACKGROUND", "MAX_FRAME_SIZE", "MIN_FRAME_SIZE", "Background",
           "background_from", "check_frame_size", "fit_background", "load_background",
           "make_background", "parse_colour"]

#: What :func:`make_background` accepts: ``None``, an RGB triple, a colour string, an image.
Background = None | tuple[int, int, int] | str | np.ndarray

#: Frame sizes (width and height, px) the command line renders: at least the 16 px of one
#: H.264 macroblock, at most 4096 (our choice: 4096² RGB buffers are 48 MiB each).
MIN_FRAME_SIZE, MAX_FRAME_SIZE = 16, 4096

#: The default background: neutral grey.
DEFAULT_BACKGROUND: tuple[int, int, int] = (128, 128, 128)


def parse_colour(text: str) -> tuple[int, int, int]:
    """An RGB triple from a colour name (``"white"``), ``"#rrggbb"`` or ``"r,g,b"``."""
    parts = text.split(",")
    try:
        if len(parts) == 3:
            rgb = tuple(int(p) for p in parts)
        else:
            rgb = ImageColor.getrgb(text.strip())[:3]
    except ValueError as exc:
        raise RenderError(f"not a colour: {text!r}") from exc
    if not all(0 <= c <= 255 for c in rgb):
        raise RenderError(f"colour components must lie in 0..255: {text!r}")
    return rgb  # type: ignore[return-value]


def check_frame_size(size: int, what: str = "--size") -> int:
    """``size`` if it lies in :data:`MIN_FRAME_SIZE`..:data:`MAX_FRAME_SIZE`."""
    if not MIN_FRAME_SIZE <= size <= MAX_FRAME_SIZE:
        raise RenderError(f"{what} must lie in {MIN_FRAME_SIZE}..{MAX_FRAME_SIZE} px, "
                          f"got {size}")
    return size


def make_background(background: Background, width: int, height: int) -> np.ndarray:
    """A fresh ``(height, width, 3)`` uint8 buffer filled from ``background``."""
    if background is None:
        background = DEFAULT_BACKGROUND
    if isinstance(background, str):
        background = parse_colour(background)
    if isinstance(background, np.ndarray):
        if background.dtype != np.uint8 or background.shape != (height, width, 3):
            raise RenderError(f"background image must be ({height}, {width}, 3) uint8, got "
                              f"{background.shape} {background.dtype}")
        return background.copy()
    try:
        rgb = [int(c) for c in background]
    except (TypeError, ValueError) as exc:
        raise RenderError(f"background must be an image or an RGB colour, got "
                          f"{background!r}") from exc
    if len(rgb) != 3 or not all(0 <= c <= 255 for c in rgb):
        raise RenderError(f"background colour must be three values 0..255, got {background!r}")
    return np.broadcast_to(np.array(rgb, dtype=np.uint8), (height, width, 3)).copy()


def fit_background(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """An ``(H, W, 3)`` uint8 picture scaled to cover ``width × height`` (box filter) and
    centre-cropped."""
    img = Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8))
    scale = max(width / img.width, height / img.height)
    w, h = max(width, round(img.width * scale)), max(height, round(img.height * scale))
    img = img.resize((w, h), Image.Resampling.BOX)
    left, top = (w - width) // 2, (h - height) // 2
    return np.asarray(img.crop((left, top, left + width, top + height)), dtype=np.uint8).copy()


def load_background(path: str | Path, width: int, height: int) -> np.ndarray:
    """An image file as a ``(height, width, 3)`` uint8 background (:func:`fit_background`)."""
    try:
        with Image.open(path) as img:
            rgb = np.asarray(img.convert("RGB"))
    except FileNotFoundError:
        raise
    except (UnidentifiedImageError, OSError) as exc:
        raise RenderError(f"{path}: cannot read background image: {exc}") from exc
    return fit_background(rgb, width, height)


def background_from(spec: str | Path, width: int, height: int
                    ) -> tuple[int, int, int] | np.ndarray:
    """What ``--background`` names, for ``render`` and ``talk`` alike: an image file (scaled
    to cover ``width × height``) or else a colour (name, ``#rrggbb``, ``r,g,b``)."""
    if Path(spec).is_file():
        return load_background(spec, width, height)
    try:
        return parse_colour(str(spec))
    except RenderError:
        raise RenderError(f"--background {str(spec)!r} is neither an image file nor a colour "
                          f"(a name like white, #rrggbb or r,g,b)") from None
