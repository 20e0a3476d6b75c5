"""Streaming lip sync: feed 16 kHz audio chunks, get FAP frames with bounded latency.

:class:`StreamingLipSync` runs pocketsphinx's phone decoder incrementally. After each chunk
it reads the partial phone segmentation and treats everything older than
:attr:`~StreamingLipSync.lookahead` seconds before the end of the audio fed so far as
settled; a frame is emitted once its centre plus the cross-fade half-width
(:data:`~mpeg4fa.speech.coarticulation.RAMP`) and one frame for the flicker check lie in the
settled part. Emitted frames never change.

Latency (audio fed − end of the newest emitted frame) is therefore about
``lookahead + RAMP + 1.5 frames`` plus up to one chunk: 120 + 40 + 15–50 ms at the
defaults. Differences from :func:`mpeg4fa.speech.lipsync.lipsync`: the envelope reference is
the loudest 30 ms window so far instead of the clip's 95th percentile, silence filling
uses the peak energy so far, and the cepstral mean is live rather than the utterance's.

A stream cannot know its utterance's cepstral mean in advance, so pocketsphinx's live
cepstral-mean normalisation starts from an initial mean and follows the audio. The model's
own initial mean (``40,3,-1``, the rest 0) is far from any of our voices; the stream starts
instead from :func:`initial_cmn`, the mean of the per-utterance cepstral means of a training
set (``benchmarks/lipsync.py --fit`` writes it to :data:`CMN_FILE`; our choice, measured on
voices and sentences outside that set: streaming accuracy 41.2 → 47.9 % on the formant test
set, docs/benchmarks.md, lipsync-voices).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from functools import cache
from importlib import resources

import numpy as np
from pocketsphinx import Decoder

from mpeg4fa.errors import ParameterError
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, VisemeParams
from mpeg4fa.speech.boundary_model import CONTEXT, MAX_MOVE, AudioFeatures, correct_timing
from mpeg4fa.speech.coarticulation import (
    RAMP,
    EmotionSpan,
    close_bilabials,
    envelope,
    fap1_track,
    fap2_track,
    frame_arrays,
    frame_times,
    lip_faps,
    remove_flicker,
    to_visemes,
)
from mpeg4fa.speech.lipsync import default_recognizer
from mpeg4fa.speech.phonemes import (
    SAMPLE_RATE,
    SILENCE_DBFS,
    PhoneRecognizer,
    PhoneSegment,
    frame_energy_db,
    quiet_to_silence,
    to_pcm16,
)
from mpeg4fa.speech.viseme_map import viseme_table

__all__ = ["CMN_FILE", "HOP", "KEEP", "LOOKAHEAD", "MAX_UTTERANCE", "MIN_REFERENCE",
           "MIN_UTTERANCE", "PAUSE", "StreamingLipSync", "initial_cmn", "mean_utterance_cmn"]

#: Default seconds of audio kept unsettled at the end of the stream.
LOOKAHEAD = 0.12
#: Smallest envelope reference RMS (about −34 dBFS), so the first quiet frames stay quiet.
MIN_REFERENCE = 0.02
#: A new pocketsphinx utterance starts after this much quiet audio once the current one is
#: :data:`MIN_UTTERANCE` long, and in any case after :data:`MAX_UTTERANCE` seconds, so that
#: the work per chunk stays bounded on long streams (our choice).
PAUSE, MIN_UTTERANCE, MAX_UTTERANCE = 0.25, 3.0, 20.0
#: Seconds of finished utterances and of energy kept for the cross-fade and silence checks.
KEEP = 1.0
HOP = 160  # samples per 10 ms energy frame
#: The fitted initial cepstral mean of a stream (``benchmarks/lipsync.py --fit`` writes it).
CMN_FILE = "data/lipsync/streaming.json"


@cache
def initial_cmn() -> str:
    """The cepstral mean a stream starts from (13 values, pocketsphinx's ``set_cmn`` text)."""
    data = json.loads(resources.files("mpeg4fa").joinpath(CMN_FILE).read_text())
    values = [float(x) for x in data["initial_cmn"]]
    if len(values) != 13:
        raise ParameterError(f"{CMN_FILE}: initial_cmn has {len(values)} values, not 13")
    return ",".join(f"{x:.2f}" for x in values)


def mean_utterance_cmn(utterances: Iterable[np.ndarray],
                       recognizer: PhoneRecognizer | None = None) -> np.ndarray:
    """The mean over ``utterances`` (16 kHz mono samples) of each whole utterance's cepstral
    mean (13 values), as the offline decoder's batch normalisation computes it — the fit of
    :func:`initial_cmn`."""
    rec = recognizer or default_recognizer()
    # a decoder of its own: one that has streamed has switched to live normalisation
    template = rec.new_phone_decoder()
    dec = Decoder(template.config)
    rec.release_phone_decoder(template)
    means = []
    for samples in utterances:
        dec.start_utt()
        dec.process_raw(to_pcm16(samples), full_utt=True)
        dec.end_utt()
        means.append([float(x) for x in dec.get_cmn().split(",")])
    if not means:
        raise ParameterError("no utterances to fit the initial cepstral mean on")
    return np.mean(means, axis=0)


class StreamingLipSync:
    """Incremental speech → FAP frames (audio alone; no transcript).

    ``feed(samples)`` takes 16 kHz mono float32 samples and returns the frames that became
    final; ``flush()`` ends the stream and returns the rest. Frame numbers start at 0 and
    frame ``i`` covers [i/fps, (i+1)/fps). Memory and work per chunk stay bounded on long
    streams: only the last seconds of audio and energy are kept, and the decoder starts a
    new utterance at pauses.
    """

    def __init__(self, fps: float = 30.0, *, emotion: Sequence[EmotionSpan] = (),
                 lookahead: float = LOOKAHEAD, language: str = "en",
                 recognizer: PhoneRecognizer | None = None, cmn: str | None = None) -> None:
        """``cmn``: the cepstral mean the stream starts from (13 comma-separated values, as
        pocketsphinx's ``set_cmn`` takes them); default :func:`initial_cmn`."""
        if not fps > 0:
            raise ParameterError(f"frame rate {fps} must be positive")
        self.fps = float(fps)
        self.lookahead = lookahead
        self.emotion = list(emotion)
        self._table = viseme_table(language)
        self._rec = recognizer or default_recognizer()
        self._dec = self._rec.new_phone_decoder()
        self._dec.set_cmn(initial_cmn() if cmn is None else cmn)
        self._dec.start_utt()
        self._utt_start = 0.0
        self._done: list[PhoneSegment] = []
        self._audio = np.zeros(0, dtype=np.float32)  # samples from _audio_start on
        self._audio_start = 0
        self._n_samples = 0
        self._energy = np.zeros(0)  # 10 ms frames from _energy_start on
        self._energy_start = 0
        self._peak_db = -np.inf
        self._reference = MIN_REFERENCE
        self._next_frame = 0
        self._last_fap1: np.ndarray | None = None
        self._open = True
        #: (audio seconds fed, frame end seconds) of every frame emitted before flush().
        self.emissions: list[tuple[float, float]] = []

    @property
    def fed_seconds(self) -> float:
        return self._n_samples / SAMPLE_RATE

    def feed(self, samples: np.ndarray) -> list[FapFrame]:
        """Add 16 kHz mono samples; return the frames that are now final."""
        if not self._open:
            raise RuntimeError("StreamingLipSync.feed after flush")
        x = np.asarray(samples, dtype=np.float32).reshape(-1)
        if not x.size:
            return []
        self._audio = np.concatenate([self._audio, x])
        self._n_samples += x.size
        self._dec.process_raw(to_pcm16(x))
        self._update_energy()
        self._maybe_restart()
        settled = self.fed_seconds - self.lookahead
        last = int(np.floor((settled - RAMP) * self.fps - 0.5)) - 1
        frames = self._emit(last)
        self._trim()
        return frames

    def flush(self) -> list[FapFrame]:
        """End the stream: decode what is left and return every remaining frame."""
        if not self._open:
            return []
        self._dec.end_utt()
        self._open = False
        last = int(np.ceil(self.fed_seconds * self.fps - 1e-9)) - 1
        frames = self._emit(last, final=True)
        self._rec.release_phone_decoder(self._dec)
        return frames

    def _update_energy(self) -> None:
        # recompute the last three 10 ms frames: their 25 ms windows may have grown
        total = self._energy_start + len(self._energy)
        start = max(self._energy_start, total - 3)
        fresh = frame_energy_db(self._audio[start * HOP - self._audio_start:])
        self._energy = np.concatenate([self._energy[:start - self._energy_start], fresh])
        self._peak_db = max(self._peak_db, float(fresh.max(initial=-np.inf)))

    def _trim(self) -> None:
        """Drop audio and energy no longer needed (before the next frame, minus margins)."""
        t = self._next_frame / self.fps
        growing = self._energy_start + len(self._energy) - 3  # first frame still recomputed
        keep_e = max(self._energy_start, min(int((t - KEEP) / 0.01), growing))
        self._energy = self._energy[keep_e - self._energy_start:]
        self._energy_start = keep_e
        # audio for the envelope and for the features of boundaries that still affect new
        # frames (they move by up to MAX_MOVE and read CONTEXT on either side)
        margin = RAMP + MAX_MOVE + CONTEXT
        keep_a = max(self._audio_start, min(int((t - margin) * SAMPLE_RATE), growing * HOP))
        self._audio = self._audio[keep_a - self._audio_start:]
        self._audio_start = keep_a

    def _maybe_restart(self) -> None:
        """End the decoder's utterance at a pause (or when too long) and start a new one."""
        length = self.fed_seconds - self._utt_start
        pause = int(PAUSE / 0.01)
        tail = self._energy[-pause:]
        quiet = len(tail) == pause and bool(np.all(
            tail < max(self._peak_db - 40.0, SILENCE_DBFS)))
        if not (length >= MAX_UTTERANCE or (quiet and length >= MIN_UTTERANCE)):
            return
        self._dec.end_utt()
        self._done += self._phones_of_utterance()
        self._dec.start_utt()
        self._utt_start = self.fed_seconds

    def _phones_of_utterance(self) -> list[PhoneSegment]:
        return self._rec.phone_segments(self._dec, self._energy, self._utt_start,
                                        first_frame=self._energy_start, peak_db=self._peak_db)

    def _emit(self, last: int, final: bool = False) -> list[FapFrame]:
        first = self._next_frame
        if last < first:
            return []
        horizon = first / self.fps - KEEP
        self._done = [p for p in self._done if p.end > horizon]
        # only the phones near the new frames matter (keeps the work per chunk bounded)
        phones = [p for p in self._done + self._phones_of_utterance() if p.end > horizon]
        if self._rec.quiet_floor_db is not None:
            phones = quiet_to_silence(phones, self._energy, self._rec.quiet_floor_db,
                                      time_offset=self._rec.time_offset,
                                      first_frame=self._energy_start, peak_db=self._peak_db)
        segs = correct_timing(to_visemes(phones, self._table),
                              AudioFeatures.of(self._audio, self._audio_start / SAMPLE_RATE),
                              "recognised")
        # one frame after the range for the flicker check (unless the stream is over)
        stop = last + 1 if final else last + 2
        times = frame_times(stop - first, self.fps, first)
        track = fap1_track(segs, times, keep_flicker=True)
        if self._last_fap1 is not None:
            track = remove_flicker(np.vstack([self._last_fap1, track]))[1:]
        else:
            track = remove_flicker(track)
        track = close_bilabials(track, segs, times)[:last + 1 - first]
        times = times[:last + 1 - first]
        local = times - self._audio_start / SAMPLE_RATE
        self._reference = max(self._reference, float(np.max(
            envelope(self._audio, local, SAMPLE_RATE, reference=1.0), initial=0.0)))
        lips = lip_faps(track, envelope(self._audio, local, SAMPLE_RATE,
                                        reference=self._reference))
        expression = fap2_track(self.emotion, times) if self.emotion else None
        values, mask, viseme = frame_arrays(track, lips, expression)
        frames = []
        for k in range(len(track)):
            frames.append(FapFrame(
                values[k], mask[k], VisemeParams(*map(int, viseme[k])),
                ExpressionParams(*map(int, expression[k])) if expression is not None else None,
                first + k))
            if not final:
                self.emissions.append((self.fed_seconds, (first + k + 1) / self.fps))
        self._last_fap1 = track[-1:].copy()
        self._next_frame = last + 1
        return frames

    def latency(self) -> tuple[float, float]:
        """Mean and largest latency (s) of the frames emitted before :meth:`flush`."""
        lat = [fed - end for fed, end in self.emissions]
        return (float(np.mean(lat)), float(np.max(lat))) if lat else (0.0, 0.0)
