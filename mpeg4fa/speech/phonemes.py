"""Speech → timed phones with pocketsphinx and its bundled en-us models.

Two ways in:

* :meth:`PhoneRecognizer.recognize` — audio alone: 1-best phone decoding with the bundled
  phone language model (``en-us-phone.lm.bin``), context-independent phones.
* :meth:`PhoneRecognizer.align` — audio plus transcript: forced alignment of the words'
  dictionary pronunciations (``cmudict-en-us.dict``), tried with pocketsphinx's own beams
  first and with wide beams (and no bestpath pass) when that fails; words missing from the
  dictionary get a letter-to-sound spelling (:func:`spell_out`).

Our choices (measured by ``benchmarks/lipsync.py``, documented in ``docs/conformance.md``):

* the model's ``feat.params`` asks for spectral-subtraction noise removal; we switch it off
  (the config key alone does not override the model file, so we pass our own copy of the
  feature parameters) — with it, clean and synthetic speech lose whole words to silence;
* phone-LM weight 0.25 (pocketsphinx: 6.5) and beams 1e-20 for recognition: the phone LM
  learnt from read text outweighs the acoustics of unusual voices (benchmark rows A1–A2);
* silence is decided by the audio's energy alone: every silence the phone decoder puts
  between two phones is given to them (``speech_floor_db=-inf``), and quiet stretches are
  made silence afterwards (:func:`quiet_to_silence`), as after forced alignment — the en-us
  silence model wins inside stop closures and unusual voices (speech/silence 88 → 97 %);
* forced alignment without optional silences between words, then quiet stretches made
  silence (:func:`quiet_to_silence`);
* a constant time offset (:data:`TIME_OFFSET`) turns frame numbers into seconds: frame ``i``
  is the 25.6 ms window starting at ``i`` × 10 ms, whose centre is 12.8 ms after its start.
"""

from __future__ import annotations

import re
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pocketsphinx import Config, Decoder, get_model_path

from mpeg4fa.errors import PhoneRecognitionError

__all__ = ["FRAME_S", "MAX_FREE_DECODERS", "MIN_SAMPLES", "SAMPLE_RATE", "SILENCE_DBFS",
           "TIME_OFFSET", "PhoneRecognizer", "PhoneSegment", "fill_inner_silence",
           "frame_energy_db", "model_dir", "quiet_to_silence", "spell_out", "to_pcm16", "words_of"]

SAMPLE_RATE = 16000
FRAME_S = 0.01
#: Shortest input decoded (one 25.6 ms analysis window); shorter audio has no phones.
MIN_SAMPLES = 410
#: Frames quieter than this (dB re full scale) are silence whatever the peak (our choice).
SILENCE_DBFS = -70.0
#: Seconds added to ``frame × 10 ms`` to place phone boundaries (see module docstring):
#: half the 25.6 ms window minus half a 10 ms frame.
TIME_OFFSET = 0.0078

#: Stream decoders kept for reuse (:meth:`PhoneRecognizer.release_phone_decoder`).
MAX_FREE_DECODERS = 4

_WIDE_BEAMS = {"beam": 1e-100, "pbeam": 1e-100, "wbeam": 1e-80, "lpbeam": 1e-80,
               "lponlybeam": 1e-80, "bestpath": False}


@dataclass(frozen=True)
class PhoneSegment:
    """One phone (ARPAbet, or ``SIL``) from ``start`` to ``end`` seconds."""

    phone: str
    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def model_dir() -> Path:
    """The bundled en-us model directory (acoustic model ``en-us/``, dictionary, LMs)."""
    return Path(get_model_path()) / "en-us"


def to_pcm16(samples: np.ndarray) -> bytes:
    """Float samples in [-1, 1] as little-endian 16-bit PCM bytes."""
    x = np.clip(np.asarray(samples, dtype=np.float32), -1.0, 1.0)
    return (x * 32767.0).astype("<i2").tobytes()


