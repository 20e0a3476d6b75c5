"""Synthetic ground truth for the capture stack: a neutral 23-marker face (the ``paper23``
marker set) moved by a known rigid head motion about a known pivot with a small
translation, with known speech-like non-rigid motion and Gaussian marker noise.

Head coordinates (mm): +x the face's own left, +y up, +z out of the face, origin between
the eyes on the face surface's depth. The head is placed in the capture volume by a fixed
rotation and offset, so capture axes are not head axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["NEUTRAL", "PIVOT", "REFERENCE", "SyntheticCapture", "generate", "residual_error",
           "speech_motion"]

#: Neutral positions of the 23 markers of ``paper23`` (head coordinates, mm).
NEUTRAL: dict[str, tuple[float, float, float]] = {
    "ref_1": (-50.0, 75.0, 55.0), "ref_2": (50.0, 75.0, 55.0), "ref_3": (0.0, 95.0, 70.0),
    "forehead": (0.0, 55.0, 88.0), "nose_bridge": (0.0, 10.0, 95.0),
    "brow_inner_l": (15.0, 30.0, 92.0), "brow_inner_r": (-15.0, 30.0, 92.0),
    "brow_mid_l": (35.0, 35.0, 85.0), "brow_mid_r": (-35.0, 35.0, 85.0),
    "brow_outer_l": (52.0, 28.0, 70.0), "brow_outer_r": (-52.0, 28.0, 70.0),
    "eyelid_lower_l": (32.0, 5.0, 82.0), "eyelid_lower_r": (-32.0, 5.0, 82.0),
    "nose_tip": (0.0, -25.0, 115.0),
    "cheek_l": (45.0, -30.0, 75.0), "cheek_r": (-45.0, -30.0, 75.0),
    "lip_upper": (0.0, -50.0, 100.0), "lip_lower": (0.0, -68.0, 97.0),
    "lip_corner_l": (25.0, -58.0, 85.0), "lip_corner_r": (-25.0, -58.0, 85.0),
    "lip_upper_l": (12.0, -51.0, 97.0), "lip_upper_r": (-12.0, -51.0, 97.0),
    "chin": (0.0, -100.0, 90.0),
}
#: The true pivot of the generated head motion (head coordinates, mm): the upper neck.
PIVOT = (0.0, -75.0, -30.0)
REFERENCE = ["ref_1", "ref_2", "ref_3"]


@dataclass
class SyntheticCapture:
    """Generated data: ``points`` ``(n, 23, 3)`` observed capture positions, ``nonrigid``
    ``(n, 23, 3)`` the true head-frame positions (neutral + expression), ``rotations``
    ``(n, 3, 3)`` the true capture-space rotation of each frame relative to frame 0 and
    ``pivot`` the true pivot in capture coordinates."""

    points: np.ndarray
    nonrigid: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    pivot: np.ndarray
    labels: list[str]
    rate: float
    reference: list[str]

    def reference_indices(self) -> list[int]:
        return [self.labels.index(r) for r in self.reference]


def _wave(t: np.ndarray, rng: np.random.Generator, freqs: tuple[float, ...]) -> np.ndarray:
    """A sum of sines at ``freqs`` Hz with random phases, scaled to peak 1."""
    x = sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in freqs)
    return x / np.max(np.abs(x))


def speech_motion(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Speech-like non-rigid displacements ``(n, 23, 3)`` (mm, head coordinates): a jaw
    opening at syllable rate (about 4 Hz) under a phrase envelope, lip spreading/rounding,
    occasional brow raises and smiles."""
    phrase = np.clip(_wave(t, rng, (0.11, 0.23)) + 0.3, 0.0, 1.0)
    syll = 0.5 * (1.0 + _wave(t, rng, (3.7, 4.3)))
    s = phrase * syll                                    # jaw opening 0..1
    e = _wave(t, rng, (0.9, 1.7)) * phrase               # spread (+) / round (−)
    b = np.clip(_wave(t, rng, (0.17, 0.41)), 0.0, 1.0)   # brow raise 0..1
    h = np.clip(_wave(t, rng, (0.07, 0.19)), 0.0, 1.0)   # smile 0..1
    z = np.zeros_like(t)
    d = {
        "forehead": (z, 0.3 * b, z),
        "brow_inner_l": (-0.5 * b, 4.0 * b, 0.5 * b), "brow_inner_r": (0.5 * b, 4.0 * b, 0.5 * b),
        "brow_mid_l": (z, 4.5 * b, 0.5 * b), "brow_mid_r": (z, 4.5 * b, 0.5 * b),
        "brow_outer_l": (z, 3.0 * b, z), "brow_outer_r": (z, 3.0 * b, z),
        "eyelid_lower_l": (z, 1.0 * h, 0.3 * h), "eyelid_lower_r": (z, 1.0 * h, 0.3 * h),
        "cheek_l": (0.5 * h, 1.5 * h, 0.8 * h), "cheek_r": (-0.5 * h, 1.5 * h, 0.8 * h),
        "lip_upper": (z, 1.0 * s + 0.5 * h, -1.5 * e),
        "lip_lower": (z, -8.0 * s, -1.0 * s - 1.5 * e),
        "lip_corner_l": (4.0 * e + 2.0 * h, -2.5 * s + 2.0 * h, -1.0 * e),
        "lip_corner_r": (-4.0 * e - 2.0 * h, -2.5 * s + 2.0 * h, -1.0 * e),
        "lip_upper_l": (2.0 * e + h, 0.8 * s + h, -1.0 * e),
        "lip_upper_r": (-2.0 * e - h, 0.8 * s + h, -1.0 * e),
        "chin": (z, -12.0 * s, -3.0 * s),
    }
    out = np.zeros((len(t), len(NEUTRAL), 3))
    for j, label in enumerate(NEUTRAL):
        if label in d:
            out[:, j] = np.stack(d[label], axis=1)
    return out


