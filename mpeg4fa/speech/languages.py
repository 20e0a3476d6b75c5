"""Transcripts in other languages: text → espeak-ng phonemes → the nearest phones of the
English (en-us) acoustic model, for forced alignment and visemes (issue 17, item 3).

espeak-ng's own phonemiser reads the text (``espeak-ng -q -x --sep=. -v VOICE``: words
separated by spaces, phonemes by dots, ``'``/``,`` stress marks, ``_…`` pauses). Each
language's espeak-ng phoneme is mapped to the ARPAbet phone the en-us model knows that is
nearest in place and lip shape (:data:`TO_ARPABET`, documented in
``docs/lipsync-languages.md``); the viseme of a phoneme is then the English table's viseme
of that phone, so a front rounded vowel (German *ü*, French *u*) gets a rounded viseme.
Our choice: alignment needs phones the acoustic model has, and the lips only need the
viseme class, for which the nearest English phone is exact enough.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np

from mpeg4fa.errors import LanguageError
from mpeg4fa.speech.phonemes import PhoneRecognizer, PhoneSegment
from mpeg4fa.speech.pinyin import word_phones

__all__ = ["ALIASES", "ALIGN_AS", "TO_ARPABET", "VOICES", "align", "arpabet", "check_language",
           "espeak_words", "phone_words", "pronunciations"]

#: ISO 639 code → espeak-ng voice. Mandarin is the ``cmn-latn-pinyin`` variant of espeak-ng's
#: ``cmn`` voice: the plain one sends the pinyin its dictionary gives a character to the
#: English reader ("你" → "ni three"), this one reads it as pinyin.
VOICES = {"en": "en-us", "de": "de", "fr": "fr", "es": "es", "zh": "cmn-latn-pinyin"}
#: Other codes of the same languages (ISO 639-3).
ALIASES = {"cmn": "zh", "eng": "en", "deu": "de", "fra": "fr", "spa": "es"}

_COMMON = {
    "p": "P", "b": "B", "m": "M", "f": "F", "v": "V", "t": "T", "d": "D", "k": "K",
    "g": "G", "s": "S", "z": "Z", "S": "SH", "Z": "ZH", "n": "N", "l": "L", "N": "NG",
    "h": "HH", "x": "HH", "C": "HH", "ts": "T S", "tS": "CH", "dZ": "JH", "r": "R",
    "R": "R", "j": "Y", "w": "W", "a": "AA", "A:": "AA", "a:": "AA", "@": "AH", "@-": "AH",
    "3": "AH", "E": "EH", "E:": "EH", "e": "EY", "e:": "EY", "I": "IH", "i": "IY",
    "i:": "IY", "O": "AO", "o": "OW", "o:": "OW", "U": "UH", "u": "UW", "u:": "UW",
    "aI": "AY", "aU": "AW", "OY": "OY", "y": "UW", "y:": "UW",
}

#: espeak-ng phoneme (stress marks removed) → ARPAbet phones, per language. Front rounded
#: vowels take the rounded back vowel of the same height (lips rounded), nasal vowels their
#: oral vowel, Spanish approximants β ð ɣ the stop or fricative of the same place. The
#: uvular r of German and French is a dorsal consonant without the English r's lip rounding:
#: G (viseme 5, with k g); aligned as English R it made the alignment fail on French
#: sentences (docs/lipsync-languages.md, measured on the tuning sentences).
TO_ARPABET: dict[str, dict[str, str]] = {
    "de": {**_COMMON, "r": "G", "R": "G", "Y": "UH", "2:": "OW", "9": "AO", "W": "AO",
           "Y:": "OW", "pf": "P F"},
    "fr": {**_COMMON, "a-": "AH", "e-": "EY", "A~": "AA", "E~": "EH", "O~": "OW", "W": "AO",
           "W~": "AO", "Y": "OW", "p2": "P", "r": "G", "H": "W"},
    "es": {**_COMMON, "B": "B", "D": "DH", "Q": "G", "R2": "R", "**": "R", ";": "Y",
           "n^": "N Y", "rr": "R", "J": "Y", "J^": "Y", "T": "TH"},
    # espeak-ng's cmn phonemes, as the pinyin table reads the same sounds (pinyin.py):
    # unaspirated stops p t k (pinyin b d g) as English B D G (word-initial English b d g
    # are voiceless unaspirated too), aspirated ph th kh as P T K, alveolo-palatals (tS;
    # tS;h S;) and retroflexes (ts. ts.h s.) as English postalveolars, z. (pinyin r) as R,
    # the apical vowels i[ (zi) and i. (zhi) as IH and ER, [ɤ] o- as AH, front rounded y as
    # UW
    "zh": {"p": "B", "ph": "P", "m": "M", "f": "F", "t": "D", "th": "T", "n": "N", "l": "L",
           "k": "G", "kh": "K", "X": "HH", "tS;": "JH", "tS;h": "CH", "S;": "SH",
           "ts.": "JH", "ts.h": "CH", "s.": "SH", "z.": "R", "ts": "T S", "tsh": "T S",
           "s": "S", "j": "Y", "w": "W", ";": "Y", "N": "NG",
           "A": "AA", "a": "AA", "o": "AO", "@": "AH", "o-": "AH", "E": "EH", "i": "IY",
           "i.": "ER", "i[": "IH", "u": "UW", "y": "UW", "@r": "ER", "ai": "AY", "ei": "EY",
           "Au": "AW", "ou": "OW", "ong": "UH NG", "iA": "Y AA", "iE": "Y EH", "iou": "Y OW",
           "yu": "Y UH", "u@": "W AH", "ua": "W AA", "uo": "W AO", "uai": "W AY",
           "uei": "W EY", "yi": "UW", "yE": "UW EH", "y&": "UW AE", "y@": "UW"},
}


#: espeak-ng phonemes aligned as another model phone than the one whose viseme they show:
#: French r (shown as G, viseme 5) is aligned as L, the model phone whose segments covered
#: most of the true r frames on the tuning sentences; in German G itself covered most
#: (docs/lipsync-languages.md).
ALIGN_AS: dict[str, dict[str, str]] = {"fr": {"r": "L"}}


def _phone_key(p: str) -> str:
    return p.replace("'", "").replace(",", "")


def arpabet(phoneme: str, language: str) -> str:
    """The ARPAbet phones (space-separated; ``SIL`` for pauses) of one espeak-ng phoneme."""
    key = _phone_key(phoneme)
    if not key or key.startswith("_"):
        return "SIL"
    table = TO_ARPABET.get(language)
    if table is None:  # English is read by the model's own dictionary (phonemes.py)
        raise LanguageError(f"no espeak-ng phoneme table for language {language!r}")
    for k in (key, key.rstrip("0123456789#"), key.rstrip(":")):
        if k in table:
            return table[k]
    raise LanguageError(f"no model phone for {language} espeak-ng phoneme {phoneme!r}")


def check_language(language: str) -> str:
    """``language`` as one of our codes (:data:`VOICES`; ``cmn`` and the other ISO 639-3
    codes of :data:`ALIASES` are accepted for them)."""
    code = ALIASES.get(language, language)
    if code not in VOICES:
        raise LanguageError(f"language {language!r}: transcripts can be in "
                            f"{', '.join(sorted(VOICES))} (or cmn for zh)")
    return code


def espeak_words(text: str, language: str) -> list[list[str]]:
    """espeak-ng's phonemes (stress marks kept) of every word of ``text`` in ``language``."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise LanguageError("espeak-ng is needed for transcripts in other languages "
                            "(Debian package espeak-ng)")
    try:
        # "+" between phonemes: some mnemonics hold the default "." (cmn ts. i.)
        out = subprocess.run([exe, "-q", "-x", "--sep=+", "-v", VOICES[language], text],
                             capture_output=True, text=True, check=True, timeout=60).stdout
    except (subprocess.SubprocessError, OSError) as exc:
        raise LanguageError(f"espeak-ng failed on the transcript: {exc}") from None
    return [[p for p in word.split("+") if _phone_key(p)] for word in out.split()]


