"""Adjustment of compensated capture to a head model and conversion to FAPs (paper
Section 4.2), and key-frame extraction.

1. Face axes: from the neutral frame's landmarks (x from the right to the left eyelid and
   mouth corner, y from the chin to the forehead made orthogonal to x, z = x × y), or the
   marker set's ``axes`` when landmarks are missing.
2. Displacements of every marker from the neutral frame, in face axes (mm).
3. Scaling to the head (Section 4.2, the ratios are head / subject): upper-face x by the
   lower-eyelid distance, upper-face y by the forehead–nose-tip distance; lower face (lips,
   chin) x by the mouth width, y by the nose-tip–chin distance; z everywhere by the
   cheek–lip depth distance.
4. FAP values: each marker on an FDP feature point drives the translational FAPs of that
   point; the value is the displacement's projection on the FAP's positive direction
   divided by the head's FAPU unit (``mpeg4fa.fdp.fapu.Fapu``). Head rotation gives FAPs
   48–50 (pitch, yaw, roll in AU) when the motion is supplied.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mpeg4fa.capture.compensate import HeadMotion
from mpeg4fa.capture.markerset import MarkerSet
from mpeg4fa.errors import CaptureError
from mpeg4fa.fap.keyframe_file import KeyFrame
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import FAPS, NUM_FAPS, expression_number, viseme_number
from mpeg4fa.fdp.fapu import Fapu
from mpeg4fa.fdp.points import FeaturePoints

__all__ = ["FACE_RANGES", "HEAD_LANDMARKS", "HEAD_POSES", "HEAD_ROTATION_FAPS",
           "INNER_FROM_OUTER", "LIP_PAIRS", "RANGE_GROUPS", "FapConversion", "Scaling",
           "capture_to_faps", "extract_key_frames", "face_axes", "head_distances", "key_frame",
           "kind_of", "load_labels", "plausible", "resample", "scaling", "subject_distances"]

#: The landmarks measured on the head model, as feature points (mean of the list). The FDP
#: has no sourced forehead point: our choice is the midpoint of the inner eyebrows 4.1/4.2.
HEAD_LANDMARKS: dict[str, tuple[str, ...]] = {
    "eyelid_l": ("3.3",), "eyelid_r": ("3.4",), "forehead": ("4.1", "4.2"),
    "nose_tip": ("9.3",), "mouth_corner_l": ("8.3",), "mouth_corner_r": ("8.4",),
    "chin": ("2.1",), "cheek": ("5.1", "5.2"), "lip": ("8.1",),
}
#: FAPs 48, 49, 50: head pitch (about +x, positive = down), yaw (about +y, positive =
#: left), roll (about +z, positive = right), facts §6.2 axis convention.
HEAD_ROTATION_FAPS = (48, 49, 50)
#: What FAPs 48–50 are measured from (``--head-pose``): the capture's median head pose over
#: the take (our choice, the default: the pose the actor mostly holds faces the viewer) or
#: the neutral frame's.
HEAD_POSES = ("median", "neutral")


def _ranges() -> dict[int, tuple[int, int]]:
    """The range a face can do, per FAP (FAPU; our choice, docs/capture.md): for every FAP
    the head's own key frames use, the span of those key frames (each viseme and expression
    alone, and the widest viseme "aa" with each expression — the tables are sized as the
    largest that leave every triangle of the default head unfolded); for the others the jaw
    moves by at most 300/1024 MNS forward and 200/1024 MW sideways, cheeks and nose by
    300/1024 of their unit, and the head turns by at most 30° (the paper's 2½D limit)."""
    from mpeg4fa.fap.keyframes import EXPRESSION_KEYFRAMES, VISEME_KEYFRAMES

    r: dict[int, tuple[int, int]] = {}
    for faps, lim in (((14,), (0, 300)), ((15,), (-200, 200)),
                      ((39, 40, 64, 65, 66, 67, 68), (-300, 300)),
                      ((48, 49, 50), (-52360, 52360))):
        for f in faps:
            r[f] = lim
    keys = np.vstack([VISEME_KEYFRAMES, EXPRESSION_KEYFRAMES,
                      VISEME_KEYFRAMES[10] + EXPRESSION_KEYFRAMES])
    for k in np.flatnonzero(np.any(keys != 0, axis=0)):
        r[int(k) + 1] = (int(min(keys[:, k].min(), 0)), int(max(keys[:, k].max(), 0)))
    return r


#: Plausible range of every FAP a capture may drive (FAPU); others: ±300.
FACE_RANGES: dict[int, tuple[int, int]] = _ranges()
#: FAPs scaled together into :data:`FACE_RANGES` (mouth and jaw; eyes, brows, cheeks, nose).
RANGE_GROUPS = (tuple(range(3, 19)) + tuple(range(51, 61)),
                (19, 20, 21, 22, *range(31, 43), *range(61, 65)))
#: Inner-lip FAPs that follow the outer contour's when the capture marks only the outer lip
#: (our choice: the lips move as one body, mouth_shape's inner/outer ratio is ~1).
INNER_FROM_OUTER = {4: 51, 5: 52, 6: 53, 7: 54, 8: 55, 9: 56, 10: 57, 11: 58, 12: 59, 13: 60}
#: (upper FAP, lower FAP, upper point, lower point): the lower lip may rise and the upper
#: lip fall only until they meet (no crossing).
LIP_PAIRS = ((4, 5, "2.2", "2.3"), (8, 10, "2.6", "2.8"), (9, 11, "2.7", "2.9"),
             (51, 52, "8.1", "8.2"), (55, 57, "8.5", "8.7"), (56, 58, "8.6", "8.8"))


def plausible(values: np.ndarray, mask: np.ndarray, head_points: FeaturePoints | dict,
              fapu: Fapu) -> dict[int, int]:
    """Make captured FAP values ``(n, 68)`` (in place) something the head can do: inner lips
    follow the outer lips where only those are measured, every FAP is clipped to
    :data:`FACE_RANGES` (scaled by one factor per frame and :data:`RANGE_GROUPS` group, then
    clipped), and each upper/lower lip pair is pulled back where the lips would cross.
    Returns ``{fap: frames changed}``."""
    for inner, outer in INNER_FROM_OUTER.items():
        take = ~mask[:, inner - 1] & mask[:, outer - 1]
        values[take, inner - 1] = values[take, outer - 1]
        mask[:, inner - 1] |= take
    before = values.copy()
    lo, hi = (np.array([FACE_RANGES.get(f, (-300, 300))[i] for f in range(1, NUM_FAPS + 1)],
                       dtype=np.float64) for i in (0, 1))
    for group in RANGE_GROUPS:
        # one factor per frame and group keeps the shape (clipping each FAP alone would
        # flatten a wide smile into a different one)
        cols = [f - 1 for f in group]
        v = values[:, cols]
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(v > hi[cols], hi[cols] / v, np.where(v < lo[cols], lo[cols] / v,
                                                                 1.0))
        values[:, cols] = v * room.min(axis=1, keepdims=True)
    np.clip(values, lo, hi, out=values)
    mns = fapu.unit("MNS")
    for up, low, p_up, p_low in LIP_PAIRS:
        if p_up not in head_points or p_low not in head_points:
            continue
        gap = (float(head_points[p_up][1]) - float(head_points[p_low][1])) / mns
        excess = np.maximum(values[:, up - 1] + values[:, low - 1] - gap, 0.0)
        # split between the two lips where both are driven, else all on the driven one
        share = np.where(mask[:, low - 1], np.where(mask[:, up - 1], 0.5, 0.0), 1.0)
        values[:, up - 1] -= share * excess
        values[:, low - 1] -= (1.0 - share) * excess
    changed = np.abs(values - before) > 0.5
    return {f + 1: int(c) for f, c in enumerate(changed.sum(axis=0)) if c}


@dataclass(frozen=True)
class Scaling:
    """Per-region (x, y, z) scale factors head / subject (Section 4.2)."""

    upper: tuple[float, float, float]
    lower: tuple[float, float, float]

    def as_dict(self) -> dict:
        return {"upper": list(self.upper), "lower": list(self.lower)}


def _landmark(points: np.ndarray, labels: list[str], names: list[str]) -> np.ndarray:
    """Mean position of the markers ``names`` in one frame ``points`` ``(m, 3)``."""
    idx = [labels.index(n) for n in names if n in labels]
    if len(idx) != len(names):
        raise CaptureError(f"landmark markers {names} not all in the capture")
    return points[idx].mean(axis=0)


def face_axes(neutral: np.ndarray, labels: list[str], markers: MarkerSet) -> np.ndarray:
    """3×3 rows +x (face's left), +y (up), +z (out of the face) in capture coordinates."""
    lm = markers.landmarks
    need = ("eyelid_l", "eyelid_r", "mouth_corner_l", "mouth_corner_r", "forehead", "chin")
    if not all(k in lm for k in need):
        return markers.axes
    p = {k: _landmark(neutral, labels, lm[k]) for k in need}
    if not all(np.isfinite(v).all() for v in p.values()):
        return markers.axes
    x = (p["eyelid_l"] - p["eyelid_r"]) + (p["mouth_corner_l"] - p["mouth_corner_r"])
    x /= np.linalg.norm(x)
    y = p["forehead"] - p["chin"]
    y -= (y @ x) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)])