def words_of(text: str) -> list[str]:
    """Lower-case words of a transcript (letters, digits spelled by the caller, apostrophes)."""
    return re.findall(r"[a-z]+(?:'[a-z]+)*", text.lower())


_LETTER_RULES = (
    ("tch", "CH"), ("sch", "S K"), ("ch", "CH"), ("sh", "SH"), ("th", "TH"), ("ph", "F"),
    ("wh", "W"), ("ng", "NG"), ("ck", "K"), ("qu", "K W"), ("ee", "IY"), ("ea", "IY"),
    ("oo", "UW"), ("ou", "AW"), ("ow", "OW"), ("ai", "EY"), ("ay", "EY"), ("oa", "OW"),
    ("oi", "OY"), ("oy", "OY"), ("au", "AO"), ("aw", "AO"), ("ie", "IY"), ("ei", "EY"),
    ("a", "AE"), ("b", "B"), ("c", "K"), ("d", "D"), ("e", "EH"), ("f", "F"), ("g", "G"),
    ("h", "HH"), ("i", "IH"), ("j", "JH"), ("k", "K"), ("l", "L"), ("m", "M"), ("n", "N"),
    ("o", "AA"), ("p", "P"), ("q", "K"), ("r", "R"), ("s", "S"), ("t", "T"), ("u", "AH"),
    ("v", "V"), ("w", "W"), ("x", "K S"), ("y", "Y"), ("z", "Z"),
)


def spell_out(word: str) -> str:
    """A rough ARPAbet pronunciation from spelling, for words missing from the dictionary.

    Our own letter-to-sound rules (greedy, longest letter group first, doubled letters and a
    final silent ``e`` dropped); good enough to keep the alignment's timing, not a G2P.
    """
    w = re.sub(r"(.)\1", r"\1", re.sub(r"[^a-z]", "", word.lower()))
    if len(w) > 2 and w.endswith("e"):
        w = w[:-1]
    phones: list[str] = []
    i = 0
    while i < len(w):
        for letters, arpa in _LETTER_RULES:
            if w.startswith(letters, i):
                phones.append(arpa)
                i += len(letters)
                break
        else:
            i += 1
    return " ".join(phones) or "AH"


