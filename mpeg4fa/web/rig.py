"""The animation rig the browser player needs to deform a head exactly as the Python decoder
(:class:`mpeg4fa.animation.animator.FaceAnimator`) does, served as JSON (``docs/web.md``).

What is carried and what is recomputed (our choice):

* carried (small): the control vertices; the linear map from the 68 FAP values to control
  displacements (sparse, mm per FAPU — it folds in the FAPU, the FAP directions, the jaw
  ride, derived points and the eyelid lens profiles); the pupil parameters (the only
  non-linear control term: ``radius·sin(angle)``, clipped); per RBF field its control and
  target vertices; the mouth cavity (neutral points, triangles, uv, texture); the numbers the
  rotation weights are made from; the camera;
* recomputed in the browser: the RBF influence matrices (eq. 7, same φ, same 2⁻³⁰ rounding),
  the image-plane grid and the rotation weights — each is a few lines of arithmetic on the
  head model, whereas the matrices themselves would be ~0.5 MB.

The linear map is measured from the animator with unit impulses and checked against it
(``tests/test_web_player.py`` compares the browser's vertices with :meth:`FaceAnimator.meshes`).
"""

from __future__ import annotations

import base64

import numpy as np

from mpeg4fa.animation import animator as animator_mod
from mpeg4fa.animation.animator import FaceAnimator, default_camera
from mpeg4fa.animation.keyframes import EXPRESSION_KEYFRAMES, VISEME_KEYFRAMES
from mpeg4fa.fdp.fapu import ANGLE_UNIT
from mpeg4fa.fdp.head_model import HeadModel

#: 0-based FAP indices of the eyeball rotations (FAPs 23–26), which move the pupils
#: non-linearly; their pupil rows are left out of the linear map.
EYEBALL_FAPS = (22, 23, 24, 25)


def _linear_map(anim: FaceAnimator) -> list[list[float]]:
    """Sparse rows ``[fap index, control index, dx, dy, dz]`` (mm per FAPU)."""
    zero = anim.control_displacements(np.zeros(68))
    pupils = {anim._ctrl_pos[eye.pupil] for eye in anim._eyes}
    rows: list[list[float]] = []
    for k in range(68):
        if k in (0, 1):
            continue  # FAP 1/2 reach the controls through the key frames
        e = np.zeros(68)
        e[k] = 1.0
        d = anim.control_displacements(e) - zero
        for c in np.flatnonzero(np.any(d != 0.0, axis=1)):
            if k in EYEBALL_FAPS and int(c) in pupils:
                continue
            rows.append([k, int(c), *d[c].tolist()])
    return rows


def animation_rig(head: HeadModel) -> dict:
    """The JSON-able rig of ``head`` (see the module docstring)."""
    anim = FaceAnimator(head)
    radius = animator_mod.EYEBALL_RADIUS_ES * anim.fapu.es0
    pos = anim._ctrl_pos
    # The pupil shift (FaceAnimator.control_displacements): x += clip(r·sin(yaw), ±limitX),
    # y += clip(−r·sin(pitch), ±gapFraction·gap), gap = the lid opening after the lid FAPs.
    eyes = [{"pupil": pos[eye.pupil], "top": pos[eye.top], "bottom": pos[eye.bottom],
             "topY": float(anim.neutral[eye.top, 1]),
             "bottomY": float(anim.neutral[eye.bottom, 1]),
             "radius": radius, "limitX": 0.3 * eye.half_width, "gapFraction": 0.3,
             "yawFap": 22 + side, "pitchFap": 24 + side}
            for side, eye in enumerate(anim._eyes)]
    fields = []
    for field, cav_sel, *follow in anim._fields:
        fields.append({
            "controls": field.controls.tolist(),
            "targets": field.targets.tolist(),
            "cavity": None if cav_sel is None else np.flatnonzero(cav_sel).tolist(),
            # how much of the field's displacement the cavity points take
            "follow": float(follow[0]) if follow else 1.0,
        })
    cam = default_camera(head)
    _, cavity, _ = anim.meshes(None)
    cav_tex = cavity.texture
    return {
        "version": 1,
        "controls": anim._ctrl.tolist(),
        "linear": _linear_map(anim),
        "eyes": eyes,
        "fields": fields,
        "cavity": {
            "vertices": anim._cavity_neutral.reshape(-1).tolist(),
            "triangles": cavity.triangles.reshape(-1).tolist(),
            "uv": cavity.uv.reshape(-1).tolist(),
            "texture": {"width": int(cav_tex.shape[1]), "height": int(cav_tex.shape[0]),
                        "rgb": base64.b64encode(cav_tex.tobytes()).decode("ascii")},
        },
        "plane": {"stepPx": animator_mod.PLANE_STEP_PX},
        "weights": {"steps": animator_mod.WEIGHT_STEPS, "chinY": anim._chin_y,
                    "neckBottomY": anim._neck_bottom_y, "neckHalf": anim._neck_half},
        "angleUnit": ANGLE_UNIT,
        "keyframes": {"visemes": VISEME_KEYFRAMES.tolist(),
                      "expressions": EXPRESSION_KEYFRAMES.tolist()},
        "camera": {"eye": list(map(float, cam.eye)), "target": list(map(float, cam.target)),
                   "up": list(map(float, cam.up)), "fovY": cam.fov_y},
    }