def generate(duration: float = 10.0, rate: float = 60.0, noise: float = 0.0, *,
             rotation_deg: tuple[float, float, float] = (8.0, 12.0, 4.0),
             translation_mm: float = 2.0, speech: bool = True, seed: int = 0,
             pivot: tuple[float, float, float] = PIVOT,
             neutral_start: float = 0.0,
             displacements: np.ndarray | None = None) -> SyntheticCapture:
    """Generate ``duration`` s at ``rate`` Hz.

    The head rotates about ``pivot`` with pitch/yaw/roll amplitudes ``rotation_deg``
    (smooth sums of sines, 0.1–0.8 Hz), translates by at most ``translation_mm`` (zero
    mean, 0.1–0.3 Hz), moves non-rigidly like speech (``speech``), and every coordinate
    gets Gaussian noise of standard deviation ``noise`` mm. The face stays neutral for the
    first ``neutral_start`` s, then the non-rigid motion fades in over 0.2 s.
    ``displacements`` ``(n, 23, 3)`` (mm, head coordinates) replace the speech motion (e.g.
    key shapes of known FAP values).
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    labels = list(NEUTRAL)
    neutral = np.array([NEUTRAL[k] for k in labels])
    fade = np.clip((t - neutral_start) / 0.2, 0.0, 1.0) if neutral_start > 0 else 1.0
    motion = speech_motion(t, rng) * np.reshape(fade, (-1, 1, 1)) if speech else 0.0
    if displacements is not None:
        motion = np.asarray(displacements, dtype=np.float64)
    nonrigid = neutral[None] + motion
    amp = np.radians(rotation_deg)
    rv = np.stack([amp[0] * _wave(t, rng, (0.13, 0.47)), amp[1] * _wave(t, rng, (0.09, 0.31)),
                   amp[2] * _wave(t, rng, (0.21, 0.77))], axis=1)
    r_head = Rotation.from_rotvec(rv).as_matrix()
    trans = translation_mm * np.stack([_wave(t, rng, (0.1, 0.27)) for _ in range(3)], axis=1)
    trans -= trans.mean(axis=0)
    c = np.asarray(pivot, dtype=np.float64)
    head = np.einsum("nij,nmj->nmi", r_head, nonrigid - c) + c + trans[:, None, :]
    # place the head in the capture volume (Z up, facing −y, about 1 m above the floor)
    g = Rotation.from_euler("xz", [90.0, 180.0], degrees=True).as_matrix() @ \
        Rotation.from_rotvec([0.0, 0.1, 0.05]).as_matrix()
    offset = np.array([30.0, -250.0, 1000.0])
    world = head @ g.T + offset
    if noise > 0:
        world = world + rng.normal(0.0, noise, world.shape)
    # truth relative to frame 0: p_k = rel_k p_0 + t_k for any point fixed on the head
    w_rot = np.einsum("ij,njk,lk->nil", g, r_head, g)
    rel = np.einsum("nij,kj->nik", w_rot, w_rot[0])
    c_moved = (c + trans) @ g.T + offset                 # where the pivot is in frame k
    w_t = c_moved - np.einsum("nij,j->ni", rel, c_moved[0])
    # the pivot where it is in the reference frame 0 (it moves with the translation)
    return SyntheticCapture(world, nonrigid, rel, w_t, c_moved[0], labels, rate,
                            list(REFERENCE))


def residual_error(compensated: np.ndarray, nonrigid: np.ndarray,
                   columns: list[int] | None = None) -> float:
    """Per-axis RMS distance (mm) between compensated and true non-rigid positions after one
    rigid (Kabsch) alignment of the whole sequence (``columns``: markers to score)."""
    a = nonrigid if columns is None else nonrigid[:, columns]
    b = compensated if columns is None else compensated[:, columns]
    good = np.isfinite(b).all(axis=2)
    a, b = a[good], b[good]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(u @ vt))
    rot = u @ np.diag([1.0, 1.0, d]) @ vt
    aligned = (b - cb) @ rot.T + ca
    return float(np.sqrt(np.mean((aligned - a) ** 2)))