class PhoneRecognizer:
    """pocketsphinx decoders for phone recognition and forced alignment (16 kHz mono)."""

    def __init__(self, *, noise_removal: bool = False, phone_lw: float = 0.25,
                 phone_beam: float = 1e-20, time_offset: float = TIME_OFFSET,
                 speech_floor_db: float | None = float("-inf"), align_retry: bool = True,
                 quiet_floor_db: float | None = -40.0, align_fillers: bool = False) -> None:
        """Settings (defaults are ours, see the module docstring): ``noise_removal`` keeps the
        model's spectral subtraction; ``phone_lw``/``phone_beam`` are the phone decoder's LM
        weight and beams; ``speech_floor_db`` gives the neighbours only the inner silences
        whose frames are all within that many dB of the peak (``None``: none);
        ``align_retry=False`` gives up after the default-beam alignment;
        ``quiet_floor_db=None`` keeps phones over quiet stretches; ``align_fillers=True``
        lets the alignment insert optional silences between words (pocketsphinx's default)."""
        self.quiet_floor_db = quiet_floor_db
        # no optional silence between words by default: the closures of stops and the gaps
        # of synthetic speech became silence otherwise (72.4 → 78.1 % frame accuracy)
        self._align_settings = {"fsgusefiller": align_fillers}
        self.time_offset = time_offset
        self.speech_floor_db = speech_floor_db
        self.align_retry = align_retry
        self._tmp = tempfile.TemporaryDirectory(prefix="mpeg4fa-ps-")
        self._featparams = self._feature_params(noise_removal)
        try:
            self._phone = Decoder(self._config(
                {"allphone": str(model_dir() / "en-us-phone.lm.bin")}, lw=phone_lw,
                beam=phone_beam, pbeam=phone_beam))
        except (RuntimeError, ValueError) as exc:
            raise PhoneRecognitionError(f"cannot set up pocketsphinx: {exc}") from None
        self._aligners: list[Decoder] = []
        self._free: list[Decoder] = []
        self._lock = threading.Lock()
        self._initial_cmn = self._phone.get_cmn()  # before any utterance

    def _alignment_decoders(self) -> list[Decoder]:
        """pocketsphinx's default beams, then wide beams; built on first use (the
        dictionary takes seconds to load)."""
        if not self._aligners:
            try:
                self._aligners = [Decoder(self._config(None, **self._align_settings))]
                if self.align_retry:
                    self._aligners.append(Decoder(self._config(
                        None, **_WIDE_BEAMS, **self._align_settings)))
            except (RuntimeError, ValueError) as exc:
                raise PhoneRecognitionError(f"cannot set up pocketsphinx: {exc}") from None
        return self._aligners

    def _feature_params(self, noise_removal: bool) -> str:
        text = (model_dir() / "en-us" / "feat.params").read_text()
        flag = "yes" if noise_removal else "no"
        text = re.sub(r"-remove_noise\s+\S+", f"-remove_noise {flag}", text)
        path = Path(self._tmp.name) / "feat.params"
        path.write_text(text)
        return str(path)

    def _config(self, search: dict[str, str] | None = None, **settings: object) -> Config:
        # the search type must be given when the Config is built, not set afterwards
        config = Config(loglevel="FATAL", **(search or {}))
        config["featparams"] = self._featparams
        for key, value in settings.items():
            config[key] = value
        return config

    # -- frames ↔ seconds -------------------------------------------------------------
    def _segment(self, phone: str, first: int, last: int, offset: float = 0.0
                 ) -> PhoneSegment:
        start = max(offset, offset + first * FRAME_S + self.time_offset)
        return PhoneSegment(phone, start, offset + (last + 1) * FRAME_S + self.time_offset)

    # -- recognition ------------------------------------------------------------------
    def new_phone_decoder(self) -> Decoder:
        """A phone-recognition decoder with this recognizer's settings, for a stream: one
        given back by :meth:`release_phone_decoder` if there is one (building a decoder
        loads the model, about 0.1 s of CPU)."""
        with self._lock:
            if self._free:
                dec = self._free.pop()
                # the live cepstral mean carries over between utterances: a new stream
                # (another speaker, perhaps) starts from the model's initial mean again
                dec.set_cmn(self._initial_cmn)
                return dec
        return Decoder(self._phone.config)

    def release_phone_decoder(self, dec: Decoder) -> None:
        """Give back a stream's decoder whose utterance has ended, for the next stream."""
        with self._lock:
            if len(self._free) < MAX_FREE_DECODERS:
                self._free.append(dec)

    def phone_segments(self, dec: Decoder, energy_db: np.ndarray | None = None,
                       offset: float = 0.0, *, first_frame: int = 0,
                       peak_db: float | None = None) -> list[PhoneSegment]:
        """The (partial or final) phone segments of a phone decoder whose utterance started
        ``offset`` seconds into the audio, silence filled in where ``energy_db`` (per 10 ms
        frame, see :func:`frame_energy_db` and :func:`fill_inner_silence`) is loud."""
        segs = [self._segment(s.word, s.start_frame, s.end_frame, offset)
                for s in dec.seg() or ()]  # None before the first frame
        if self.speech_floor_db is not None and energy_db is not None:
            segs = fill_inner_silence(segs, energy_db, self.speech_floor_db,
                                      first_frame=first_frame, peak_db=peak_db)
        return segs

    def recognize(self, samples: np.ndarray) -> list[PhoneSegment]:
        """Phones of 16 kHz mono ``samples`` from the audio alone (none for < 25 ms), quiet
        stretches made silence."""
        if len(samples) < MIN_SAMPLES:
            return []
        dec = self._phone
        dec.start_utt()
        dec.process_raw(to_pcm16(samples), full_utt=True)
        dec.end_utt()
        energy = frame_energy_db(samples)
        segs = self.phone_segments(dec, energy)
        if self.quiet_floor_db is None:
            return segs
        return quiet_to_silence(segs, energy, self.quiet_floor_db, time_offset=self.time_offset)

    def align(self, samples: np.ndarray, text: str, *,
              pronunciations: list[str] | None = None) -> list[PhoneSegment]:
        """Phones of ``samples`` forced-aligned to the words of ``text``, quiet stretches
        made silence (:func:`quiet_to_silence`); ``pronunciations`` (ARPAbet, one string per
        word, e.g. from :mod:`mpeg4fa.speech.languages`) replace the dictionary's words.

        Falls back to :meth:`recognize` when the transcript has no words or the alignment
        fails even with wide beams (recorded nowhere else: check for a non-empty result).
        """
        if pronunciations is not None:
            # one pseudo-word per pronunciation, named by it (same name → same phones)
            words = ["_" + p.replace(" ", "_").lower() for p in pronunciations if p]
            prons = dict(zip(words, (p for p in pronunciations if p), strict=True))
        else:
            words = words_of(text)
            prons = {}
        if not words or len(samples) < MIN_SAMPLES:
            return self.recognize(samples)
        pcm = to_pcm16(samples)
        partial: list[PhoneSegment] = []
        for dec in self._alignment_decoders():
            segs, complete = self._align_with(dec, pcm, words, prons)
            if segs and complete:
                break
            # pocketsphinx's default beams can end the alignment early, at ``</s>``, with
            # the last words missing (their bilabials never close): the next, wider
            # decoder is tried; an incomplete alignment is kept only when none completes
            partial = partial or segs
        else:
            segs = partial
        if not segs:
            return self.recognize(samples)
        if self.quiet_floor_db is None:
            return segs
        return quiet_to_silence(segs, frame_energy_db(samples), self.quiet_floor_db,
                                time_offset=self.time_offset)

    def _align_with(self, dec: Decoder, pcm: bytes, words: list[str],
                    prons: dict[str, str]) -> tuple[list[PhoneSegment], bool]:
        """The phones of one alignment attempt and whether it covers every word."""
        for w in set(words):
            if dec.lookup_word(w) is None:
                dec.add_word(w, prons.get(w) or spell_out(w), True)
        try:
            dec.set_align_text(" ".join(words))
            dec.start_utt()
            dec.process_raw(pcm, full_utt=True)
            dec.end_utt()
            if dec.hyp() is None:
                return [], False
            dec.set_alignment()
            dec.start_utt()
            dec.process_raw(pcm, full_utt=True)
            dec.end_utt()
            alignment = dec.get_alignment()
        except RuntimeError:
            return [], False
        if alignment is None:
            return [], False
        # fillers (<s>, </s>, <sil>, [NOISE]) aside; "the(2)" is the word "the"
        aligned = [re.sub(r"\(\d+\)$", "", w.name) for w in alignment
                   if not w.name.startswith(("<", "["))]
        return ([self._segment(p.name, p.start, p.start + p.duration - 1)
                 for word in alignment for p in word], aligned == words)


