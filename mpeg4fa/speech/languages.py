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

from mpeg4fa.errors import LanguageError

__all__ = ["TO_ARPABET", "VOICES", "arpabet", "check_language", "pronunciations"]

#: ISO 639 code → espeak-ng voice.
VOICES = {"en": "en-us", "de": "de", "fr": "fr", "es": "es"}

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
#: oral vowel, Spanish approximants β ð ɣ the stop or fricative of the same place.
TO_ARPABET: dict[str, dict[str, str]] = {
    "de": {**_COMMON, "Y": "UH", "2:": "OW", "9": "AO", "Y:": "OW", "pf": "P F"},
    "fr": {**_COMMON, "a-": "AH", "A~": "AA", "E~": "EH", "O~": "OW", "W": "AO",
           "W~": "AO", "Y": "OW", "p2": "P", "r": "R", "H": "W"},
    "es": {**_COMMON, "B": "B", "D": "DH", "Q": "G", "R2": "R", "**": "R", ";": "Y",
           "n^": "N Y", "rr": "R", "J": "Y", "T": "TH"},
}


def _phone_key(p: str) -> str:
    return p.replace("'", "").replace(",", "")


def arpabet(phoneme: str, language: str) -> str:
    """The ARPAbet phones (space-separated; ``SIL`` for pauses) of one espeak-ng phoneme."""
    key = _phone_key(phoneme)
    if not key or key.startswith("_"):
        return "SIL"
    table = TO_ARPABET[language]
    for k in (key, key.rstrip("0123456789#"), key.rstrip(":")):
        if k in table:
            return table[k]
    raise LanguageError(f"no model phone for {language} espeak-ng phoneme {phoneme!r}")


def check_language(language: str) -> str:
    """``language`` as one of our codes (``zh``/``cmn`` named as not yet supported)."""
    if language not in VOICES:
        raise LanguageError(f"language {language!r}: transcripts can be in "
                            f"{', '.join(sorted(VOICES))}")
    return language


def pronunciations(text: str, language: str) -> list[str]:
    """ARPAbet pronunciation of every word of ``text`` read by espeak-ng in ``language``."""
    check_language(language)
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise LanguageError("espeak-ng is needed for transcripts in other languages "
                            "(Debian package espeak-ng)")
    try:
        out = subprocess.run([exe, "-q", "-x", "--sep=.", "-v", VOICES[language], text],
                             capture_output=True, text=True, check=True, timeout=60).stdout
    except (subprocess.SubprocessError, OSError) as exc:
        raise LanguageError(f"espeak-ng failed on the transcript: {exc}") from None
    words = []
    for word in out.split():
        phones = [arpabet(p, language) for p in re.split(r"\.", word) if _phone_key(p)]
        phones = [p for p in phones if p != "SIL"]
        if phones:
            words.append(" ".join(phones))
    return words
