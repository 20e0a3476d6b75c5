"""Deterministic synthetic FAP sequences for codec tests, golden streams and benchmarks.

:func:`talking_head` imitates the paper's stream: the 9 high-level FAPs (viseme with
blend, expression with intensity, four eyelids, three head rotations) at 30 fps — visemes
change every 3–6 frames, expressions every 2–4 s, blinks every 2–5 s, slow head motion
in AU. :func:`full_face`
moves all 66 low-level FAPs smoothly (a worst case for bit rate and speed).
"""

from __future__ import annotations

import numpy as np

from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import NUM_EXPRESSIONS, NUM_FAPS, NUM_VISEMES, QP

__all__ = ["TALK_FAPS", "full_face", "talking_head"]

TALK_FAPS = (1, 2, 19, 20, 21, 22, 48, 49, 50)


def talking_head(n_frames: int = 300, frame_rate: float = 30.0, seed: int = 0) -> FapSequence:
    """A talking head driven by the 9 high-level FAPs (values in FAPU / AU)."""
    rng = np.random.default_rng(seed)
    seq = FapSequence.empty(n_frames, frame_rate, name="synthetic_talk")
    seq.mask[:, np.array(TALK_FAPS) - 1] = True
    # visemes: a new target every 3-6 frames (about 7 per second), blended in over 3 frames
    current, previous, since = 0, 0, 0
    hold = int(rng.integers(3, 7))
    # expression: a new one every 2-4 s, its intensity ramping up over 10 frames
    expression, target, intensity = 0, 0, 0
    next_expression = int(rng.integers(2, 5) * frame_rate)
    for i in range(n_frames):
        if since >= hold:
            previous, current = current, int(rng.integers(0, NUM_VISEMES))
            since, hold = 0, int(rng.integers(3, 7))
        blend = min(63, 21 * (since + 1))
        seq.viseme[i] = (current, previous, blend, 0)
        since += 1
        if i == next_expression:
            expression, target, intensity = int(rng.integers(0, NUM_EXPRESSIONS)), \
                int(rng.integers(20, 64)), 0
            next_expression += int(rng.integers(2, 5) * frame_rate)
        intensity = min(target, intensity + max(1, target // 10))
        seq.expression[i] = (expression, intensity, 0, 0, 0, 0)
    t = np.arange(n_frames) / frame_rate
    lids = np.zeros(n_frames)
    blink = 0.0
    while blink < t[-1] if n_frames else False:
        blink += rng.uniform(2.0, 5.0)
        lids += 900 * np.exp(-(((t - blink) * frame_rate / 1.5) ** 2))
    seq.values[:, 18] = seq.values[:, 19] = np.rint(lids)
    seq.values[:, 20] = seq.values[:, 21] = np.rint(-0.3 * lids)
    phase = rng.uniform(0, 2 * np.pi, 3)
    for k, (amp, freq) in enumerate(((8000, 0.21), (12000, 0.13), (4000, 0.17))):
        seq.values[:, 47 + k] = np.rint(amp * np.sin(2 * np.pi * freq * t + phase[k]))
    return seq


def full_face(n_frames: int = 500, frame_rate: float = 25.0, seed: int = 0,
              amplitude: float = 200.0) -> FapSequence:
    """All 66 low-level FAPs as slow sinusoids of ``amplitude`` quantisation steps (QP)."""
    rng = np.random.default_rng(seed)
    seq = FapSequence.empty(n_frames, frame_rate, name="synthetic_full_face")
    seq.mask[:, 2:] = True
    t = np.arange(n_frames)[:, None] / frame_rate
    freq = 0.2 + 0.8 * rng.random(NUM_FAPS - 2)
    phase = rng.uniform(0, 2 * np.pi, NUM_FAPS - 2)
    wave = np.sin(2 * np.pi * freq * t + phase)
    seq.values[:, 2:] = np.rint(amplitude * QP[None, 2:] * wave)
    return seq