def frame_energy_db(samples: np.ndarray, hop: int = 160, window: int = 400) -> np.ndarray:
    """Energy (dB re full scale) of 25 ms windows every 10 ms, one value per 10 ms frame."""
    x = np.asarray(samples, dtype=np.float64)
    n = (len(x) + hop - 1) // hop
    padded = np.concatenate([x, np.zeros(n * hop + window - len(x))])
    frames = np.lib.stride_tricks.sliding_window_view(padded, window)[::hop][:n]
    return 10.0 * np.log10(np.mean(frames ** 2, axis=1) + 1e-10)


def fill_inner_silence(segs: list[PhoneSegment], energy_db: np.ndarray, floor_db: float,
                       *, first_frame: int = 0, peak_db: float | None = None
                       ) -> list[PhoneSegment]:
    """Give silence segments that lie in energetic audio to their neighbours.

    A ``SIL`` segment whose 10 ms frames are all within ``floor_db`` of the peak frame energy
    is split at its middle between the phones before and after it; ``floor_db=-inf`` (the
    recogniser's default) gives every inner silence away and leaves silence to
    :func:`quiet_to_silence` (our choice: the en-us silence model wins inside stop closures
    and voiced stretches of unusual voices; benchmark rows A4–A5).
    ``energy_db[i]`` is frame ``first_frame + i``; ``peak_db`` defaults to its maximum (a
    stream passes a window of the energy and the peak so far).
    """
    if not segs or not energy_db.size:
        return segs
    peak = energy_db.max() if peak_db is None else peak_db
    loud = energy_db > peak + floor_db
    out = list(segs)
    for k, seg in enumerate(segs):
        if seg.phone != "SIL" or not 0 < k < len(segs) - 1:
            continue
        a = int(round(seg.start / FRAME_S)) - first_frame
        b = max(a + 1, int(round(seg.end / FRAME_S)) - first_frame)
        if a < 0 or b > len(loud) or not loud[a:b].all():
            continue
        mid = 0.5 * (seg.start + seg.end)
        out[k - 1] = PhoneSegment(out[k - 1].phone, out[k - 1].start, mid)
        out[k] = PhoneSegment(segs[k + 1].phone, mid, seg.end)
    return _merge(out)


