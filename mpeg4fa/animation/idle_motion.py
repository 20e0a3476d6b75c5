"""Idle motion for a talking head: eye blinks (FAPs 19–22) and a slow head sway
(FAPs 48–50), so that a talk carries the paper's nine high-level FAPs (Section 5.1: viseme,
expression, four eyelids, three head rotations).

Deterministic: the same sequence length, frame rate and seed give the same motion. The
blink rhythm and head-sway amplitudes are our choice (typical adult blink: 150–300 ms every
2–6 s; head sway of a few degrees), not taken from the standard.
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.fap.sequence import FapSequence

__all__ = ["BLINK_INTERVAL", "BLINK_SECONDS", "CLOSED_LOWER", "CLOSED_UPPER", "EYELID_FAPS",
           "HEAD_FAPS", "SWAY_AU", "SWAY_PERIODS", "add_idle_motion", "blink_track"]

#: Eyelid FAPs: close_t_l/r_eyelid, close_b_l/r_eyelid; head_pitch, head_yaw, head_roll.
EYELID_FAPS = (19, 20, 21, 22)
HEAD_FAPS = (48, 49, 50)
#: A fully closed upper lid moves by one iris diameter (1024 IRISD); the lower lid a little.
CLOSED_UPPER, CLOSED_LOWER = 1024, 200
BLINK_SECONDS = 0.2
BLINK_INTERVAL = (2.0, 5.0)
#: Head sway amplitudes in AU (1e-5 rad): about 2°, 3° and 1°.
SWAY_AU = (3500, 5000, 1700)
SWAY_PERIODS = (4.3, 6.1, 7.7)


def blink_track(n: int, fps: float, seed: int = 0) -> np.ndarray:
    """``(n,)`` closure 0..1 per frame: raised-cosine blinks at random intervals."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    closure = np.zeros(n)
    start = rng.uniform(0.5, BLINK_INTERVAL[0])
    while start < t[-1] if n else False:
        phase = (t - start) / BLINK_SECONDS
        inside = (phase >= 0) & (phase <= 1)
        closure[inside] = np.maximum(closure[inside], np.sin(np.pi * phase[inside]) ** 2)
        start += BLINK_SECONDS + rng.uniform(*BLINK_INTERVAL)
    return closure


def add_idle_motion(seq: FapSequence, seed: int = 0) -> FapSequence:
    """A copy of ``seq`` with blinks and head sway added and masked in every frame (values
    already masked for those FAPs are kept and the idle motion added to them)."""
    out = seq.copy()
    if out.is_decimal:
        out.values = out.values.astype(np.float64)
    n, fps = len(out), out.frame_rate
    t = np.arange(n) / fps
    closure = blink_track(n, fps, seed)
    rng = np.random.default_rng(seed + 1)
    phases = rng.uniform(0, 2 * np.pi, size=3)
    add = {19: CLOSED_UPPER * closure, 20: CLOSED_UPPER * closure,
           21: CLOSED_LOWER * closure, 22: CLOSED_LOWER * closure}
    for fap, amp, period, phase in zip(HEAD_FAPS, SWAY_AU, SWAY_PERIODS, phases, strict=True):
        add[fap] = amp * np.sin(2 * np.pi * t / period + phase)
    for fap, track in add.items():
        k = fap - 1
        base = np.where(out.mask[:, k], out.values[:, k], 0)
        out.values[:, k] = np.round(base + track).astype(out.values.dtype)
        out.mask[:, k] = True
    return out
