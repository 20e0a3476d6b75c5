"""The animation rig the browser player needs to deform a head exactly as the Python decoder
(:class:`mpeg4fa.animation.animator.FaceAnimator`) does, served as JSON (``docs/web.md``).

What is carried and what is recomputed (our choice, issue 21: the first frame waits for
whatever the rig holds, so it holds only what takes more code than bytes to rebuild):

* carried per head (~0.3 KB gzip): each eye's lid, middle-row and corner vertices (the
  animator walks the mesh from the pupil to find them) and the default camera;
* carried once per page (:func:`animator_tables`, with /api/fap-tables): what is the same
  for every head — per FAP its unit, direction and feature point, the jaw ride, the derived
  points, the RBF fields' feature points, region codes and the animator's constants;
* rebuilt in the browser from the head model (``static/js/deform.js``, ``interior.js``,
  ``rigid.js``) with the Python animator's arithmetic: the FAPU and the linear FAP →
  control map, the eye-lid rule and pupils, the control table, the RBF fields and their
  influence matrices (eq. 7, same φ, same 2⁻³⁰ rounding), the mask's triangles and the
  closed-lip pairs, the mask's rim and the alpha table it fades in with
  (:mod:`mpeg4fa.animation.feather`), the image-plane grid, the rotation weights, the
  interior (mouth and eyeballs: mesh, motion and, from the portrait, its texture atlas) and
  the rigid accessories (overlay, alpha table, mask photo). Rig version 4 carried most of
  these: ~50 KB gzip for the default head.

``tests/test_web_player.py`` compares the browser's vertices, atlas, mask alpha table and
accessory layer with :class:`FaceAnimator`'s.
"""

from __future__ import annotations

from mpeg4fa.animation.animator import (
    DERIVED,
    EYE_POINTS,
    EYEBALL_PITCH_FAPS,
    EYEBALL_RADIUS_ES,
    EYEBALL_YAW_FAPS,
    INNER_LOWER,
    INNER_UPPER,
    JAW_RIDE,
    LIP_SEAL_MM,
    LOWER_FIELD,
    NECK_FALL,
    PLANE_STEP_PX,
    PUPIL_LIMIT_X,
    PUPIL_LIMIT_Y,
    UPPER_FIELD,
    WEIGHT_STEPS,
    FaceAnimator,
    default_camera,
)
from mpeg4fa.animation.feather import FEATHER_MM
from mpeg4fa.animation.interior import JAW_FAPS
from mpeg4fa.animation.skirt import (
    SKIRT_GRID_MM,
    SKIRT_HEIGHT_MM,
    SKIRT_INNER_MM,
    SKIRT_OUTER_MM,
    SKIRT_PLANE_INNER_MM,
)
from mpeg4fa.fap.tables import FAPS
from mpeg4fa.fdp.fapu import ANGLE_UNIT, FAPU_DIVISOR
from mpeg4fa.fdp.head_model import LOWER_LIP, NECK, UPPER_LIP, HeadModel

__all__ = ["RIG_VERSION", "animation_rig", "animator_tables"]

#: Version of the rig JSON (2: eyes carry the lid-closure clamp data; 3: the interior —
#: mouth and eyeballs — moves by its own linear map and the pupils, the mask leaves out the
#: eye openings, the closed lip line is sealed, rigid accessories; 4: as 3, without the
#: viseme/expression key frames, the same for every head, which come with /api/fap-tables;
#: 5: only the eyes' vertices and the camera, the browser rebuilds the rest; 6: as 5, and
#: the browser fades the mask in from its rim, with the band width of /api/fap-tables —
#: issue 22's version 4 carried the rim, ``maskFeather``, in the rig).
RIG_VERSION = 6


def animator_tables() -> dict:
    """What deform.js needs of the animator that is the same for every head (served with
    /api/fap-tables, so loaded with the page): per FAP its unit, direction and feature point
    (the FAPU displacement table, :meth:`Fapu.displacement_matrix`), the jaw ride and the
    derived points (:meth:`FaceAnimator._setup_linear_map`), the RBF fields' feature points,
    the region codes and the animator's constants (with the width of the band the mask fades
    in over, :data:`~mpeg4fa.animation.feather.FEATHER_MM`, and the skirt's height and
    widths, :mod:`mpeg4fa.animation.skirt`)."""
    return {
        "faps": [{"unit": f.unit, "axis": list(f.axis) if f.axis else None,
                  "featurePoint": f.feature_point} for f in FAPS],
        "fapuDivisor": FAPU_DIVISOR, "angleUnit": ANGLE_UNIT,
        "jawRide": JAW_RIDE, "jawFaps": list(JAW_FAPS),
        "derived": {k: list(v) for k, v in DERIVED.items()},
        "innerUpper": list(INNER_UPPER), "innerLower": list(INNER_LOWER),
        "upperField": list(UPPER_FIELD), "lowerField": list(LOWER_FIELD),
        "regions": {"upperLip": UPPER_LIP, "lowerLip": LOWER_LIP, "neck": NECK},
        "eyes": [{"pupil": p, "top": t, "bottom": b, "corners": list(c),
                  "yawFap": EYEBALL_YAW_FAPS[i], "pitchFap": EYEBALL_PITCH_FAPS[i]}
                 for i, (p, t, b, c) in enumerate(EYE_POINTS)],
        "eyeballRadiusEs": EYEBALL_RADIUS_ES, "pupilLimitX": PUPIL_LIMIT_X,
        "pupilLimitY": PUPIL_LIMIT_Y, "lipSeal": LIP_SEAL_MM, "weightSteps": WEIGHT_STEPS,
        "neckFall": NECK_FALL,
        "planeStepPx": PLANE_STEP_PX, "featherMm": FEATHER_MM,
        "skirtHeightMm": SKIRT_HEIGHT_MM, "skirtInnerMm": SKIRT_INNER_MM,
        "skirtOuterMm": SKIRT_OUTER_MM, "skirtPlaneInnerMm": SKIRT_PLANE_INNER_MM,
        "skirtGridMm": SKIRT_GRID_MM,
    }


def animation_rig(head: HeadModel) -> dict:
    """The JSON-able rig of ``head`` (see the module docstring): its eyes' lid, middle-row and
    corner vertices and the camera."""
    anim = FaceAnimator(head)
    rig = anim.rig()
    eyes = [{"upper": eye.upper.tolist(), "lower": eye.lower.tolist(),
             "middle": rig.controls[eye.middle].tolist(), "corners": eye.corners.tolist()}
            for eye in rig.eyes]
    cam = default_camera(head)
    return {
        "version": RIG_VERSION,
        "eyes": eyes,
        "camera": {"eye": list(map(float, cam.eye)), "target": list(map(float, cam.target)),
                   "up": list(map(float, cam.up)), "fovY": cam.fov_y},
    }