def quiet_to_silence(segs: list[PhoneSegment], energy_db: np.ndarray, floor_db: float,
                     min_run: float = 0.05, time_offset: float = TIME_OFFSET, *,
                     first_frame: int = 0, peak_db: float | None = None
                     ) -> list[PhoneSegment]:
    """Make silence of quiet stretches: 10 ms frames more than ``-floor_db`` below the peak
    (or below :data:`SILENCE_DBFS`), in runs of at least ``min_run`` seconds or touching
    either end of the audio.

    Our choice: forced alignment without optional silences (``align_fillers=False``) lets
    phones run over pauses and the lead-in and lead-out; this gives them back (+2.6 % frame
    accuracy).
    Frame ``j`` spans ``[j, j + 1)`` × 10 ms + ``time_offset``, as the decoder's frames do;
    ``first_frame`` and ``peak_db`` as for :func:`fill_inner_silence`.
    """
    if not energy_db.size:
        return segs
    peak = energy_db.max() if peak_db is None else peak_db
    quiet = energy_db < max(peak + floor_db, SILENCE_DBFS)
    runs = []
    j = 0
    while j < len(quiet):
        if quiet[j]:
            k = j
            while k < len(quiet) and quiet[k]:
                k += 1
            at_start = j == 0 and first_frame == 0
            if (k - j) * FRAME_S >= min_run - 1e-9 or at_start or k == len(quiet):
                runs.append((0.0 if at_start else (first_frame + j) * FRAME_S + time_offset,
                             (first_frame + k) * FRAME_S + time_offset))
            j = k
        else:
            j += 1
    if not runs:
        return segs
    out: list[PhoneSegment] = []
    for seg in segs:
        start = seg.start
        for a, b in runs:
            if b <= start or a >= seg.end:
                continue
            if a > start:
                out.append(PhoneSegment(seg.phone, start, a))
            out.append(PhoneSegment("SIL", max(a, start), min(b, seg.end)))
            start = min(b, seg.end)
        if start < seg.end:
            out.append(PhoneSegment(seg.phone, start, seg.end))
    return _merge(out)


def _merge(segs: list[PhoneSegment]) -> list[PhoneSegment]:
    """Join neighbours with the same phone."""
    out: list[PhoneSegment] = []
    for s in segs:
        if out and out[-1].phone == s.phone and abs(out[-1].end - s.start) < 1e-9:
            out[-1] = PhoneSegment(s.phone, out[-1].start, s.end)
        else:
            out.append(s)
    return out
