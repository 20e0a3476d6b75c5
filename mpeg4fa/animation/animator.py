"""FAP frames → deformed, rotated, textured meshes of a 2½-D head (paper Section 4.2).

Pipeline for one frame:

1. FAP 1/2 are folded into the low-level values (:mod:`.keyframes`); masked low-level FAPs
   are added on top (our rule, docs/conformance.md).
2. Each translational FAP moves its feature point by ``value × FAPU`` along its axis
   (:class:`mpeg4fa.fdp.fapu.Fapu`). The lower lip and chin ride with the jaw (FAPs 3, 14, 15);
   eyelid contours follow FAPs 19–22 along the eye's lens profile so that a closed lid lies
   exactly on the other lid; the pupil vertices follow the eyeball FAPs 23–26.
3. Three RBF fields (eq. 7, φ(r) = e^(−r/64)) carry these control displacements to every
   vertex: the upper lip from the upper mouth, nose and cheek points; the lower lip from the
   lower mouth and chin points; everything else (face, hindbrain, neck) from one field over
   all face points, so there are no seams. Static vertices (hindbrain rim, bottom of the neck)
   are zero-displacement controls in every field.
4. Head rotation (FAPs 48–50, about the neck joint) with a weight that is 1 on the head and
   falls to 0 down the neck, applied alike to the mask, the interior and the image plane.
   The interior moves linearly with the jaw and tongue FAPs (upper teeth with the head only);
   each eyeball takes its pupil's displacement. Before the rotation every point drawn is
   raised by the skirt's static depth field around the mask's rim (:mod:`.skirt`), so that a
   turned head compresses the outer cheek and ear instead of cutting the face against them.

:meth:`FaceAnimator.meshes` returns, in draw order, the image plane (a 16-pixel grid
carrying the photo and its alpha table), the mask, the interior (:mod:`.interior`: the mouth
— back wall, teeth, tongue — and the eyeballs, behind the mask and seen only through its
openings: the parted lips and the eye openings, whose triangles the mask leaves out), then
the rigid accessories' overlay (:mod:`.rigid`) if the head has some. With
``split_plane`` the image plane comes as two meshes: its unmoving part (triangles whose three
vertices have rotation weight 0: the body and the sides of the neck), one and the same
:class:`TexturedMesh` every frame, and the rest; a :class:`mpeg4fa.render.RenderCache` then
composites the unmoving part from its recorded fragments while the head turns. The pictures
are the same either way (tests/test_animation_animator.py). Grid cells over the photo's
background (alpha 0 wherever their fragments can sample) are left out of the plane: they
would draw nothing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace

import numba
import numpy as np

from mpeg4fa.animation.feather import boundary_edges, rim_feather, texel_counts
from mpeg4fa.animation.interior import build_interior
from mpeg4fa.animation.rbf import RbfSystem, apply
from mpeg4fa.animation.rig import EyeRig, FieldRig, Rig
from mpeg4fa.animation.rigid import rigid_layer
from mpeg4fa.animation.skirt import SKIRT_PLANE_INNER_MM, lift_field, rim_lift
from mpeg4fa.errors import AnimationError
from mpeg4fa.fap.keyframe_file import KeyFrameFile
from mpeg4fa.fap.keyframes import key_tables, low_level_from_high
from mpeg4fa.fap.sequence import FapFrame
from mpeg4fa.fap.tables import FAPS, NUM_FAPS
from mpeg4fa.fdp.fapu import ANGLE_UNIT, Fapu
from mpeg4fa.fdp.head_model import LOWER_LIP, NECK, UPPER_LIP, HeadModel
from mpeg4fa.render import Camera, TexturedMesh

__all__ = ["DERIVED", "EYEBALL_PITCH_FAPS", "EYEBALL_RADIUS_ES", "EYEBALL_YAW_FAPS",
           "EYE_POINTS", "INNER_LOWER", "INNER_UPPER", "JAW_RIDE", "LIP_SEAL_MM", "LOWER_FIELD",
           "NECK_FALL", "PLANE_STEP_PX", "PUPIL_LIMIT_X", "PUPIL_LIMIT_Y", "REQUIRED_POINTS",
           "UPPER_FIELD", "WEIGHT_STEPS", "FaceAnimator", "default_camera", "head_box_y",
           "rotation_matrices", "rotation_matrix"]

#: Feature points whose displacement follows the jaw, with the fraction (our choice).
JAW_RIDE: dict[str, float] = {
    "2.3": 1.0, "8.2": 1.0, "2.8": 0.85, "2.9": 0.85, "8.7": 0.9, "8.8": 0.9,
    "2.4": 0.5, "2.5": 0.5, "8.3": 0.5, "8.4": 0.5, "2.10": 1.0, "2.11": 1.0, "2.12": 1.0,
    "2.13": 0.3, "2.14": 0.3,
}
#: Feature points no FAP drives that follow the mean of others (our choice).
DERIVED: dict[str, tuple[str, ...]] = {
    "8.9": ("8.1", "8.5"), "8.10": ("8.1", "8.6"),
}
INNER_UPPER = ("2.2", "2.6", "2.7")
INNER_LOWER = ("2.3", "2.8", "2.9")
UPPER_FIELD = INNER_UPPER + ("2.4", "2.5", "8.1", "8.5", "8.6", "8.9", "8.10", "8.3", "8.4",
                             "9.15", "9.1", "9.2", "9.3", "5.1", "5.2", "5.3", "5.4")
LOWER_FIELD = INNER_LOWER + ("2.4", "2.5", "8.2", "8.7", "8.8", "8.3", "8.4", "2.1", "2.10",
                             "2.11", "2.12", "2.13", "2.14", "5.1", "5.2")
#: Per eye (left, right): the feature points of its pupil, upper-lid and lower-lid middles and
#: its two corners.
EYE_POINTS = (("3.5", "3.1", "3.3", ("3.7", "3.11")), ("3.6", "3.2", "3.4", ("3.8", "3.12")))
#: Eyeball radius relative to the eye separation ES0 (≈ 12 mm for 64 mm), our choice.
EYEBALL_RADIUS_ES = 12.0 / 64.0
#: The pupil stays within this fraction of the eye half-width from its neutral place
#: horizontally, and of the current lid opening vertically (our choice).
PUPIL_LIMIT_X = 0.3
PUPIL_LIMIT_Y = 0.3
#: 0-based FAP indices turning (FAPs 23, 24) and tilting (FAPs 25, 26) the left, right eyeball.
EYEBALL_YAW_FAPS = (22, 23)
EYEBALL_PITCH_FAPS = (24, 25)
#: Lip pairs (the upper and lower lip's vertices at one place on the closed mouth line) whose
#: heights differ by less than this (mm) are closed: both take their mean, so that no
#: hairline crack shows the teeth (the two lip fields differ by ~0.03 mm there).
LIP_SEAL_MM = 0.01
#: Rotation weights are quantised to this many steps (a few distinct rotations per frame).
WEIGHT_STEPS = 64
#: Image-plane grid spacing, photo pixels.
PLANE_STEP_PX = 16
#: Fraction of the neck (chin to its bottom) over which the head's rotation weight falls
#: under the jaw (within two neck half-widths of the middle): slow enough that nodding by
#: 15° does not fold the lifted jaw over the neck (:meth:`FaceAnimator._weights`; our choice).
NECK_FALL = 0.75


@numba.njit(cache=True)
def _sincos_kernel(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    two_pi = 6.283185307179586
    s_out = np.empty_like(x)
    c_out = np.empty_like(x)
    for i in range(x.size):
        a = x[i] - two_pi * np.rint(x[i] / two_pi)
        a2 = a * a
        s, c, ts, tc = a, 1.0, a, 1.0
        for k in range(1, 16):
            ts = -ts * a2 / ((2 * k) * (2 * k + 1))
            tc = -tc * a2 / ((2 * k - 1) * (2 * k))
            s += ts
            c += tc
        s_out[i] = s
        c_out[i] = c
    return s_out, c_out


@numba.njit(cache=True)
def _rotate_kernel(points: np.ndarray, moving: np.ndarray, steps: np.ndarray,
                   rotations: np.ndarray, joint: np.ndarray) -> np.ndarray:
    """A copy of ``points`` with each row ``moving[i]`` turned by ``rotations[steps[i]]``
    about ``joint``: a fixed-order 3×3 product (no BLAS, no fastmath: reproducible bits)."""
    out = points.copy()
    for i in range(moving.size):
        p = moving[i]
        m = steps[i]  # (indexed, not a view per point: a view costs more than the product)
        qx = points[p, 0] - joint[0]
        qy = points[p, 1] - joint[1]
        qz = points[p, 2] - joint[2]
        for k in range(3):
            out[p, k] = joint[k] + (qx * rotations[m, k, 0] + qy * rotations[m, k, 1]
                                    + qz * rotations[m, k, 2])
    return out


def _sincos(x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """sin and cos (elementwise) from a fixed Taylor evaluation: IEEE basic operations in a
    fixed order, no libm, so the same bits on every machine (|x| ≤ π after reduction)."""
    a = np.asarray(x, dtype=np.float64)
    s, c = _sincos_kernel(np.ascontiguousarray(a.reshape(-1)))
    return s.reshape(a.shape), c.reshape(a.shape)


def rotation_matrices(pitch: np.ndarray | float, yaw: np.ndarray | float,
                      roll: np.ndarray | float) -> np.ndarray:
    """(N,3,3) R = Ry(yaw) · Rx(pitch) · Rz(roll), radians, written out element by element
    (no BLAS, so no fused or reordered arithmetic)."""
    sp, cp = _sincos(pitch)
    sy, cy = _sincos(yaw)
    sr, cr = _sincos(roll)
    r = np.empty(np.shape(sp) + (3, 3))
    r[..., 0, 0] = cy * cr + sy * sp * sr
    r[..., 0, 1] = sy * sp * cr - cy * sr
    r[..., 0, 2] = sy * cp
    r[..., 1, 0] = cp * sr
    r[..., 1, 1] = cp * cr
    r[..., 1, 2] = -sp
    r[..., 2, 0] = cy * sp * sr - sy * cr
    r[..., 2, 1] = sy * sr + cy * sp * cr
    r[..., 2, 2] = cy * cp
    return r


def rotation_matrix(pitch: float, yaw: float, roll: float) -> np.ndarray:
    """R = Ry(yaw) · Rx(pitch) · Rz(roll), radians; +pitch nods down, +yaw turns to the face's
    left, +roll tilts the top of the head to the face's right (FAPs 48–50, facts §6.2)."""
    return rotation_matrices(np.float64(pitch), np.float64(yaw), np.float64(roll))


