"""Silence detection for discontinuous speech transmission (the paper's §5.2, "G.723.1 with
silent detection").

An energy detector with an adaptive noise floor and a hangover, one decision per codec frame.
The paper used G.723.1 Annex A's VAD, whose text is not available to us; this detector is
our choice (documented in ``docs/conformance.md``): a frame is *voiced* when its level is more
than :data:`MARGIN_DB` above the noise floor of the signal and above :data:`ABSOLUTE_FLOOR_DB`,
and a voiced run keeps :data:`HANGOVER_MS` more (and starts :data:`ONSET_MS` earlier) so
that word endings and the onset of the next syllable are never cut.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ABSOLUTE_FLOOR_DB", "FLOOR_PERCENTILE", "HANGOVER_MS", "MARGIN_DB", "MIN_SILENCE_MS",
           "ONSET_MS", "detect_voice", "frame_levels", "speech_like_signal"]

#: Level (dBFS, full scale 1.0) below which a frame is silent whatever the noise floor.
ABSOLUTE_FLOOR_DB = -55.0
#: How far above the noise floor (dB) a frame must be to count as speech.
MARGIN_DB = 12.0
#: Percentile of the frame levels taken as the noise floor.
FLOOR_PERCENTILE = 10.0
#: Time kept voiced after the last voiced frame, and before the first one (onset), ms.
HANGOVER_MS = 180
ONSET_MS = 60
#: Silent runs shorter than this (ms) are kept voiced (no gain from DTX).
MIN_SILENCE_MS = 180


def frame_levels(samples: np.ndarray, frame_len: int) -> np.ndarray:
    """RMS level in dBFS of each ``frame_len``-sample frame (the last one zero-padded)."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    n = max(1, -(-len(x) // frame_len))
    padded = np.zeros(n * frame_len)
    padded[:len(x)] = x
    rms = np.sqrt(np.mean(padded.reshape(n, frame_len) ** 2, axis=1))
    return 20.0 * np.log10(np.maximum(rms, 1e-7))


def detect_voice(samples: np.ndarray, sample_rate: int, frame_ms: float) -> np.ndarray:
    """One bool per ``frame_ms`` frame of ``samples`` (float, full scale 1.0): True = speech."""
    frame_len = int(round(sample_rate * frame_ms / 1000.0))
    levels = frame_levels(samples, frame_len)
    floor = float(np.percentile(levels, FLOOR_PERCENTILE))
    threshold = max(floor + MARGIN_DB, ABSOLUTE_FLOOR_DB)
    raw = levels > threshold
    voiced = raw.copy()
    hangover, onset = round(HANGOVER_MS / frame_ms), round(ONSET_MS / frame_ms)
    min_silence = round(MIN_SILENCE_MS / frame_ms)
    # Hangover after and onset before every voiced frame.
    for v in np.flatnonzero(raw):
        voiced[max(0, v - onset):v + hangover + 1] = True
    # Fill silent runs too short to be worth switching to comfort noise.
    k = 0
    n = len(voiced)
    while k < n:
        if voiced[k]:
            k += 1
            continue
        end = k
        while end < n and not voiced[end]:
            end += 1
        if end - k < min_silence and k > 0 and end < n:
            voiced[k:end] = True
        k = end
    return voiced


def speech_like_signal(seconds: float = 3.0, rate: int = 16000,
                       pauses: tuple[tuple[float, float], ...] = ((1.2, 1.9),),
                       syllables_hz: float = 3.0) -> np.ndarray:
    """A synthetic voiced signal for tests and benchmarks: harmonics of a 120 ± 20 Hz pitch
    shaped by formants at 700 and 1220 Hz, a syllable-rate envelope, and digital-silence
    ``pauses`` (start, end) in seconds. Peak 0.25 full scale."""
    t = np.arange(int(seconds * rate)) / rate
    f0 = 120 + 20 * np.sin(2 * np.pi * 0.7 * t)
    phase = 2 * np.pi * np.cumsum(f0) / rate
    voice = np.zeros_like(t)
    for k in range(1, 30):
        weight = np.exp(-((k * 120 - 700) / 300) ** 2) \
            + 0.5 * np.exp(-((k * 120 - 1220) / 300) ** 2)
        voice += weight * np.sin(k * phase)
    env = 0.6 + 0.4 * np.sin(2 * np.pi * syllables_hz * t)
    x = 0.25 * voice * env / np.max(np.abs(voice))
    for start, end in pauses:
        x[(t >= start) & (t < end)] = 0.0
    return x
