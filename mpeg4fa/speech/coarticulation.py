"""Viseme segments → a smooth FAP 1 track, jaw and lip FAPs, and FAP 2 emotion.

Coarticulation model (our choice; the standard only defines the FAP 1 fields, §3.8, §9):

* the segments tile the time axis (gaps are silence, viseme 0);
* around every boundary ``b`` between visemes A and B the mouth cross-fades from A to B
  over ``2r`` seconds centred on ``b - a``: ``a`` (:data:`ANTICIPATION`) moves the mouth
  ahead of the sound, as lips lead the acoustics; ``r`` (:data:`RAMP`) is capped at half of
  each neighbour's duration so short phones still reach their target; the weight of B is a
  smoothstep, so the blend has no corners;
* ``viseme_select1`` is always the dominant viseme, ``viseme_select2`` the one it blends with
  and ``viseme_blend`` = 63 × weight of select1 (≥ 32 in every frame);
* no viseme is dominant for a single frame only: a one-frame run takes its neighbour's FAP 1;
* except that every bilabial (viseme 1: p, b, m) closes the lips fully in every frame whose
  centre lies in its segment, and in the frame nearest its middle when none does
  (:func:`close_bilabials`): the eye catches a /p b m/ whose lips never meet, and at
  25–30 fps a 40 ms closure otherwise blends away or is a one-frame run that the flicker
  rule removes;
* jaw (FAP 3) and the lip FAPs (:data:`LIP_FAPS`) blend the animation's viseme key frames
  (:data:`mpeg4fa.fap.keyframes.VISEME_KEYFRAMES`, FAPU) with the FAP 1 weights, as
  §9.3 blends visemes; the jaw is then scaled by the audio envelope (louder → wider, between
  :data:`JAW_QUIET` and :data:`JAW_LOUD` of the key value).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from mpeg4fa.errors import EmotionError
from mpeg4fa.fap.keyframes import VISEME_KEYFRAMES
from mpeg4fa.fap.tables import (
    EXPRESSIONS,
    MAX_BLEND,
    MAX_INTENSITY,
    NUM_FAPS,
    expression_number,
)
from mpeg4fa.speech.phonemes import PhoneSegment
from mpeg4fa.speech.viseme_map import VisemeTable, viseme_table

__all__ = ["ANTICIPATION", "BILABIAL", "EMOTION_NAMES", "EMOTION_RAMP", "JAW_LOUD", "JAW_QUIET",
           "LIP_FAPS", "RAMP", "EmotionSpan", "VisemeSegment", "close_bilabials", "envelope",
           "fap1_track", "fap2_track", "frame_arrays", "frame_times", "lip_faps", "remove_flicker",
           "to_visemes"]

#: Seconds the mouth's switch to the next viseme leads the acoustic boundary. 0: the
#: cross-fade already starts :data:`RAMP` before the boundary, and moving the switch itself
#: ±10 ms cost 2 % frame accuracy on the espeak-ng set (benchmarks/lipsync.py).
ANTICIPATION = 0.0
#: Half-width (s) of the cross-fade between two visemes.
RAMP = 0.04
JAW_QUIET, JAW_LOUD = 0.6, 1.15
#: Seconds over which an emotion of a time range fades in and out.
EMOTION_RAMP = 0.25

#: Low-level FAPs driven by the viseme track: the jaw and lip FAPs the animation key frames
#: use (the tongue, FAPs 43-47, is left to FAP 1: our choice, it is seen only inside the mouth).
LIP_FAPS: tuple[int, ...] = tuple(int(k) + 1 for k in np.flatnonzero(
    np.any(VISEME_KEYFRAMES != 0, axis=0)) if not 42 <= k <= 46)
_KEYS = VISEME_KEYFRAMES[:, [f - 1 for f in LIP_FAPS]]
_JAW = LIP_FAPS.index(3)


@dataclass(frozen=True)
class VisemeSegment:
    """One viseme (0..14) from ``start`` to ``end`` seconds."""

    viseme: int
    start: float
    end: float


#: The expression names :meth:`EmotionSpan.parse` takes (§9.2; ``neutral`` is 0).
EMOTION_NAMES = tuple(e.name for e in EXPRESSIONS if e.number)


@dataclass(frozen=True)
class EmotionSpan:
    """An expression (§9.2 number) at ``intensity`` 0..63 from ``start`` to ``end`` seconds;
    ``None`` bounds mean the start/end of the clip (then no fade)."""

    expression: int
    intensity: int
    start: float | None = None
    end: float | None = None

    @classmethod
    def parse(cls, spec: str) -> EmotionSpan:
        """``NAME[:INTENSITY][@START-END]``, e.g. ``joy:30`` or ``anger:50@1.2-3.0``
        (seconds); :class:`EmotionError` names what is wrong."""
        body, _, span = spec.partition("@")
        name, _, level = body.partition(":")

        def fail(why: str) -> EmotionError:
            return EmotionError(f"bad emotion {spec!r}: {why}")

        try:
            expression = expression_number(name.strip())
        except KeyError as exc:
            raise fail(f"{exc.args[0]} (known: {', '.join(EMOTION_NAMES)})") from None
        try:
            intensity = int(level) if level else MAX_INTENSITY
        except ValueError:
            raise fail(f"intensity {level!r} is not a whole number 0..{MAX_INTENSITY}") from None
        if not 0 <= intensity <= MAX_INTENSITY:
            raise fail(f"intensity {intensity} outside 0..{MAX_INTENSITY}")
        start = end = None
        if span:
            a, _, b = span.partition("-")
            try:
                start = float(a) if a else None
                end = float(b) if b else None
            except ValueError:
                raise fail(f"time range {span!r} is not START-END (seconds)") from None
            if any(t is not None and not 0 <= t < float("inf") for t in (start, end)):
                raise fail(f"time range {span!r}: times must be finite seconds >= 0")
        if start is not None and end is not None and end <= start:
            raise fail(f"time range {span!r} ends before it starts")
        return cls(expression, intensity, start, end)


def to_visemes(phones: Iterable[PhoneSegment],
               table: VisemeTable | None = None) -> list[VisemeSegment]:
    """Map phones to visemes and join neighbours with the same viseme; a phone that only
    colours the vowel before it (:meth:`VisemeTable.colours`) takes that vowel's viseme."""
    table = table or viseme_table("en")
    phones = list(phones)
    out: list[VisemeSegment] = []
    for k, p in enumerate(phones):
        v = table.viseme(p.phone)
        if k > 0 and table.colours(phones[k - 1].phone, p.phone,
                                   phones[k + 1].phone if k + 1 < len(phones) else None):
            v = table.viseme(phones[k - 1].phone)
        if out and out[-1].viseme == v and p.start - out[-1].end < 1e-6:
            out[-1] = VisemeSegment(v, out[-1].start, max(out[-1].end, p.end))
        elif p.end > p.start:
            out.append(VisemeSegment(v, p.start, p.end))
    return out