@dataclass
class _Field:
    """One RBF field: control vertices (indices into the control table) and the vertices it
    moves, with the precomputed influence matrix."""

    controls: np.ndarray
    targets: np.ndarray
    influence: np.ndarray


def _no_rows() -> np.ndarray:
    return np.zeros(0, np.int64)


@dataclass
class _Eye:
    """Vertex indices of one eye opening and its lens profile (neutral face)."""

    pupil: int
    top: int
    bottom: int
    middle: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    opening: np.ndarray  # lid gap at each column / gap at the middle
    middle_at: np.ndarray  # where the middle row sits between the lids (0 lower, 1 upper)
    half_width: float
    corners: np.ndarray  # the two corner vertices
    gap: float  # lid gap at the middle, mm
    blend: np.ndarray  # e of the lid rule, 0 in the middle, 1 at the corners
    span: np.ndarray  # upper-lid vertex → its lower-lid partner, mm
    offset: np.ndarray  # middle vertex − its point on that segment, mm
    # the same vertices as control-table rows (set once the control table is built)
    upper_c: np.ndarray = dataclasses.field(default_factory=_no_rows)
    lower_c: np.ndarray = dataclasses.field(default_factory=_no_rows)
    middle_c: np.ndarray = dataclasses.field(default_factory=_no_rows)

    def vertices(self) -> set[int]:
        return set(self.middle.tolist()) | set(self.upper.tolist()) | set(self.lower.tolist())


