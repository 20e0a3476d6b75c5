"""The deformation rig of a :class:`mpeg4fa.animation.animator.FaceAnimator`, exported.

A :class:`Rig` holds what another implementation of the animator (the browser player,
``mpeg4fa/web/static/js/deform.js``) needs besides the head model to deform the head exactly
as the Python decoder does (paper Section 4.2): the control table, the three RBF fields, the
eye data of the two non-linear control terms, the interior points and their motion, and the
numbers the rotation weights are made from. ``FaceAnimator.rig()`` builds it; arrays are copies.

Control displacements (:meth:`FaceAnimator.control_displacements`) are linear in the 68 FAP
values except for two terms, per eye (all rows below are rows of :attr:`Rig.controls`):

* the lid closure: with ``s = (d[bottom].y − d[top].y) / gap`` the closed fraction of the
  opening (both lids), the middle row keeps ``max(1 − s, 0)·middle_offset`` of its offset
  from the lid-to-lid segment, so past closure (``s > 1``, the lids overlap) it stays on the
  segment — a linear model would push it through;
* the pupil: ``x += clip(r·sin(yaw), ±pupil_limit_x·half_width)``,
  ``y += clip(−r·sin(pitch), ±pupil_limit_y·g)``, with ``r`` = :attr:`Rig.eyeball_radius`,
  the angles the FAP values of ``yaw_fap``/``pitch_fap`` times ``ANGLE_UNIT``, and
  ``g = max(gap + d[top].y − d[bottom].y, 0)`` the lid opening after the lid FAPs.

RBF field ``f`` moves its ``targets`` by ``B·D`` with ``D`` the displacements of its
``controls`` and ``B`` the eq. 7 influence matrix at the targets' neutral positions. The
interior (mouth and eyeballs, :mod:`mpeg4fa.animation.interior`) moves by
``cavity_linear · values``, plus, for the points of ``eyeballs[i]``, the displacement of eye
``i``'s pupil row. The rigid accessories' overlay (``rigid_points``, :mod:`.rigid`) only
turns with the head. Then a lip pair whose heights differ by less than ``lip_seal`` (the
closed mouth) moves both to their mean position. Last, before the rotation, every point is
raised along z by the skirt's depth field around the mask's rim (:mod:`.skirt`, built from
the rim and its constants alone): the mask and interior where they are after the
deformation (the 2 mm table, :class:`.skirt.LiftField`), the overlay at its place, the image
plane's grid exactly (its wider inner fall).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EyeRig", "FieldRig", "Rig"]


@dataclass(frozen=True)
class EyeRig:
    """One eye: ``pupil``, ``top`` (3.1/3.2), ``bottom`` (3.3/3.4) and ``middle`` (the middle
    row, pupil included) are control-table rows; mm for lengths; FAPs 0-based."""

    pupil: int
    top: int
    bottom: int
    middle: np.ndarray  # (n,) int
    middle_offset: np.ndarray  # (n, 3) mm: middle vertex − its point on the lid-to-lid segment
    gap: float  # neutral lid opening at the middle (top − bottom, y), mm
    half_width: float  # half the corner-to-corner width, mm
    yaw_fap: int  # 0-based index of the FAP turning this eyeball (23/24 → 22/23)
    pitch_fap: int  # 0-based index of the FAP tilting it (25/26 → 24/25)
    upper: np.ndarray  # (n,) int mask vertices: the upper lid above the middle row
    lower: np.ndarray  # (n,) int mask vertices: the lower lid below it
    corners: np.ndarray  # (2,) int mask vertices: the eye corners (3.7/3.11, 3.8/3.12)


@dataclass(frozen=True)
class FieldRig:
    """One RBF field: its control-table rows and the mask vertices it moves."""

    controls: np.ndarray  # (n,) int, rows of Rig.controls
    targets: np.ndarray  # (m,) int, mask vertex indices


@dataclass(frozen=True)
class Rig:
    """What the animator deforms the head with (see the module docstring); mm throughout."""

    controls: np.ndarray  # (C,) int: the mask vertex of each control-table row
    fields: tuple[FieldRig, ...]  # in the order the animator applies them
    eyes: tuple[EyeRig, ...]  # left, right
    cavity_points: np.ndarray  # (K, 3) float64: the neutral interior (mouth, eyeballs)
    cavity_linear: np.ndarray  # (3K, 68) float64: interior displacement, mm per FAPU
    eyeballs: tuple[np.ndarray, ...]  # per eye: interior points that take its pupil's motion
    mask_triangles: np.ndarray  # (T', 3) int: the mask's triangles drawn (eye openings left out)
    rigid_points: np.ndarray | None  # (R, 3): the rigid accessories' overlay (head rotation only)
    lip_pairs: np.ndarray  # (n, 2) int: upper- and lower-lip vertex at one place of the lip line
    lip_seal: float  # mm: a pair whose heights differ by less than this is closed
    eyeball_radius: float  # r of the pupil term, mm
    pupil_limit_x: float  # horizontal pupil limit, fraction of the eye half-width
    pupil_limit_y: float  # vertical pupil limit, fraction of the current lid opening
    chin_y: float  # rotation weights (FaceAnimator): full head rotation above this, mm
    neck_bottom_y: float  # ... none at the bottom of the neck, mm
    neck_half: float  # half width of the neck, mm
    weight_steps: int  # weights are quantised to k / weight_steps
    plane_step_px: int  # image-plane grid spacing, photo pixels