def _tile(segs: Sequence[VisemeSegment]) -> tuple[np.ndarray, np.ndarray]:
    """Visemes and their start times covering the whole axis (silence in the gaps)."""
    visemes, starts = [0], [-np.inf]
    prev_end = -np.inf
    for s in segs:
        if s.start > prev_end + 1e-6 and visemes[-1] != 0:
            visemes.append(0)
            starts.append(prev_end)
        if s.viseme != visemes[-1]:
            visemes.append(s.viseme)
            starts.append(max(s.start, prev_end))
        prev_end = max(prev_end, s.end)
    if visemes[-1] != 0:
        visemes.append(0)
        starts.append(prev_end)
    return np.asarray(visemes, dtype=np.int32), np.asarray(starts, dtype=np.float64)


def fap1_track(segs: Sequence[VisemeSegment], times: np.ndarray, *,
               anticipation: float = ANTICIPATION, ramp: float = RAMP,
               keep_flicker: bool = False) -> np.ndarray:
    """``(n, 3)`` int32 viseme_select1, viseme_select2, viseme_blend at ``times`` (s);
    ``keep_flicker=True`` skips :func:`remove_flicker` (a stream applies it itself)."""
    times = np.asarray(times, dtype=np.float64)
    visemes, starts = _tile(segs)
    k = np.searchsorted(starts, times, side="right") - 1
    sel1 = visemes[k].copy()
    sel2 = sel1.copy()
    weight1 = np.ones(len(times))
    ends = np.append(starts[1:], np.inf)
    durations = ends - starts
    for j in range(1, len(visemes)):
        b = starts[j]
        a = min(anticipation, 0.5 * durations[j - 1])
        r = min(ramp, 0.5 * durations[j - 1], 0.5 * durations[j])
        if r <= 0:
            continue
        centre = b - a
        lo, hi = np.searchsorted(times, [centre - r, centre + r])
        if lo >= hi:
            continue
        x = np.clip((times[lo:hi] - (centre - r)) / (2 * r), 0.0, 1.0)
        w_next = x * x * (3 - 2 * x)
        nxt = w_next >= 0.5
        sel1[lo:hi] = np.where(nxt, visemes[j], visemes[j - 1])
        sel2[lo:hi] = np.where(nxt, visemes[j - 1], visemes[j])
        weight1[lo:hi] = np.where(nxt, w_next, 1 - w_next)
    blend = np.rint(weight1 * MAX_BLEND).astype(np.int32)
    track = np.stack([sel1, sel2, blend], axis=1).astype(np.int32)
    return close_bilabials(track if keep_flicker else remove_flicker(track), segs, times)