def _distances(pos: dict[str, np.ndarray]) -> dict[str, float]:
    """The five Section 4.2 distances (face axes, mm)."""
    return {
        "eyelids_x": abs(pos["eyelid_l"][0] - pos["eyelid_r"][0]),
        "forehead_nose_y": abs(pos["forehead"][1] - pos["nose_tip"][1]),
        "mouth_width_x": abs(pos["mouth_corner_l"][0] - pos["mouth_corner_r"][0]),
        "nose_chin_y": abs(pos["nose_tip"][1] - pos["chin"][1]),
        "cheek_lip_z": abs(pos["lip"][2] - pos["cheek"][2]),
    }


def head_distances(head_points: FeaturePoints | dict) -> dict[str, float]:
    """Section 4.2 distances on the head model (feature points in head axes, mm)."""
    fp = head_points
    pos = {}
    for k, ids in HEAD_LANDMARKS.items():
        missing = [i for i in ids if i not in fp]
        if missing:
            raise CaptureError(f"head model lacks feature point(s) {', '.join(missing)}")
        pos[k] = np.mean([np.asarray(fp[i], dtype=np.float64) for i in ids], axis=0)
    return _distances(pos)


def subject_distances(neutral_face: np.ndarray, labels: list[str],
                      markers: MarkerSet) -> dict[str, float]:
    """Section 4.2 distances on the captured neutral face (face axes, mm)."""
    missing = [k for k in HEAD_LANDMARKS if k not in markers.landmarks]
    if missing:
        raise CaptureError(f"marker set lacks landmark(s) {', '.join(missing)}")
    pos = {k: _landmark(neutral_face, labels, markers.landmarks[k]) for k in HEAD_LANDMARKS}
    bad = [k for k, v in pos.items() if not np.isfinite(v).all()]
    if bad:
        raise CaptureError(f"landmark(s) {', '.join(bad)} missing in the neutral frame")
    return _distances(pos)


