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
from mpeg4fa.speech.pinyin import word_phones

__all__ = ["ALIASES", "TO_ARPABET", "VOICES", "arpabet", "check_language", "espeak_words",
           "pronunciations"]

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


def _mandarin_words(text: str) -> list[str]:
    """Mandarin: pinyin words read by our table (:mod:`.pinyin`), everything else
    (characters, numbers) by espeak-ng, in the order they come."""
    words: list[str] = []
    for k, part in enumerate(_PINYIN_WORD.split(text)):
        if k % 2:
            words.append(word_phones(part))
        elif part.strip():
            words.extend(_word_arpabet(w, "zh") for w in espeak_words(part, "zh"))
    return words


def _word_arpabet(word: list[str], language: str) -> str:
    phones: list[str] = []
    for p in " ".join(arpabet(ph, language) for ph in word).split():
        # a glide before a vowel that starts with it (cmn j + iA) is one Y
        if p != "SIL" and not (p in ("Y", "W") and phones and phones[-1] == p):
            phones.append(p)
    return " ".join(phones)


def pronunciations(text: str, language: str) -> list[str]:
    """ARPAbet pronunciation of every word of ``text`` read by espeak-ng in ``language``
    (Mandarin: characters and/or pinyin with tone digits, :mod:`mpeg4fa.speech.pinyin`)."""
    language = check_language(language)
    words = (_mandarin_words(text) if language == "zh"
             else [_word_arpabet(w, language) for w in espeak_words(text, language)])
    return [w for w in words if w]