#: A pinyin word: Latin letters (accented vowels too), ``:`` of ``u:``, apostrophes, tone digits.
_PINYIN_WORD = re.compile(r"([A-Za-z\u00c0-\u024f][A-Za-z\u00c0-\u024f\u0300-\u036f:'1-5]*)")


#: A model phone (and its viseme), and the model phone it is aligned as.
Phone = tuple[str, str]


def _mandarin_words(text: str) -> list[list[Phone]]:
    """Mandarin: pinyin words read by our table (:mod:`.pinyin`), everything else
    (characters, numbers) by espeak-ng, in the order they come."""
    words: list[list[Phone]] = []
    for k, part in enumerate(_PINYIN_WORD.split(text)):
        if k % 2:
            words.append([(p, p) for p in word_phones(part).split()])
        elif part.strip():
            words.extend(_word_phones(w, "zh") for w in espeak_words(part, "zh"))
    return words


def _word_phones(word: list[str], language: str) -> list[Phone]:
    phones: list[Phone] = []
    for ph in word:
        shown = arpabet(ph, language).split()
        aligned = ALIGN_AS.get(language, {}).get(_phone_key(ph))
        for p in shown:
            # a glide before a vowel that starts with it (cmn j + iA) is one Y
            if p != "SIL" and not (p in ("Y", "W") and phones and phones[-1][0] == p):
                phones.append((p, aligned or p))
    return phones


def phone_words(text: str, language: str) -> list[list[Phone]]:
    """Every word of ``text`` in ``language`` as (model phone, phone it is aligned as)
    pairs: read by espeak-ng (Mandarin: characters and/or pinyin with tone digits,
    :mod:`mpeg4fa.speech.pinyin`)."""
    language = check_language(language)
    words = (_mandarin_words(text) if language == "zh"
             else [_word_phones(w, language) for w in espeak_words(text, language)])
    return [w for w in words if w]


def pronunciations(text: str, language: str) -> list[str]:
    """ARPAbet pronunciation (the phones whose visemes show) of every word of ``text``."""
    return [" ".join(p for p, _ in w) for w in phone_words(text, language)]


def align(recognizer: PhoneRecognizer, samples: np.ndarray, text: str,
          language: str) -> list[PhoneSegment]:
    """Forced alignment of a transcript in ``language``: the words aligned as their
    :data:`ALIGN_AS` phones, the aligned segments named back by the phones they show (in
    order; a phone the aligner split around a silence keeps its name on both parts)."""
    words = phone_words(text, language)
    segs = recognizer.align(samples, text,
                            pronunciations=[" ".join(a for _, a in w) for w in words])
    expected = [p for w in words for p in w]
    out, k, last = [], 0, None
    for seg in segs:
        match = next((j for j in range(k, min(k + 3, len(expected)))
                      if expected[j][1] == seg.phone), None)
        if match is not None:
            k, last = match + 1, match
            out.append(PhoneSegment(expected[match][0], seg.start, seg.end))
        elif last is not None and expected[last][1] == seg.phone:
            out.append(PhoneSegment(expected[last][0], seg.start, seg.end))
        else:
            out.append(seg)  # silence, or the recogniser's phones after a failed alignment
    return out
