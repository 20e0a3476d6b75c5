"""Background replacement at the person contour: texture decontamination (issue 7, item 8)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mpeg4fa.animation.individualise import (
    FILL_OUT_PX,
    GUARD_PX,
    RAMP_PX,
    contour_distance,
    decontaminate,
    default_head,
    ramp_alpha,
)
from mpeg4fa.decoder.renderer import FaceRenderer

BLUE = np.array([60, 100, 200])
RED = np.array([200, 40, 30])


def _bluish(rgb: np.ndarray) -> np.ndarray:
    """How much blue stands above red and green (the Grace Hopper photo's sky and flag)."""
    rgb = rgb.astype(np.int32)
    return rgb[..., 2] - np.maximum(rgb[..., 0], rgb[..., 1])


def _disc_photo(size: int = 80, radius: float = 25.0, blur: float = 1.5) -> np.ndarray:
    """A red disc on a blue background with a soft (camera- and JPEG-like) edge."""
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    inside = (np.hypot(xx - size / 2, yy - size / 2) < radius).astype(np.float64)
    w = ndimage.gaussian_filter(inside, blur)[..., None]
    return np.rint(w * RED + (1 - w) * BLUE).astype(np.uint8)


def _circle(size: int, radius: float, n: int = 64) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([size / 2 + radius * np.cos(t), size / 2 + radius * np.sin(t)])


@pytest.mark.parametrize("slack", [0.0, 1.0, 2.5])
def test_no_background_colour_survives_with_alpha(slack):
    # the contour is drawn ``slack`` px outside the true edge, as a hand-placed one may be
    photo = _disc_photo()
    signed = contour_distance(_circle(80, 25.0 + slack), 80, 80)
    alpha = ramp_alpha(signed)
    tex = decontaminate(photo, signed)
    seen = alpha > 0
    if slack:  # before: the ramp and guard band carry blue
        assert _bluish(photo)[seen].max() > 50
    # after: every texel that can show is the red of the disc, up to 10 % blue (β ≥ 0.9)
    assert np.abs(tex[seen].astype(int) - RED).max() <= 20
    # and the filled texels just outside (reached by bilinear filtering) too
    skirt = (signed > -FILL_OUT_PX) & (signed <= 0)
    assert np.abs(tex[skirt].astype(int) - RED).max() <= 20
    # texels deeper than the guard band are the photo's own
    core = signed >= RAMP_PX + GUARD_PX
    np.testing.assert_array_equal(tex[core], photo[core])
    # far outside the photo is untouched
    far = signed < -FILL_OUT_PX - 1
    np.testing.assert_array_equal(tex[far], photo[far])


def test_decontaminate_keeps_a_uniform_photo():
    photo = np.full((40, 40, 3), 90, np.uint8)
    signed = contour_distance(_circle(40, 12.0), 40, 40)
    np.testing.assert_array_equal(decontaminate(photo, signed), photo)


def test_default_head_texture_has_no_sky_or_flag_blue_at_the_contour():
    head = default_head()
    seen = head.alpha > 0
    near = seen & (ndimage.distance_transform_edt(seen) < 12)
    # measured: 1059 such texels (b − max(r, g) > 40) before decontamination, 0 after; the
    # navy uniform itself reaches 36
    assert _bluish(head.texture)[near].max() <= 40


@pytest.mark.parametrize("background", [(255, 255, 255), (0, 0, 0)])
def test_default_head_over_a_pure_background_has_a_clean_outline(background):
    frame = FaceRenderer(default_head(), 256, background=background).frame()
    is_bg = np.all(frame == background, axis=-1)
    assert 0.2 < is_bg.mean() < 0.8
    outline = ~is_bg & (ndimage.distance_transform_edt(~is_bg) <= 8)
    # measured before: 170 outline pixels with b − max(r, g) > 25 at 256²; after: 0
    assert _bluish(frame)[outline].max() <= 25
