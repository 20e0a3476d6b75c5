"""The animation rig the browser player needs to deform a head exactly as the Python decoder
(:class:`mpeg4fa.animation.animator.FaceAnimator`) does, served as JSON (``docs/web.md``).

What is carried and what is recomputed (our choice):

* carried (small): the control vertices; the linear map from the 68 FAP values to control
  displacements (sparse, mm per FAPU — it folds in the FAPU, the FAP directions, the jaw
  ride, derived points and the eyelid lens profiles); per eye the data of the two non-linear
  control terms (the lid closure clamp of the middle row and the clipped pupil
  ``radius·sin(angle)``, :mod:`mpeg4fa.animation.rig`); per RBF field its control and target
  vertices; the mouth cavity (neutral points, grid size, teeth rows); the numbers the
  rotation weights are made from; the camera;
* recomputed in the browser: the RBF influence matrices (eq. 7, same φ, same 2⁻³⁰ rounding),
  the image-plane grid and the rotation weights — each is a few lines of arithmetic on the
  head model, whereas the matrices themselves would be ~0.5 MB.

Everything comes from the animator's public export :meth:`FaceAnimator.rig` and
:meth:`FaceAnimator.control_displacements`. The linear map is measured with unit impulses
(exact while the lids are apart: the closure clamp and the pupil term are left to the
browser) and checked against the animator (``tests/test_web_player.py`` compares the
browser's vertices with :meth:`FaceAnimator.meshes`).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.animation.animator import FaceAnimator, default_camera
from mpeg4fa.animation.rig import Rig
from mpeg4fa.fdp.fapu import ANGLE_UNIT
from mpeg4fa.fdp.head_model import HeadModel

__all__ = ["RIG_VERSION", "animation_rig"]

#: Version of the rig JSON (2: eyes carry the lid-closure clamp data; 3: the cavity is its
#: grid size and teeth rows, not triangles, uv and texture, and the viseme/expression key
#: frames, the same for every head, come with /api/fap-tables).
RIG_VERSION = 3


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
             "gap": eye.gap, "middle": eye.middle.tolist(),
             "middleOffset": eye.middle_offset.reshape(-1).tolist(),
             "radius": rig.eyeball_radius, "limitX": rig.pupil_limit_x * eye.half_width,
             "gapFraction": rig.pupil_limit_y, "yawFap": eye.yaw_fap, "pitchFap": eye.pitch_fap}
            for eye in rig.eyes]
    fields = [{"controls": f.controls.tolist(), "targets": f.targets.tolist(),
               "cavity": None if f.cavity is None else np.flatnonzero(f.cavity).tolist(),
               "follow": f.follow}  # how much of the field's displacement the cavity takes
              for f in rig.fields]
    cam = default_camera(head)
    nx, _ = rig.cavity_grid
    cav = rig.cavity_points
    # a grid (animator._setup_cavity): row r, column c is point r·nx + c, at (x[c], y[r])
    return {
        "version": RIG_VERSION,
        "controls": rig.controls.tolist(),
        "linear": _linear_map(anim, rig),
        "eyes": eyes,
        "fields": fields,
        # the grid's triangles and uv and the procedural texture are rebuilt in the browser
        # from the grid and the teeth rows (a 128×128 RGB texture would be 8 KB of the bytes
        # the first frame waits for)
        # the grid's points as its column x, row y and per-point z (mm)
        "cavity": {"x": cav[:nx, 0].tolist(), "y": cav[::nx, 1].tolist(),
                   "z": cav[:, 2].tolist(), "teeth": [list(band) for band in rig.cavity_teeth]},
        "plane": {"stepPx": rig.plane_step_px},
        "weights": {"steps": rig.weight_steps, "chinY": rig.chin_y,
                    "neckBottomY": rig.neck_bottom_y, "neckHalf": rig.neck_half},
        "angleUnit": ANGLE_UNIT,
        "camera": {"eye": list(map(float, cam.eye)), "target": list(map(float, cam.target)),
                   "up": list(map(float, cam.up)), "fovY": cam.fov_y},
    }