#: The viseme whose segments must close the lips (§9.1: viseme 1 is p, b, m).
BILABIAL = 1


def close_bilabials(track: np.ndarray, segs: Sequence[VisemeSegment],
                    times: np.ndarray) -> np.ndarray:
    """``track`` with every frame whose centre lies in a bilabial segment set to viseme 1
    alone (blend 63, lips closed); a segment no frame centre falls in closes the frame
    nearest its middle, if that frame's centre is within half a frame period of it (frames
    at ``times``, s).

    All of the segment, not only its middle frame: the lips stay shut through a /p b m/,
    and an alignment a frame early or late still closes them during the true closure
    (held-out voices: 12 of 14 misses were a 30–40 ms /p/ whose middle frame fell just
    outside it; docs/benchmarks.md, lipsync-voices).
    """
    times = np.asarray(times, dtype=np.float64)
    if not len(times):
        return track
    half = 0.5 * (times[1] - times[0]) if len(times) > 1 else 0.0
    out = track.copy()
    closed = (BILABIAL, BILABIAL, MAX_BLEND)
    for s in segs:
        if s.viseme != BILABIAL:
            continue
        lo, hi = np.searchsorted(times, [s.start, s.end])
        if hi > lo:
            out[lo:hi] = closed
            continue
        i = int(np.argmin(np.abs(times - 0.5 * (s.start + s.end))))
        if s.start - half - 1e-9 <= times[i] <= s.end + half + 1e-9:
            out[i] = closed
    return out


def remove_flicker(track: np.ndarray) -> np.ndarray:
    """Give every one-frame run of a dominant viseme the FAP 1 of the frame before it."""
    out = track.copy()
    dom = out[:, 0]
    for i in range(1, len(out) - 1):
        if dom[i] != dom[i - 1] and dom[i] != dom[i + 1]:
            out[i] = out[i - 1]
    return out


