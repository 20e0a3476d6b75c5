"""The animation rig the browser player needs to deform a head exactly as the Python decoder
(:class:`mpeg4fa.animation.animator.FaceAnimator`) does, served as JSON (``docs/web.md``).

What is carried and what is recomputed (our choice):

* carried (small): the linear map from the 68 FAP values to control
  displacements (sparse, mm per FAPU — it folds in the FAPU, the FAP directions, the jaw
  ride, derived points and the eyelid lens profiles); per eye the data of the two non-linear
  control terms (the lid closure clamp of the middle row and the clipped pupil
  ``radius·sin(angle)``, :mod:`mpeg4fa.animation.rig`) and its lid, middle-row and corner
  vertices; the feature points of the RBF fields and the lip region codes; what the interior
  is built from besides the head model (ES0 and the displacement directions of the jaw and
  tongue FAPs); the numbers the rotation weights are made from; the camera;
* recomputed in the browser: the RBF influence matrices (eq. 7, same φ, same 2⁻³⁰ rounding),
  the image-plane grid and the rotation weights — each is a few lines of arithmetic on the
  head model, whereas the matrices themselves would be ~0.5 MB; the control table, the
  fields' controls and targets, the mask's triangles and the closed-lip pairs; the interior (mouth and
  eyeballs: mesh, motion and, from the portrait, its texture atlas, ``static/js/interior.js``)
  and the rigid accessories' overlay, alpha and mask photo (``static/js/rigid.js``), built as
  :mod:`mpeg4fa.animation.interior` and :mod:`mpeg4fa.animation.rigid` build them — ~45 KB
  gzip the first frame would otherwise wait for (issue 21).

Everything comes from the animator's public export :meth:`FaceAnimator.rig` and
:meth:`FaceAnimator.control_displacements`. The linear map is measured with unit impulses
(exact while the lids are apart: the closure clamp and the pupil term are left to the
browser) and checked against the animator (``tests/test_web_player.py`` compares the
browser's vertices with :meth:`FaceAnimator.meshes`).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.animation.animator import (
    INNER_LOWER,
    INNER_UPPER,
    LOWER_FIELD,
    UPPER_FIELD,
    FaceAnimator,
    default_camera,
)
from mpeg4fa.animation.interior import BODY_FAPS, JAW_FAPS, TIP_FAPS
from mpeg4fa.animation.rig import Rig
from mpeg4fa.fdp.fapu import ANGLE_UNIT
from mpeg4fa.fdp.head_model import LOWER_LIP, UPPER_LIP, HeadModel

__all__ = ["RIG_VERSION", "animation_rig"]

#: Version of the rig JSON (2: eyes carry the lid-closure clamp data; 3: the interior —
#: mouth and eyeballs — moves by its own linear map and the pupils, the mask leaves out the
#: eye openings, the closed lip line is sealed, rigid accessories; 4: as 3, without the
#: viseme/expression key frames, the same for every head, which come with /api/fap-tables;
#: 5: the interior and the accessories are built in the browser, ``interior`` holds what it
#: needs besides the head model, the eyes their lid and corner vertices; the control table,
#: fields, dropped mask triangles and lip pairs are made in the browser from labels).
RIG_VERSION = 5


def _linear_map(anim: FaceAnimator, rig: Rig) -> list[list[float]]:
    """Sparse rows ``[fap index, control index, dx, dy, dz]`` (mm per FAPU); the eyeball
    FAPs' pupil rows are left out (the pupil term is not linear)."""
    zero = anim.control_displacements(np.zeros(68))
    pupil_of = {fap: eye.pupil for eye in rig.eyes for fap in (eye.yaw_fap, eye.pitch_fap)}
    rows: list[list[float]] = []
    for k in range(68):
        if k in (0, 1):
            continue  # FAP 1/2 reach the controls through the key frames
        e = np.zeros(68)
        e[k] = 1.0
        d = anim.control_displacements(e) - zero
        for c in np.flatnonzero(np.any(d != 0.0, axis=1)):
            if k in pupil_of and int(c) == pupil_of[k]:
                continue
            rows.append([k, int(c), *d[c].tolist()])
    return rows


def animation_rig(head: HeadModel) -> dict:
    """The JSON-able rig of ``head`` (see the module docstring)."""
    anim = FaceAnimator(head)
    rig = anim.rig()
    neutral_y = anim.neutral[rig.controls, 1]
    # The non-linear terms (mpeg4fa.animation.rig): the middle row gains max(s − 1, 0)·offset
    # over the linear map once the lids overlap; the pupil shift is
    # x += clip(r·sin(yaw), ±limitX), y += clip(−r·sin(pitch), ±gapFraction·opening).
    eyes = [{"pupil": eye.pupil, "top": eye.top, "bottom": eye.bottom,
             "topY": float(neutral_y[eye.top]), "bottomY": float(neutral_y[eye.bottom]),
             "gap": eye.gap, "middle": rig.controls[eye.middle].tolist(),
             "middleOffset": eye.middle_offset.reshape(-1).tolist(),
             "radius": rig.eyeball_radius, "limitX": rig.pupil_limit_x * eye.half_width,
             "gapFraction": rig.pupil_limit_y, "yawFap": eye.yaw_fap, "pitchFap": eye.pitch_fap,
             "upper": eye.upper.tolist(), "lower": eye.lower.tolist(),
             "corners": eye.corners.tolist()}
            for eye in rig.eyes]
    cam = default_camera(head)
    directions = anim.fapu.displacement_matrix()  # (68, 3) mm per FAPU
    return {
        "version": RIG_VERSION,
        "linear": _linear_map(anim, rig),
        "eyes": eyes,
        # what deform.js makes the control table, the RBF fields, the mask's triangles and
        # the closed lip line from (FaceAnimator._setup_controls, _setup_fields,
        # _setup_cavity): feature-point labels and region codes
        "fields": {"innerUpper": list(INNER_UPPER), "innerLower": list(INNER_LOWER),
                   "upper": list(UPPER_FIELD), "lower": list(LOWER_FIELD),
                   "upperLip": UPPER_LIP, "lowerLip": LOWER_LIP},
        "lipSeal": rig.lip_seal,
        # what interior.js builds the mouth and eyeballs from besides the head model
        "interior": {"es0": anim.fapu.es0,
                     "faps": {str(k): directions[k].tolist()
                              for k in (*JAW_FAPS, *TIP_FAPS, *BODY_FAPS)}},
        "plane": {"stepPx": rig.plane_step_px},
        "weights": {"steps": rig.weight_steps, "chinY": rig.chin_y,
                    "neckBottomY": rig.neck_bottom_y, "neckHalf": rig.neck_half},
        "angleUnit": ANGLE_UNIT,
        "camera": {"eye": list(map(float, cam.eye)), "target": list(map(float, cam.target)),
                   "up": list(map(float, cam.up)), "fovY": cam.fov_y},
    }