@dataclass(frozen=True)
class _Weights:
    """Quantised rotation weights of a point set: the points that move (weight > 0) and
    their weights in steps of 1/WEIGHT_STEPS."""

    moving: np.ndarray
    steps: np.ndarray

    @classmethod
    def of(cls, steps: np.ndarray) -> _Weights:
        moving = np.flatnonzero(steps)
        return cls(moving, steps[moving])


def _sub_mesh(points: np.ndarray, triangles: np.ndarray, uv: np.ndarray, texture: np.ndarray,
              alpha: np.ndarray) -> tuple[TexturedMesh, np.ndarray]:
    """The image-plane mesh of ``triangles`` alone (vertices renumbered in their order) and
    the plane vertices it uses."""
    used = np.unique(triangles)
    renumber = np.zeros(len(points), dtype=np.int64)
    renumber[used] = np.arange(len(used))
    return TexturedMesh(points[used], renumber[triangles], uv[used], texture, alpha), used


def _transparent(triangles: np.ndarray, uv: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Triangles whose every fragment has alpha 0 (so the rasteriser draws nothing of them,
    not even depth): no texel they can sample has alpha > 0 (:func:`.feather.texel_counts`)."""
    return texel_counts(triangles, uv, alpha > 0) == 0


def _one_ring(triangles: np.ndarray, v: int) -> np.ndarray:
    return np.setdiff1d(np.unique(triangles[(triangles == v).any(axis=1)]), [v])


#: Feature points the animator needs on the mask (FAPU, eyes, lips, jaw).
REQUIRED_POINTS = ("2.1", "2.2", "2.3", "2.4", "2.5", "3.1", "3.2", "3.3", "3.4", "3.5", "3.6",
                   "3.7", "3.8", "3.11", "3.12", "8.1", "8.2", "8.3", "8.4", "9.15")


class FaceAnimator:
    """Animates one :class:`HeadModel`; the RBF systems are factorised once, here."""

    def __init__(self, head: HeadModel, keyframes: KeyFrameFile | None = None) -> None:
        """``keyframes`` (e.g. measured by ``mpeg4fa capture keyframes``) replace the
        built-in viseme/expression key frames FAP 1 and FAP 2 select."""
        missing = [p for p in REQUIRED_POINTS if p not in head.feature_points]
        if missing:
            raise AnimationError(f"head {head.name!r} lacks feature points {', '.join(missing)}")
        if head.texture is None or head.alpha is None:
            raise AnimationError(f"head {head.name!r} has no texture: individualise it first")
        self.head = head
        self.texture, self.alpha = head.texture, head.alpha
        self.key_tables = key_tables(keyframes)
        self.neutral = head.vertices.astype(np.float64)
        self.fapu = Fapu.from_feature_points(head.feature_point_positions())
        fp = head.feature_points
        self._fap_matrix = self.fapu.displacement_matrix()  # (68, 3) mm per FAPU
        self._fap_point = np.array([fp.get(f.feature_point, -1) if f.feature_point else -1
                                    for f in FAPS])
        self._setup_eyes()
        self._setup_controls()
        self._setup_cavity()
        self._setup_fields()
        self._setup_rotation_weights()
        self._setup_plane()

    # -- construction ---------------------------------------------------------------------
    def _setup_eyes(self) -> None:
        """Each eye opening is a strip of three rows between the corners: upper lid, middle
        row (through the pupil) and lower lid. Walk the middle row from the pupil to both
        corners; above and below each middle vertex sit its lid vertices."""
        fp, v, tri = self.head.feature_points, self.neutral, self.head.triangles
        self._eyes = []
        for pupil, top, bottom, corners in EYE_POINTS:
            ends = {fp[corners[0]], fp[corners[1]]}
            row = [fp[pupil]]
            for direction in (1.0, -1.0):
                cur = fp[pupil]
                while True:
                    ring = _one_ring(tri, cur)
                    d = v[ring, :2] - v[cur, :2]
                    score = direction * d[:, 0] / np.hypot(d[:, 0], d[:, 1])
                    nxt = int(ring[np.argmax(score)])
                    if nxt in ends or len(row) > 32:
                        break
                    row = row + [nxt] if direction > 0 else [nxt] + row
                    cur = nxt
            mids, ups, los = np.array(row), [], []
            for m in mids:
                ring = _one_ring(tri, int(m))
                d = v[ring, :2] - v[m, :2]
                vertical = d[:, 1] / np.hypot(d[:, 0], d[:, 1])
                ups.append(int(ring[np.argmax(vertical)]))
                los.append(int(ring[np.argmin(vertical)]))
            ups_a, los_a = np.array(ups), np.array(los)
            gap_mid = v[fp[top], 1] - v[fp[bottom], 1]
            gaps = v[ups_a, 1] - v[los_a, 1]
            s_mid = (v[mids, 1] - v[los_a, 1]) / gaps
            opening = gaps / gap_mid
            on_segment = v[los_a] + s_mid[:, None] * (v[ups_a] - v[los_a])
            self._eyes.append(_Eye(fp[pupil], fp[top], fp[bottom], mids, ups_a, los_a,
                                   opening, s_mid,
                                   abs(v[fp[corners[0]], 0] - v[fp[corners[1]], 0]) / 2,
                                   np.array([fp[c] for c in corners]),
                                   gap=float(gap_mid),
                                   blend=np.clip(2.0 * (1.0 - opening), 0.0, 1.0),
                                   span=v[los_a] - v[ups_a],
                                   offset=v[mids] - on_segment))

    def _setup_controls(self) -> None:
        """The control table: every vertex whose displacement is set explicitly."""
        head, fp = self.head, self.head.feature_points
        ctrl = set(np.flatnonzero(head.static).tolist())
        ctrl |= {v for label, v in fp.items()}
        for eye in self._eyes:
            ctrl |= eye.vertices()
        self._ctrl = np.array(sorted(ctrl))
        self._ctrl_pos = {int(v): i for i, v in enumerate(self._ctrl)}
        for eye in self._eyes:
            eye.upper_c, eye.lower_c, eye.middle_c = (
                np.array([self._ctrl_pos[int(i)] for i in rows])
                for rows in (eye.upper, eye.lower, eye.middle))
        self._setup_linear_map()

    def _setup_cavity(self) -> None:
        """The interior behind the mask's openings (:mod:`.interior`): mouth and eyeballs.
        The mask loses the triangles of the eye openings (those with a middle-row vertex),
        so that the eyeball behind shows through them."""
        v, tris = self.neutral, self.head.triangles
        a, b, c = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        floor = float(v[:, 2].min())

        def surface(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            """The neutral mask's depth at x, y (mm): on the mask's own triangles (the lowest
            mask depth outside it)."""
            dx, dy = np.ravel(x)[:, None] - a[:, 0], np.ravel(y)[:, None] - a[:, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                l1 = (dx * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * dy) / det
                l2 = ((b[:, 0] - a[:, 0]) * dy - dx * (b[:, 1] - a[:, 1])) / det
            inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9) & (det != 0)
            hit = inside.any(axis=1)
            k = np.argmax(inside, axis=1)
            rows = np.arange(len(k))
            z = (a[k, 2] + l1[rows, k] * (b[k, 2] - a[k, 2]) + l2[rows, k] * (c[k, 2] - a[k, 2]))
            return np.where(hit, z, floor).reshape(np.shape(x))

        fp, pos = self.head.feature_points, self._ctrl_pos
        lin = self._linear.reshape(-1, 3, NUM_FAPS)
        corners = np.stack([lin[pos[fp[p]], 0] for p in ("2.4", "2.5")])
        self._interior = build_interior(self.head, surface, self._fap_matrix, corners,
                                        [(e.upper, e.lower, e.corners, e.gap)
                                         for e in self._eyes],
                                        self.fapu.es0)
        self._rigid = rigid_layer(self.head, self.fapu.es0)
        if self._rigid is not None:
            layer = self._rigid
            drawn = layer.triangles[~_transparent(layer.triangles, layer.uv, layer.alpha)]
            self._rigid = replace(layer, triangles=drawn)
        self._cavity_neutral = self._interior.points
        middle = np.concatenate([e.middle for e in self._eyes])
        self._mask_tris = self.head.triangles[~np.isin(self.head.triangles, middle).any(axis=1)]
        self._feather = rim_feather(self.head, self._mask_tris)
        # the skirt (:mod:`.skirt`): one static depth field over the photo, added to every
        # point drawn — mask, interior, overlay, image plane — after the deformation (the RBF
        # fields keep the neutral mask's distances)
        rim_pairs = (self._feather.rim if self._feather is not None
                     else np.zeros((0, 2), np.int64))
        self._rim_xy = v[rim_pairs][:, :, :2]
        self._lift_field = lift_field(self._rim_xy)
        # the mask's edges to anti-alias: its openings (its rim fades out instead)
        edges = boundary_edges(self._mask_tris)
        if self._feather is not None:
            rim = {tuple(e) for e in self._feather.rim.tolist()}
            edges = edges[[tuple(e) not in rim for e in edges.tolist()]]
        self._mask_smooth = edges
        up = np.flatnonzero(self.head.regions == UPPER_LIP)
        lo = np.flatnonzero(self.head.regions == LOWER_LIP)
        same = np.all(v[up][:, None, :] == v[lo][None, :, :], axis=2)
        self._lip_pairs = np.column_stack([up[np.nonzero(same)[0]], lo[np.nonzero(same)[1]]])

    def _lifted(self, points: np.ndarray) -> np.ndarray:
        """``points`` (N, 3) mm raised by the skirt's depth where they are
        (:class:`.skirt.LiftField`): the deformed mask and interior, the overlay — so that a
        vertex the face moves under the overlay (a lid in a blink) keeps its depth below it."""
        out = points.copy()
        out[:, 2] += self._lift_field.at(points)
        return out

    def _setup_fields(self) -> None:
        head, fp, v = self.head, self.head.feature_points, self.neutral
        static = set(np.flatnonzero(head.static).tolist())
        lid_ctrl: set[int] = set()
        for eye in self._eyes:
            lid_ctrl |= eye.vertices()
        inner = {fp[p] for p in INNER_UPPER + INNER_LOWER if p in fp}
        face_ctrl = (static | {i for i in fp.values()} | lid_ctrl) - inner
        upper_ctrl = static | {fp[p] for p in UPPER_FIELD if p in fp}
        lower_ctrl = static | {fp[p] for p in LOWER_FIELD if p in fp}
        regions = head.regions
        n = len(v)
        explicit = np.zeros(n, bool)
        explicit[self._ctrl] = True
        upper_t = np.flatnonzero((regions == UPPER_LIP) & ~explicit)
        lower_t = np.flatnonzero((regions == LOWER_LIP) & ~explicit)
        face_t = np.flatnonzero((regions != UPPER_LIP) & (regions != LOWER_LIP) & ~explicit)
        self._fields = []
        for ctrl, targets in ((face_ctrl, face_t), (upper_ctrl, upper_t),
                              (lower_ctrl, lower_t)):
            c = np.array(sorted(ctrl))
            system = RbfSystem.fit(v[c])
            self._fields.append(_Field(np.array([self._ctrl_pos[int(i)] for i in c]),
                                       targets, system.influence(v[targets])))

    def _weights(self, xy: np.ndarray) -> np.ndarray:
        """Rotation weight at neutral positions: 1 on the head, 0 on the body (quantised)."""
        x, y = xy[:, 0], xy[:, 1]
        y_top = self._chin_y
        ramp = np.clip((y - self._neck_bottom_y) / (y_top - self._neck_bottom_y), 0, 1)
        neck_w = ramp * ramp * (3 - 2 * ramp)
        side = np.clip((np.abs(x) - self._neck_half) / self._neck_half + 1.0, 0, 1)
        neck_w = neck_w * (1 - side * side * (3 - 2 * side))
        span = y_top - self._neck_bottom_y
        head_t = np.clip((y - (y_top - 0.25 * span)) / (0.25 * span), 0, 1)
        head_w = head_t * head_t * (3 - 2 * head_t)
        # under the jaw, within two neck half-widths, the head's weight falls over
        # NECK_FALL of the neck instead: a point of depth z above the joint moves by
        # −w·θ·z on screen when the head nods by θ, so a fall steeper than 1/(θ·z) folds
        # the jaw over the neck — the skirt's 35 mm lift (:mod:`.skirt`) made it so there
        # (largest θ·z·w′ at 15°: 1.5 with the 25 % fall alone, 0.7 with this one)
        fall_t = np.clip((y - (y_top - NECK_FALL * span)) / (NECK_FALL * span), 0, 1)
        fall_x = np.clip((np.abs(x) - self._neck_half) / self._neck_half, 0, 1)
        fall_w = (fall_t * fall_t * (3 - 2 * fall_t)) * (1 - fall_x * fall_x * (3 - 2 * fall_x))
        w = np.maximum(np.maximum(neck_w, head_w), fall_w)
        return np.rint(w * WEIGHT_STEPS).astype(np.int64)

    def _setup_rotation_weights(self) -> None:
        v, fp, head = self.neutral, self.head.feature_points, self.head
        self._chin_y = float(v[fp["2.1"], 1])
        neck = head.regions == NECK
        self._neck_bottom_y = float(v[:, 1].min())
        self._neck_half = float(np.abs(v[neck, 0]).max()) if neck.any() else 40.0
        self._w_mask = _Weights.of(self._weights(v[:, :2]))
        if self._rigid is not None:
            self._rigid_points = self._lifted(self._rigid.points)
        self._w_cavity = _Weights.of(self._weights(self._cavity_neutral[:, :2]))
        if self._rigid is not None:
            self._w_rigid = _Weights.of(self._weights(self._rigid.points[:, :2]))
            self._rigid_still = self._rigid_mesh(self._rigid_points)

    def _rigid_mesh(self, points: np.ndarray) -> TexturedMesh:
        layer = self._rigid
        assert layer is not None
        return TexturedMesh(points, layer.triangles, layer.uv, self.texture, layer.alpha)

    def _setup_plane(self) -> None:
        head = self.head
        h, w = self.texture.shape[:2]
        xs = np.unique(np.append(np.arange(0, w, PLANE_STEP_PX), w)).astype(np.float64)
        ys = np.unique(np.append(np.arange(0, h, PLANE_STEP_PX), h)).astype(np.float64)
        gx, gy = np.meshgrid(xs, ys)
        px = np.column_stack([gx.ravel(), gy.ravel()])
        xy = head.photo_to_model(px)
        # the plane's skirt: the same height and outer fall, a wider one inside (hidden but
        # under the rim's feather)
        lift = rim_lift(xy, self._rim_xy, inner=SKIRT_PLANE_INNER_MM)
        self._plane_neutral = np.column_stack([xy, head.plane_z + lift])
        self._plane_uv = np.column_stack([px[:, 0] / w, px[:, 1] / h]).astype(np.float32)
        nx, ny = len(xs), len(ys)
        idx = np.arange(nx * ny).reshape(ny, nx)
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
        tris = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                               np.stack([b, c, d], -1).reshape(-1, 3)])
        # grid cells over the photo's background (alpha 0) draw nothing in any pose: dropped
        tris = tris[~_transparent(tris, self._plane_uv, self.alpha)]
        weights = self._weights(xy)
        self._w_plane = _Weights.of(weights)
        # the unmoving part: weight 0 at all three corners, so never rotated
        still = (weights[tris] == 0).all(axis=1)
        # the unmoving triangles first: drawn one after the other, the two parts are then
        # exactly the whole plane drawn as one mesh (the rasteriser fills triangles in order)
        self._plane_tris = np.concatenate([tris[still], tris[~still]])
        n_still = int(still.sum())
        self._plane_still = _sub_mesh(self._plane_neutral, self._plane_tris[:n_still],
                                      self._plane_uv, self.texture, self.alpha)[0]
        moving, used = _sub_mesh(self._plane_neutral, self._plane_tris[n_still:], self._plane_uv,
                                 self.texture, self.alpha)
        # the moving part's cells inside the photo's silhouette (alpha 255 wherever they
        # sample) first: while the head turns they are drawn as opaque
        # (TexturedMesh.opaque_triangles), so never textured behind the mask; a still head's
        # plane comes from its fragment layers (RenderCache) instead
        inside = texel_counts(moving.triangles, moving.uv, self.alpha < 255) == 0
        self._plane_moving = (self._plane_neutral[used], _Weights.of(weights[used]),
                              np.concatenate([moving.triangles[inside],
                                              moving.triangles[~inside]]),
                              moving.uv, int(inside.sum()))
        # the whole plane of a turning head in the order the two parts draw in: the moving
        # cells inside the silhouette (its opaque prefix), the unmoving part, the other
        # moving cells — the same pixels where the lifted plane (:mod:`.skirt`) turns over
        # parts of itself (opaque cells behind a semi-transparent edge)
        rest = self._plane_tris[n_still:]
        self._plane_turning = np.concatenate([rest[inside], self._plane_tris[:n_still],
                                              rest[~inside]])

    # -- per frame ------------------------------------------------------------------------
    def low_level(self, frame: FapFrame | None) -> np.ndarray:
        """(68,) float64 FAPU: FAP 1/2 folded in, plus the masked low-level values."""
        if frame is None:
            return np.zeros(NUM_FAPS)
        v = low_level_from_high(frame.viseme if frame.mask[0] else None,
                                frame.expression if frame.mask[1] else None,
                                self.key_tables)
        low = np.where(frame.mask, np.asarray(frame.values, dtype=np.float64), 0.0)
        low[:2] = 0.0
        return v + low

    def _setup_linear_map(self) -> None:
        """(3C, 68) matrix: FAP values → feature-point control displacements (mm), with the
        jaw ride and the derived points folded in."""
        fp, pos = self.head.feature_points, self._ctrl_pos
        m = np.zeros((len(self._ctrl), 3, NUM_FAPS))
        for k, f in enumerate(FAPS):
            if f.feature_point and f.axis is not None and f.feature_point in fp:
                m[pos[fp[f.feature_point]], :, k] += self._fap_matrix[k]
        for label, frac in JAW_RIDE.items():
            if label in fp:
                for k in (2, 13, 14):  # open_jaw, thrust_jaw, shift_jaw
                    m[pos[fp[label]], :, k] += frac * self._fap_matrix[k]
        for label, sources in DERIVED.items():
            if label in fp:
                m[pos[fp[label]]] = np.mean([m[pos[fp[s]]] for s in sources if s in fp], axis=0)
        self._linear = np.ascontiguousarray(m.reshape(-1, NUM_FAPS))

    def control_displacements(self, values: np.ndarray) -> np.ndarray:
        """(C,3) mm: displacement of every control vertex for 68 FAP values."""
        values = np.asarray(values, dtype=np.float64)
        out = apply(self._linear, values.reshape(-1, 1)).reshape(-1, 3)
        # eyelids (FAPs 19-22): f_u, f_l are the closed fractions of the opening at the middle
        # (1 = the lid reaches the other lid). Column i moves by τ_u, τ_l of its own gap
        # towards its partner: τ = f·(1 − e) + e·(f_u + f_l)/2, with e = 0 in the middle
        # (the FAP's exact motion) and e = 1 at the eye corners. τ_u + τ_l = f_u + f_l in
        # every column, so when the middle closes the whole lid line closes, and it closes
        # on a line through the corners instead of folding over the skin around them.
        pos, v0 = self._ctrl_pos, self.neutral
        radius = EYEBALL_RADIUS_ES * self.fapu.es0
        for side, eye in enumerate(self._eyes):
            f_u = -out[pos[eye.top], 1] / eye.gap
            f_l = out[pos[eye.bottom], 1] / eye.gap
            half = 0.5 * (f_u + f_l)
            tau_u = f_u * (1 - eye.blend) + eye.blend * half
            tau_l = f_l * (1 - eye.blend) + eye.blend * half
            du = tau_u[:, None] * eye.span
            dl = -tau_l[:, None] * eye.span
            out[eye.upper_c] = du
            out[eye.lower_c] = dl
            # the middle vertex keeps its place between the lids; its offset from the
            # lid-to-lid segment shrinks with the opening, so a closed column is one point
            top, bot = v0[eye.upper] + du, v0[eye.lower] + dl
            still_open = np.maximum(1.0 - tau_u - tau_l, 0.0)[:, None]
            at = eye.middle_at[:, None]
            out[eye.middle_c] = bot + at * (top - bot) + still_open * eye.offset - v0[eye.middle]
            sy, _ = _sincos(values[EYEBALL_YAW_FAPS[side]] * ANGLE_UNIT)
            sp, _ = _sincos(values[EYEBALL_PITCH_FAPS[side]] * ANGLE_UNIT)
            d_top, d_bot = out[pos[eye.top]], out[pos[eye.bottom]]
            gap = max(float(eye.gap + d_top[1] - d_bot[1]), 0.0)
            limit = PUPIL_LIMIT_X * eye.half_width
            out[pos[eye.pupil], 0] += np.clip(radius * sy, -limit, limit)
            out[pos[eye.pupil], 1] += np.clip(-radius * sp, -PUPIL_LIMIT_Y * gap,
                                              PUPIL_LIMIT_Y * gap)
        return out

    def rig(self) -> Rig:
        """The deformation rig (:mod:`mpeg4fa.animation.rig`): control table, RBF fields, eye
        data, cavity points and rotation-weight numbers, as copies."""
        pos = self._ctrl_pos
        eyes = tuple(
            EyeRig(pupil=pos[eye.pupil], top=pos[eye.top], bottom=pos[eye.bottom],
                   middle=eye.middle_c.copy(), middle_offset=eye.offset.copy(), gap=eye.gap,
                   half_width=float(eye.half_width), yaw_fap=EYEBALL_YAW_FAPS[side],
                   pitch_fap=EYEBALL_PITCH_FAPS[side], upper=eye.upper.copy(),
                   lower=eye.lower.copy(), corners=eye.corners.copy())
            for side, eye in enumerate(self._eyes))
        fields = tuple(FieldRig(controls=field.controls.copy(), targets=field.targets.copy())
                       for field in self._fields)
        interior = self._interior
        return Rig(controls=self._ctrl.copy(), fields=fields, eyes=eyes,
                   cavity_points=self._cavity_neutral.copy(),
                   cavity_linear=interior.linear.copy(),
                   eyeballs=tuple(e.copy() for e in interior.eyeballs),
                   mask_triangles=self._mask_tris.copy(),
                   rigid_points=None if self._rigid is None else self._rigid.points.copy(),
                   lip_pairs=self._lip_pairs.copy(), lip_seal=LIP_SEAL_MM,
                   eyeball_radius=EYEBALL_RADIUS_ES * self.fapu.es0,
                   pupil_limit_x=PUPIL_LIMIT_X, pupil_limit_y=PUPIL_LIMIT_Y,
                   chin_y=self._chin_y, neck_bottom_y=self._neck_bottom_y,
                   neck_half=self._neck_half, weight_steps=WEIGHT_STEPS,
                   plane_step_px=PLANE_STEP_PX)

    def deform(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mask vertices (V,3) and cavity vertices, mm, for 68 FAP values (before rotation)."""
        ctrl_d = self.control_displacements(np.asarray(values, dtype=np.float64))
        disp = np.zeros_like(self.neutral)
        disp[self._ctrl] = ctrl_d
        for field in self._fields:
            disp[field.targets] = apply(field.influence,
                                        np.ascontiguousarray(ctrl_d[field.controls]))
        mask = self.neutral + disp
        # the closed lip line: pairs that meet are one point (LIP_SEAL_MM)
        top, bottom = mask[self._lip_pairs[:, 0]], mask[self._lip_pairs[:, 1]]
        closed = np.abs(top[:, 1] - bottom[:, 1]) < LIP_SEAL_MM
        mean = 0.5 * (top[closed] + bottom[closed])
        mask[self._lip_pairs[closed, 0]] = mean
        mask[self._lip_pairs[closed, 1]] = mean
        cav_disp = apply(self._interior.linear,
                         np.asarray(values, dtype=np.float64).reshape(-1, 1)).reshape(-1, 3)
        for eye, ball in zip(self._eyes, self._interior.eyeballs, strict=True):
            cav_disp[ball] += ctrl_d[self._ctrl_pos[eye.pupil]]
        return mask, self._cavity_neutral + cav_disp

    def _rotations(self, values: np.ndarray) -> np.ndarray | None:
        """(65,3,3) rotations for the weights k/64 of the head angles, None if there are none."""
        angles = values[47:50] * ANGLE_UNIT  # pitch, yaw, roll
        if not np.any(angles):
            return None
        t = np.arange(WEIGHT_STEPS + 1) / WEIGHT_STEPS
        return rotation_matrices(angles[0] * t, angles[1] * t, angles[2] * t)

    def _rotate(self, points: np.ndarray, weights: _Weights, rotations: np.ndarray | None
                ) -> np.ndarray:
        """Rotate ``points`` about the neck joint by their weight of the head rotation; points
        of weight 0 keep their exact coordinates."""
        if rotations is None:
            return points
        return _rotate_kernel(points, weights.moving, weights.steps, rotations,
                              self.head.neck_joint.astype(np.float64))

    def meshes(self, frame: FapFrame | None = None, values: np.ndarray | None = None, *,
               split_plane: bool = False) -> list[TexturedMesh]:
        """Image plane, mask and interior for one frame (or 68 ``values``), in draw order,
        then, for a head with rigid accessories, their overlay (:mod:`.rigid`); with
        ``split_plane`` the plane is two meshes, its unmoving part first (module doc)."""
        vals = self.low_level(frame) if values is None else np.asarray(values, np.float64)
        if vals.shape != (NUM_FAPS,) or not np.isfinite(vals).all():
            raise AnimationError(f"need 68 finite FAP values, got shape {vals.shape}")
        mask_v, cav_v = self.deform(vals)
        mask_v, cav_v = self._lifted(mask_v), self._lifted(cav_v)
        rot = self._rotations(vals)
        mask_v = self._rotate(mask_v, self._w_mask, rot)
        cav_v = self._rotate(cav_v, self._w_cavity, rot)
        head = self.head
        if split_plane:
            points, weights, tris, uv, inside = self._plane_moving
            planes = [self._plane_still,
                      TexturedMesh(self._rotate(points, weights, rot), tris, uv, self.texture,
                                   self.alpha, opaque_triangles=0 if rot is None else inside)]
        else:
            plane_v = self._rotate(self._plane_neutral, self._w_plane, rot)
            planes = [TexturedMesh(plane_v, self._plane_tris, self._plane_uv, self.texture,
                                   self.alpha) if rot is None else
                      TexturedMesh(plane_v, self._plane_turning, self._plane_uv, self.texture,
                                   self.alpha, opaque_triangles=self._plane_moving[4])]
        layer = self._rigid
        # the mask before the interior: the z-buffer then drops the interior's hidden
        # fragments before texturing them (the same picture either way: it lies behind);
        # both anti-aliased: the mask's lip and eye openings (its rim fades into the plane,
        # :mod:`.feather`), and the interior's outlines (teeth and tongue over the back wall;
        # the wall's at the mouth corners of the widest visemes; the eyeballs' in the eye
        # openings of a turned head)
        feather = self._feather
        mask_tex = self.texture if layer is None else layer.mask_texture
        mask = (TexturedMesh(mask_v, self._mask_tris, head.uv, mask_tex,
                             smooth_edges=self._mask_smooth)
                if feather is None else
                TexturedMesh(mask_v, feather.triangles, head.uv, mask_tex, feather.alpha,
                             smooth_edges=self._mask_smooth, opaque_triangles=feather.opaque))
        out = planes + [
            mask,
            TexturedMesh(cav_v, self._interior.triangles, self._interior.uv,
                         self._interior.texture, smooth_edges=True),
        ]
        if layer is not None:  # the accessories: the head's rotation only
            out.append(self._rigid_still if rot is None else
                       self._rigid_mesh(self._rotate(self._rigid_points, self._w_rigid, rot)))
        return out


def head_box_y(head: HeadModel) -> tuple[float, float]:
    """Lowest and highest y (mm) of the head as drawn: the mask and the photo's own
    silhouette on the image plane (rows with alpha > 0 above the mask: cap, hair)."""
    v = head.vertices.astype(np.float64)
    top, bottom = float(v[:, 1].max()), float(v[:, 1].min())
    if head.alpha is not None:
        rows = np.flatnonzero((head.alpha > 0).any(axis=1))
        if rows.size:
            top = max(top, float(head.photo_to_model(np.array([[0.0, rows[0]]]))[0, 1]))
    return bottom, top


def default_camera(head: HeadModel, kind: str = "perspective") -> Camera:
    """The suggested front view of ``head``: framed on the head's bounding box
    (:func:`head_box_y`, the cap or hair included) from the bottom of the neck, with room
    above for the head turns of a talk (our choice, issue 22: roll 10° lifts the corners of
    a cap by ~4 % of the box); eye at 1.2 m for the perspective view."""
    bottom, top = head_box_y(head)
    height = 1.08 * (top - bottom)
    cy = 0.5 * (top + bottom) + 0.035 * height
    if kind == "orthographic":
        return Camera.orthographic((0.0, cy, 1000.0), (0.0, cy, 0.0), height=height)
    distance = 1200.0
    # the visible height is measured at the depth of the face (about 50 mm in front)
    fov = 2.0 * np.degrees(np.arctan(0.5 * height / (distance - 50.0)))
    return Camera.perspective((0.0, cy, distance), (0.0, cy, 0.0), fov_y=round(fov, 3))
