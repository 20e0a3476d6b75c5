"""The animation rig the browser player needs to deform a head exactly as the Python decoder
(:class:`mpeg4fa.animation.animator.FaceAnimator`) does, served as JSON (``docs/web.md``).

What is carried and what is recomputed (our choice):

* carried (small): the control vertices; the linear map from the 68 FAP values to control
  displacements (sparse, mm per FAPU — it folds in the FAPU, the FAP directions, the jaw
  ride, derived points and the eyelid lens profiles); per eye the data of the two non-linear
  control terms (the lid closure clamp of the middle row and the clipped pupil
  ``radius·sin(angle)``, :mod:`mpeg4fa.animation.rig`); per RBF field its control and target
  vertices; the interior (mouth and eyeballs: neutral points, triangles, uv, texture atlas,
  sparse linear map, the eyeball points of each pupil); the mask's triangles; the rigid
  accessories' overlay with its alpha and the mask photo's texels filled under it; the numbers the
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

import base64

import numpy as np

from mpeg4fa.animation.animator import FaceAnimator, default_camera
from mpeg4fa.animation.rig import Rig
from mpeg4fa.fdp.fapu import ANGLE_UNIT
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.render import TexturedMesh

__all__ = ["RIG_VERSION", "animation_rig"]

#: Version of the rig JSON (2: eyes carry the lid-closure clamp data; 3: the interior —
#: mouth and eyeballs — moves by its own linear map and the pupils, the mask leaves out the
#: eye openings, the closed lip line is sealed, rigid accessories; 4: as 3, without the
#: viseme/expression key frames, the same for every head, which come with /api/fap-tables).
RIG_VERSION = 4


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


def _dropped(triangles: np.ndarray, drawn: np.ndarray) -> list[int]:
    """Indices of the rows of ``triangles`` that ``drawn`` (a subset in order) lacks."""
    kept = {tuple(t) for t in drawn.tolist()}
    return [i for i, t in enumerate(triangles.tolist()) if tuple(t) not in kept]


def _patch(image: np.ndarray, changed: np.ndarray) -> dict:
    """The bounding box of the ``changed`` texels of ``image`` ((H, W) or (H, W, 3)) and its
    bytes, base64."""
    rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    part = np.ascontiguousarray(image[y0:y1, x0:x1])
    return {"x": int(x0), "y": int(y0), "width": int(x1 - x0), "height": int(y1 - y0),
            "data": base64.b64encode(part.tobytes()).decode("ascii")}


def _rigid(rig: Rig, overlay: TexturedMesh, mask: TexturedMesh, head: HeadModel) -> dict:
    """The accessories' overlay (neutral points, triangles, uv), its alpha table and the
    texels of the mask's photo filled under it, each as a patch of the texture."""
    assert rig.rigid_points is not None and overlay.alpha is not None
    filled = np.any(mask.texture != head.texture, axis=2)
    return {"vertices": rig.rigid_points.reshape(-1).tolist(),
            "triangles": overlay.triangles.reshape(-1).tolist(),
            "uv": overlay.uv.reshape(-1).tolist(),
            "alpha": _patch(overlay.alpha, overlay.alpha > 0),
            "maskPatch": _patch(mask.texture, filled)}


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
    fields = [{"controls": f.controls.tolist(), "targets": f.targets.tolist()}
              for f in rig.fields]
    lin = rig.cavity_linear.reshape(-1, 3, 68)
    points, faps = np.nonzero(np.any(lin != 0.0, axis=1))
    cavity_linear = [[int(k), int(p), *lin[p, :, k].tolist()]
                     for p, k in sorted(zip(points.tolist(), faps.tolist(), strict=True),
                                        key=lambda pk: (pk[1], pk[0]))]
    cam = default_camera(head)
    _, mask, cavity, *overlay = anim.meshes(None)
    cav_tex = cavity.texture
    return {
        "version": RIG_VERSION,
        "controls": rig.controls.tolist(),
        "linear": _linear_map(anim, rig),
        "eyes": eyes,
        "fields": fields,
        # the mask's triangles the animator leaves out (the eye openings), by index
        "maskDropped": _dropped(head.triangles, rig.mask_triangles),
        "lipPairs": rig.lip_pairs.tolist(), "lipSeal": rig.lip_seal,
        "cavity": {
            "vertices": rig.cavity_points.reshape(-1).tolist(),
            "triangles": cavity.triangles.reshape(-1).tolist(),
            "uv": cavity.uv.reshape(-1).tolist(),
            "linear": cavity_linear,
            "eyeballs": [e.tolist() for e in rig.eyeballs],
            "texture": {"width": int(cav_tex.shape[1]), "height": int(cav_tex.shape[0]),
                        "rgb": base64.b64encode(cav_tex.tobytes()).decode("ascii")},
        },
        "rigid": None if rig.rigid_points is None else _rigid(rig, overlay[0], mask, head),
        "plane": {"stepPx": rig.plane_step_px},
        "weights": {"steps": rig.weight_steps, "chinY": rig.chin_y,
                    "neckBottomY": rig.neck_bottom_y, "neckHalf": rig.neck_half},
        "angleUnit": ANGLE_UNIT,
        "camera": {"eye": list(map(float, cam.eye)), "target": list(map(float, cam.target)),
                   "up": list(map(float, cam.up)), "fovY": cam.fov_y},
    }