def lip_faps(track: np.ndarray, envelope: np.ndarray,
             visemes: np.ndarray | None = None) -> np.ndarray:
    """``(n, len(LIP_FAPS))`` FAPU values from a FAP 1 track and an envelope in [0, 1];
    ``visemes`` a (15, 68) key-frame table instead of the built-in one (its
    :data:`LIP_FAPS` columns are used)."""
    keys = _KEYS if visemes is None else visemes[:, [f - 1 for f in LIP_FAPS]]
    w1 = track[:, 2:3] / MAX_BLEND
    values = w1 * keys[track[:, 0]] + (1 - w1) * keys[track[:, 1]]
    env = np.clip(np.asarray(envelope, dtype=np.float64), 0.0, 1.0)
    values[:, _JAW] *= JAW_QUIET + (JAW_LOUD - JAW_QUIET) * env
    return np.rint(values).astype(np.int32)


def envelope(samples: np.ndarray, times: np.ndarray, sample_rate: int, *,
             window: float = 0.03, reference: float | None = None) -> np.ndarray:
    """Loudness in [0, 1] at ``times``: RMS over ``window`` s, over ``reference`` RMS.

    ``reference`` defaults to the 95th percentile of the clip's windows (a streaming caller
    passes a running value so that earlier frames do not change).
    """
    x = np.asarray(samples)
    half = max(1, int(window * sample_rate / 2))
    centre = np.rint(np.asarray(times) * sample_rate).astype(np.int64)
    lo = np.clip(centre - half, 0, len(x))
    hi = np.clip(centre + half, 0, len(x))
    base = int(lo.min()) if lo.size else 0
    part = x[base:int(hi.max()) if hi.size else 0].astype(np.float64)
    csum = np.concatenate([[0.0], np.cumsum(part * part)])
    rms = np.sqrt((csum[hi - base] - csum[lo - base]) / np.maximum(hi - lo, 1))
    if reference is None:
        reference = float(np.percentile(rms, 95)) if rms.size else 0.0
    return np.clip(rms / reference, 0.0, 1.0) if reference > 0 else np.zeros_like(rms)


def fap2_track(spans: Sequence[EmotionSpan], times: np.ndarray) -> np.ndarray:
    """``(n, 6)`` FAP 2 fields at ``times``: the two strongest active emotions."""
    times = np.asarray(times, dtype=np.float64)
    levels = np.zeros((len(spans), len(times)))
    for i, s in enumerate(spans):
        gain = np.ones(len(times))
        if s.start is not None:
            gain = np.minimum(gain, np.clip((times - s.start) / EMOTION_RAMP, 0, 1))
        if s.end is not None:
            gain = np.minimum(gain, np.clip((s.end - times) / EMOTION_RAMP, 0, 1))
        levels[i] = s.intensity * gain
    out = np.zeros((len(times), 6), dtype=np.int32)
    if not spans:
        return out
    order = np.argsort(-levels, axis=0, kind="stable")
    exprs = np.array([s.expression for s in spans])
    cols = np.arange(len(times))
    out[:, 0] = exprs[order[0]]
    out[:, 1] = np.rint(levels[order[0], cols])
    if len(spans) > 1:
        out[:, 2] = exprs[order[1]]
        out[:, 3] = np.rint(levels[order[1], cols])
    return out


def frame_times(n: int, fps: float, first: int = 0) -> np.ndarray:
    """Centres (s) of frames ``first .. first + n - 1``; frame i covers [i/fps, (i+1)/fps)."""
    return (np.arange(first, first + n) + 0.5) / fps


def frame_arrays(track: np.ndarray, lips: np.ndarray,
                 expression: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``values``, ``mask`` and ``viseme`` arrays of a FapSequence from the tracks."""
    n = len(track)
    values = np.zeros((n, NUM_FAPS), dtype=np.int32)
    mask = np.zeros((n, NUM_FAPS), dtype=bool)
    cols = [f - 1 for f in LIP_FAPS]
    values[:, cols] = lips
    mask[:, cols] = True
    mask[:, 0] = True
    mask[:, 1] = expression is not None
    viseme = np.zeros((n, 4), dtype=np.int32)
    viseme[:, :3] = track
    return values, mask, viseme