def scaling(subject: dict[str, float], head: dict[str, float]) -> Scaling:
    """Scale factors head / subject of each distance."""
    def ratio(k: str) -> float:
        if not subject[k] > 1e-6:
            raise CaptureError(f"subject distance {k} is zero; check the landmarks")
        return head[k] / subject[k]

    z = ratio("cheek_lip_z")
    return Scaling((ratio("eyelids_x"), ratio("forehead_nose_y"), z),
                   (ratio("mouth_width_x"), ratio("nose_chin_y"), z))


@dataclass
class FapConversion:
    """Result of :func:`capture_to_faps`."""

    sequence: FapSequence
    scaling: Scaling
    axes: np.ndarray
    displacements: np.ndarray      # (n, m, 3) scaled displacements in face axes, mm
    limited: dict[int, int]        # {fap: frames :func:`plausible` changed}


def capture_to_faps(compensated: np.ndarray, labels: list[str], rate: float,
                    markers: MarkerSet, head_points: FeaturePoints | dict,
                    fapu: Fapu, *, neutral_frame: int = 0, motion: HeadMotion | None = None,
                    head_pose: str = "median", name: str = "") -> FapConversion:
    """Convert compensated trajectories ``(n, m, 3)`` (mm) to a FAP sequence for a head with
    feature points ``head_points`` and units ``fapu``. FAPs of a marker missing in a frame
    are left unmasked in that frame (never zero-filled). With ``motion``, FAPs 48–50 give
    the head's rotation from ``head_pose`` (:data:`HEAD_POSES`)."""
    if head_pose not in HEAD_POSES:
        raise CaptureError(f"head pose must be one of {', '.join(HEAD_POSES)}, not "
                           f"{head_pose!r}")
    n, m = compensated.shape[:2]
    if not 0 <= neutral_frame < n:
        raise CaptureError(f"neutral frame {neutral_frame} outside 0..{n - 1}")
    neutral = compensated[neutral_frame]
    axes = face_axes(neutral, labels, markers)
    face = compensated @ axes.T
    neutral_face = face[neutral_frame]
    scale = scaling(subject_distances(neutral_face, labels, markers), head_distances(head_points))
    disp = face - neutral_face[None]
    factors = np.ones((m, 3))
    for j, label in enumerate(labels):
        region = markers.region_of(label)
        if region == "upper":
            factors[j] = scale.upper
        elif region in ("lips", "chin"):
            factors[j] = scale.lower
    disp = disp * factors[None]

    values = np.zeros((n, NUM_FAPS))
    mask = np.zeros((n, NUM_FAPS), dtype=bool)
    direction = fapu.displacement_matrix()      # one FAPU of displacement per FAP
    unit_len2 = (direction ** 2).sum(axis=1)
    for label, fp_id in markers.feature_points.items():
        if label not in labels:
            continue
        j = labels.index(label)
        ok = np.isfinite(disp[:, j]).all(axis=1)
        for info in FAPS:
            k = info.number - 1
            if info.feature_point != fp_id or unit_len2[k] == 0:
                continue
            v = np.where(ok, disp[:, j] @ direction[k] / unit_len2[k], 0.0)
            if info.bidirectional is False:
                v = np.maximum(v, 0.0)   # our choice: unidirectional FAPs never go negative
            values[:, k] = v
            mask[:, k] = ok
    if motion is not None:
        rot = Rotation.from_matrix(np.einsum("ij,njk,lk->nil", axes, motion.rotations, axes))
        if head_pose == "median":
            # the median pose: the per-component median of the rotation vectors from the
            # neutral frame (robust to the moments the head is thrown back); each frame's
            # rotation from it, R_med⁻¹ R_k, in the median pose's own axes
            rot = Rotation.from_rotvec(np.median(rot.as_rotvec(), axis=0)).inv() * rot
        # our choice of composition: R = R_y(yaw) R_x(pitch) R_z(roll) (intrinsic Y-X-Z)
        yaw, pitch, roll = rot.as_euler("YXZ").T
        for fap, angle in zip(HEAD_ROTATION_FAPS, (pitch, yaw, roll), strict=True):
            values[:, fap - 1] = angle / fapu.unit("AU")
            mask[:, fap - 1] = True
    limited = plausible(values, mask, head_points, fapu)
    seq = FapSequence(np.rint(values).astype(np.int32), mask, np.zeros((n, 4)),
                      np.zeros((n, 6)), rate, np.arange(n), name)
    return FapConversion(seq, scale, axes, disp, limited)


