"""Offline lip sync: speech (and optionally its transcript) → a :class:`FapSequence`.

speech ─► :class:`~mpeg4fa.speech.phonemes.PhoneRecognizer` (recognise, or align with the
text) ─► phones ─► :mod:`~mpeg4fa.speech.viseme_map` ─► viseme segments ─►
:mod:`~mpeg4fa.speech.boundaries` (bias shift) ─► :mod:`~mpeg4fa.speech.boundary_model`
(learned timing) ─► :mod:`~mpeg4fa.speech.frame_classifier` (audio only; each step only
where the held-out evaluation kept it on) ─►
:mod:`~mpeg4fa.speech.coarticulation` ─► FAP 1 (+ jaw/lip FAPs, FAP 2) per frame.

Frame ``i`` of the result covers [i/fps, (i+1)/fps) and is computed at its centre; the clip
has ``ceil(duration × fps)`` frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from pathlib import Path

import numpy as np

from mpeg4fa.errors import LipsyncError
from mpeg4fa.fap.keyframe_file import KeyFrameFile
from mpeg4fa.fap.keyframes import key_tables
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech.audio import load_audio
from mpeg4fa.speech.boundaries import enabled_steps
from mpeg4fa.speech.boundary_model import AudioFeatures, correct_timing
from mpeg4fa.speech.broad_classes import broad_segments
from mpeg4fa.speech.coarticulation import (
    EmotionSpan,
    VisemeSegment,
    envelope,
    fap1_track,
    fap2_track,
    frame_arrays,
    frame_times,
    lip_faps,
    to_visemes,
)
from mpeg4fa.speech.frame_classifier import classify_frames, frame_classifier
from mpeg4fa.speech.languages import align, check_language
from mpeg4fa.speech.phonemes import SAMPLE_RATE, PhoneRecognizer, PhoneSegment
from mpeg4fa.speech.viseme_map import viseme_table

__all__ = ["MAX_FPS", "as_samples", "check_fps", "default_recognizer", "lipsync", "speech_phones",
           "visemes_to_sequence"]

#: Highest frame rate lip sync produces (our choice: ten times the 100 fps of the finest
#: phone timing; beyond it the frames only repeat and a typo like 30000 would fill memory).
MAX_FPS = 1000.0


def check_fps(fps: float, what: str = "frame rate") -> float:
    """``fps`` if it is a frame rate lip sync can produce (0 < fps ≤ :data:`MAX_FPS`);
    ``what`` names it in the error (e.g. the option ``--fps``)."""
    if not 0 < fps <= MAX_FPS:
        raise LipsyncError(f"{what} {fps:g}: frames per second must lie in (0, {MAX_FPS:g}]")
    return fps


@cache
def default_recognizer() -> PhoneRecognizer:
    """One shared :class:`PhoneRecognizer` with the default settings (built on first use)."""
    return PhoneRecognizer()


def as_samples(audio: str | Path | np.ndarray) -> np.ndarray:
    """16 kHz mono float32 samples from a path (any format PyAV reads) or an array."""
    if isinstance(audio, str | Path):
        return load_audio(audio, SAMPLE_RATE)
    x = np.asarray(audio, dtype=np.float32)
    if x.ndim != 1:
        raise LipsyncError(f"audio samples must be mono (1-D), got shape {x.shape}")
    return x


def speech_phones(audio: str | Path | np.ndarray, text: str | None = None, *,
                  recognizer: PhoneRecognizer | None = None,
                  language: str = "en") -> list[PhoneSegment]:
    """Timed phones of ``audio``: recognised, or forced-aligned when ``text`` is given
    (in ``language``: other languages than ``en`` are read by espeak-ng and aligned as the
    nearest English phones, :mod:`mpeg4fa.speech.languages`)."""
    rec = recognizer or default_recognizer()
    samples = as_samples(audio)
    if not text:
        return rec.recognize(samples)
    if check_language(language) == "en":
        return rec.align(samples, text)
    return align(rec, samples, text, language)


def visemes_to_sequence(segs: Sequence[VisemeSegment], samples: np.ndarray, *,
                        fps: float = 30.0, emotion: Sequence[EmotionSpan] = (),
                        n_frames: int | None = None,
                        keyframes: KeyFrameFile | None = None) -> FapSequence:
    """The FAP sequence of viseme segments, with the jaw following ``samples``' envelope;
    ``keyframes`` replace the built-in viseme key frames of the jaw and lip FAPs."""
    check_fps(fps)
    if n_frames is None:
        n_frames = math.ceil(len(samples) / SAMPLE_RATE * fps - 1e-9)
    times = frame_times(n_frames, fps)
    track = fap1_track(segs, times)
    lips = lip_faps(track, envelope(samples, times, SAMPLE_RATE),
                    key_tables(keyframes)[0] if keyframes is not None else None)
    expression = fap2_track(list(emotion), times) if emotion else None
    values, mask, viseme = frame_arrays(track, lips, expression)
    seq = FapSequence(values, mask, viseme,
                      expression if expression is not None else np.zeros((n_frames, 6)),
                      frame_rate=fps, name="lipsync")
    seq.meta["visemes"] = [(s.viseme, s.start, s.end) for s in segs]
    return seq


def lipsync(audio: str | Path | np.ndarray, text: str | None = None, *, fps: float = 30.0,
            emotion: Sequence[EmotionSpan] | EmotionSpan | None = None, language: str = "en",
            recognizer: PhoneRecognizer | None = None,
            keyframes: KeyFrameFile | None = None) -> FapSequence:
    """Speech → FAP sequence at ``fps``: FAP 1 visemes, jaw/lip FAPs, FAP 2 when ``emotion``.

    ``audio`` is a file path or 16 kHz mono float samples; ``text`` (optional) is the
    transcript used for forced alignment, in ``language`` (ISO 639: en, de, fr, es, zh or
    cmn — Chinese characters and/or pinyin with tone digits); without ``text`` a language
    other than English gets broad mouth classes (:mod:`mpeg4fa.speech.broad_classes`);
    ``emotion`` one span or several; ``keyframes`` replace the built-in viseme key frames
    the jaw and lip FAPs follow.
    """
    check_fps(fps)
    language = check_language(language)
    samples = as_samples(audio)
    phones = speech_phones(samples, text, recognizer=recognizer, language=language)
    kind = "aligned" if text else "recognised"
    # every language's phones arrive as the nearest English model phones (languages.py)
    audio_features = AudioFeatures.of(samples)
    segs = correct_timing(to_visemes(phones, viseme_table("en")), audio_features, kind,
                          language)
    if kind == "recognised" and "classifier" in enabled_steps(kind):
        segs = classify_frames(segs, audio_features, frame_classifier())
    if not text and language != "en":
        # audio alone in another language: the English recogniser's visemes only as their
        # broad mouth class (broad_classes.py)
        segs = broad_segments(segs)
    spans = [emotion] if isinstance(emotion, EmotionSpan) else list(emotion or ())
    seq = visemes_to_sequence(segs, samples, fps=fps, emotion=spans, keyframes=keyframes)
    seq.meta["phones"] = [(p.phone, p.start, p.end) for p in phones]
    return seq
