"""The mask's rim fades into the image plane (issue 22, the jaw seam;
mpeg4fa/animation/feather.py): the alpha table's values, where it is 0 and 255 on the default
head, the opaque prefix, what the browser is given to rebuild it (the band width); and,
since the fix leaves the geometry alone, that the mouth corners never fold."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.animation import FaceAnimator
from mpeg4fa.animation.feather import (
    FEATHER_MM,
    boundary_edges,
    feather_alpha,
    rim_edges,
    rim_feather,
    texel_counts,
)
from mpeg4fa.animation.individualise import default_head, rim_distance
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams
from mpeg4fa.fdp.head_model import LOWER_LIP, UPPER_LIP
from mpeg4fa.web.rig import animation_rig, animator_tables


def test_feather_alpha_is_the_smoothstep_of_the_distance_to_the_rim():
    """One segment from (0, 10) to (40, 10) texels, width 8: a texel centre 4.5 texels off it
    has t = 0.5625, s = t²(3 − 2t) = 0.59326…, alpha round(151.28) = 151; on it 0 (centre
    0.5 off: t = 1/16, 255·0.01123 = 2.9 → 3); beyond the band 255; beyond the segment's end
    the distance is to the end point."""
    a = feather_alpha(np.array([[[0.0, 10.0], [40.0, 10.0]]]), (32, 64), 8.0)
    assert a[14, 20] == 151 and a[10, 20] == 3 and a[9, 20] == 3
    assert a[30, 20] == 255 and a[10, 60] == 255
    d = np.hypot(44.5 - 40.0, 13.5 - 10.0) / 8.0  # texel (44, 13): nearest the end (40, 10)
    assert a[13, 44] == round(255 * d * d * (3 - 2 * d))


@pytest.fixture(scope="module")
def anim() -> FaceAnimator:
    return FaceAnimator(default_head())


def test_the_default_mask_fades_in_from_its_rim_and_is_opaque_inside(anim):
    head = anim.head
    mask = anim.meshes(None)[1]
    feather = rim_feather(head, anim._mask_tris)
    assert feather is not None and mask.alpha is not None
    assert np.array_equal(mask.alpha, feather.alpha)
    assert mask.opaque_triangles == feather.opaque > 0.5 * len(mask.triangles)
    th, tw = mask.alpha.shape
    v = head.vertices.astype(np.float64)
    rim = np.unique(rim_edges(v, anim._mask_tris))
    assert len(rim) > 40
    px = np.floor(head.uv * [tw, th]).astype(int)
    assert (mask.alpha[px[rim, 1], px[rim, 0]] <= 40).all()  # within a texel of the rim
    inside = rim_distance(v, head.triangles) >= FEATHER_MM + 1.0
    assert (mask.alpha[px[inside, 1], px[inside, 0]] == 255).all()
    # the prefix samples only alpha-255 texels, each of the rest samples a fading one
    counts = texel_counts(mask.triangles, mask.uv, mask.alpha < 255)
    assert (counts[:mask.opaque_triangles] == 0).all()
    assert (counts[mask.opaque_triangles:] > 0).all()
    # the rim is not anti-aliased (it fades out), the lip and eye openings are
    smooth = {tuple(e) for e in mask.smooth_edges.tolist()}
    assert smooth and not smooth & {tuple(e) for e in rim_edges(v, anim._mask_tris).tolist()}


def test_the_browser_gets_the_width_with_the_page_and_the_rim_from_the_head(anim):
    """Rig version 6: the per-head rig carries nothing of the feather (the browser rebuilds
    the rim from the head model, tests/test_web_player.py compares it), the band width comes
    with the animator tables, the same for every head, and the rim's segments with that width
    give the animator's table."""
    rig = animation_rig(anim.head)
    assert set(rig) == {"version", "eyes", "camera"} and rig["version"] == 6
    width_mm = animator_tables()["featherMm"]
    assert width_mm == FEATHER_MM
    feather = rim_feather(anim.head, anim._mask_tris)
    assert feather is not None
    rebuilt = feather_alpha(feather.segments, anim.head.alpha.shape,
                            width_mm / float(anim.head.pixel_mm))
    assert np.array_equal(rebuilt, anim.meshes(None)[1].alpha)


def _crossing(p, q, r, s) -> bool:
    """Segments pq and rs cross properly (each one's ends strictly on both sides of the
    other's line): touching ends and the closed lip line's coinciding edges do not count."""
    def side(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return (side(p, q, r) * side(p, q, s) < 0) and (side(r, s, p) * side(r, s, q) < 0)


def test_the_lip_contour_never_crosses_itself_at_full_visemes_and_expressions(anim):
    """The mouth corners do not fold: the lip opening's boundary (mask edges of one triangle
    between lip vertices), deformed and seen from the front, has no two edges that cross, at
    every viseme at full blend, alone and with every expression at full intensity."""
    head = anim.head
    lips = np.isin(head.regions, (UPPER_LIP, LOWER_LIP))
    edges = boundary_edges(anim._mask_tris)
    contour = edges[lips[edges].all(axis=1)]
    assert len(contour) >= 12
    for vis in range(1, 15):
        for expr in range(7):
            frame = FapFrame.from_dict({}, viseme=VisemeParams(vis, 0, 63),
                                       expression=ExpressionParams(expr, 63) if expr else None)
            v = anim.deform(anim.low_level(frame))[0][:, :2]
            for a in range(len(contour)):
                for b in range(a + 1, len(contour)):
                    if set(contour[a].tolist()) & set(contour[b].tolist()):
                        continue  # neighbours share an end
                    assert not _crossing(*v[contour[a]], *v[contour[b]]), (vis, expr, a, b)