def resample(seq: FapSequence, fps: float) -> FapSequence:
    """``seq`` at ``fps`` frames per second (nearest source frame; masks follow)."""
    if not fps > 0:
        raise CaptureError(f"frame rate {fps} must be positive")
    n_out = max(1, int(np.floor(seq.duration * fps + 1e-9)))
    src = np.minimum(np.rint(np.arange(n_out) * seq.frame_rate / fps).astype(int),
                     len(seq) - 1)
    return FapSequence(seq.values[src], seq.mask[src], seq.viseme[src], seq.expression[src],
                       fps, np.arange(n_out), seq.name, dict(seq.meta))


def load_labels(path: str | Path) -> list[dict]:
    """Labelled ranges: a JSON list of ``{"start": s, "end": s, "viseme"|"expression": name
    or number}`` (seconds from the first frame)."""
    from mpeg4fa._bytes import read_json
    from mpeg4fa.errors import MarkerSetError

    items = read_json(path, MarkerSetError)
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise MarkerSetError("labels must be a JSON list of objects", path=str(path))
    return items


def _activity(seq: FapSequence) -> np.ndarray:
    """Per-frame FAP activity: sum of |value| over the masked low-level FAPs, head rotation
    excluded."""
    active = np.where(seq.mask, np.abs(seq.values.astype(np.float64)), 0.0)
    active[:, :2] = 0.0
    active[:, [f - 1 for f in HEAD_ROTATION_FAPS]] = 0.0
    return active.sum(axis=1)


def key_frame(seq: FapSequence, kind: str, ident: int | str, start: float, end: float,
              score: np.ndarray | None = None) -> KeyFrame:
    """The key frame of viseme/expression ``ident`` between ``start`` and ``end`` s: the
    nearest frame when ``start == end``, else the frame of largest activity in the range;
    its low-level FAP values except head rotation (zeros omitted)."""
    lookup = viseme_number if kind == "viseme" else expression_number
    number = lookup(ident)
    t = seq.timestamps
    if end < start:
        raise CaptureError(f"{ident}: time range {start}:{end} s ends before it starts")
    if start == end:
        k = int(np.argmin(np.abs(t - start)))
        if abs(t[k] - start) > 1.0 / seq.frame_rate:
            raise CaptureError(f"{ident}: {start} s is outside the capture (0..{t[-1]:.2f} s)")
    else:
        inside = np.flatnonzero((t >= start) & (t <= end))
        if inside.size == 0:
            raise CaptureError(f"{ident}: no frame between {start} s and {end} s")
        score = _activity(seq) if score is None else score
        k = int(inside[np.argmax(score[inside])])
    skip = {1, 2, *HEAD_ROTATION_FAPS}
    faps = {int(f) + 1: int(seq.values[k, f]) for f in np.flatnonzero(seq.mask[k])
            if int(f) + 1 not in skip and seq.values[k, f] != 0}
    return KeyFrame(kind, number, str(ident), start, end, k, faps)


def kind_of(name: str) -> str:
    """``"viseme"`` or ``"expression"`` for a viseme or expression name."""
    for kind, lookup in (("viseme", viseme_number), ("expression", expression_number)):
        try:
            lookup(name)
        except KeyError:
            continue
        return kind
    raise CaptureError(f"{name!r} is neither a viseme nor an expression name")


def extract_key_frames(seq: FapSequence, labels: list[dict]) -> list[KeyFrame]:
    """For every labelled range, the frame of largest FAP activity (sum of |value| over the
    masked low-level FAPs 3..47, head rotation excluded) and its FAP values."""
    out = []
    score = _activity(seq)
    for i, item in enumerate(labels):
        kinds = [k for k in ("viseme", "expression") if k in item]
        if len(kinds) != 1 or "start" not in item or "end" not in item:
            raise CaptureError(f"label {i}: needs start, end and one of viseme/expression")
        try:
            out.append(key_frame(seq, kinds[0], item[kinds[0]], float(item["start"]),
                                 float(item["end"]), score))
        except KeyError as exc:
            raise CaptureError(f"label {i}: {exc.args[0]}") from None
    return out
