"""Hanyu pinyin → the nearest phones of the English (en-us) acoustic model (issue 17, item 3).

espeak-ng's ``cmn`` voice reads a pinyin tone digit as an English number (``ge4`` →
"four"), so pinyin transcripts are read by this table of our own: a syllable is an initial
(:data:`INITIALS`) and a final (:data:`FINALS`), after the spelling rules of the *Scheme
for the Chinese Phonetic Alphabet* (1958): ``y``/``w`` spell a medial i/u/ü at the start of
a syllable, ``j q x`` + ``u`` is ``ü``, ``iu ui un`` are ``iou uei uen`` written short, the
``-i`` after ``z c s`` / ``zh ch sh r`` is an apical vowel. Tones (digits 1–5 or accents)
change the pitch, not the lips, so they are read and dropped (our choice: visemes have no
pitch). Each part maps to the ARPAbet phones nearest to it in place and lip shape; the
viseme of a syllable is then the English table's viseme of those phones
(``docs/lipsync-languages.md`` has the table).
"""

from __future__ import annotations

import re
import unicodedata

from mpeg4fa.errors import LanguageError

__all__ = ["FINALS", "INITIALS", "is_pinyin", "syllable_phones", "syllables", "word_phones"]

#: Initial → ARPAbet. Aspiration (p/b, t/d, k/g, q/j, ch/zh, c/z) does not show on the lips;
#: the alveolo-palatals j q x take the English postalveolars, the retroflex zh ch sh the same,
#: r (a retroflex approximant, lips slightly rounded) the English R; z c are [ts] (two
#: phones, as German ``z``).
INITIALS: dict[str, str] = {
    "b": "B", "p": "P", "m": "M", "f": "F", "d": "D", "t": "T", "n": "N", "l": "L",
    "g": "G", "k": "K", "h": "HH", "j": "JH", "q": "CH", "x": "SH", "zh": "JH", "ch": "CH",
    "sh": "SH", "r": "R", "z": "T S", "c": "T S", "s": "S",
}

#: Final (in its full form: ``iou``, ``uei``, ``uen``, ``ü``…) → ARPAbet, after the finals'
#: usual phonetic values ([ɤ] e → AH, [ʊŋ] ong → UH NG, front rounded ü → UW: rounded lips).
#: ``-i`` is the apical vowel after z c s (spread, IH); ``-ir`` the one after zh ch sh r
#: (retroflex, ER).
FINALS: dict[str, str] = {
    "a": "AA", "o": "AO", "e": "AH", "ê": "EH", "er": "ER", "ai": "AY", "ei": "EY",
    "ao": "AW", "ou": "OW", "an": "AA N", "en": "AH N", "ang": "AA NG", "eng": "AH NG",
    "ong": "UH NG", "-i": "IH", "-ir": "ER",
    "i": "IY", "ia": "Y AA", "ie": "Y EH", "iao": "Y AW", "iou": "Y OW", "ian": "Y EH N",
    "in": "IY N", "iang": "Y AA NG", "ing": "IY NG", "iong": "Y UH NG",
    "u": "UW", "ua": "W AA", "uo": "W AO", "uai": "W AY", "uei": "W EY", "uan": "W AA N",
    "uen": "W AH N", "uang": "W AA NG", "ueng": "W AH NG",
    "ü": "UW", "üe": "UW EH", "üan": "UW AE N", "ün": "UW N",
}

# y/w spellings of syllables without an initial (Scheme, part III)
_Y_W = {"yi": "i", "ya": "ia", "ye": "ie", "yao": "iao", "you": "iou", "yan": "ian",
        "yin": "in", "yang": "iang", "ying": "ing", "yong": "iong", "yu": "ü", "yue": "üe",
        "yuan": "üan", "yun": "ün", "wu": "u", "wa": "ua", "wo": "uo", "wai": "uai",
        "wei": "uei", "wan": "uan", "wen": "uen", "wang": "uang", "weng": "ueng"}
# short spellings after an initial
_SHORT = {"iu": "iou", "ui": "uei", "un": "uen"}
_TONE_MARKS = {"\u0304": "1", "\u0301": "2", "\u030c": "3", "\u0300": "4"}


def _parse(syl: str) -> tuple[str, str] | None:
    """(initial, full final) of one toneless syllable, ``None`` if it is not pinyin."""
    if syl in _Y_W:
        return "", _Y_W[syl]
    if syl in FINALS and not syl.startswith(("-", "i", "u", "ü")):
        return "", syl
    for n in (2, 1):
        initial, rest = syl[:n], syl[n:]
        if initial not in INITIALS or not rest:
            continue
        if initial in ("j", "q", "x") and rest.startswith("u"):
            rest = "ü" + rest[1:]  # ju = jü
        rest = _SHORT.get(rest, rest)
        if rest == "i" and initial in ("z", "c", "s"):
            rest = "-i"
        elif rest == "i" and initial in ("zh", "ch", "sh", "r"):
            rest = "-ir"
        if rest in FINALS and _combines(initial, rest):
            return initial, rest
    return None


def _combines(initial: str, final: str) -> bool:
    """Whether the Scheme's syllable table has ``initial`` + ``final``: j q x only before
    i and ü, the dental/retroflex sibilants and g k h never; ü only after n l j q x."""
    medial_i = final.startswith(("i", "ü"))
    if initial in ("j", "q", "x"):
        return medial_i
    if final.startswith("ü"):
        return initial in ("n", "l")
    return not (medial_i and initial in ("g", "k", "h", "zh", "ch", "sh", "r", "z", "c", "s"))


def _plain(text: str) -> str:
    """Lower case, ü written ü (``v``/``u:`` too), tone marks as trailing digits."""
    out = []
    for ch in unicodedata.normalize("NFD", text.lower().replace("u:", "ü").replace("v", "ü")):
        if ch in _TONE_MARKS:
            continue  # the tone goes with the pitch, not the lips
        out.append(ch)
    return unicodedata.normalize("NFC", "".join(out))


def _split(chunk: str) -> list[str] | None:
    """A run of toneless pinyin letters as syllables (at each point the longest syllable
    after which the rest still splits), ``None`` if it cannot be split. Dynamic
    programming from the end: linear in the run's length, whatever the input."""
    n = len(chunk)
    step = [0] * (n + 1)  # step[i]: length of the syllable at i, 0 if chunk[i:] cannot split
    for i in range(n - 1, -1, -1):
        for k in range(min(6, n - i), 0, -1):
            if (i + k == n or step[i + k]) and _parse(chunk[i:i + k]) is not None:
                step[i] = k
                break
    if n and not step[0]:
        return None
    out, i = [], 0
    while i < n:
        out.append(chunk[i:i + step[i]])
        i += step[i]
    return out


def syllables(word: str) -> list[str]:
    """The toneless syllables of one pinyin word (``ni3hao3``, ``nǐhǎo``, ``xi'an``,
    ``lü4``/``lv4``/``lu:4``); a :class:`LanguageError` names what is not pinyin."""
    out: list[str] = []
    for chunk in re.split(r"[1-5']+", _plain(word)):
        parts = _split(chunk)
        if parts is None:
            raise LanguageError(f"{_short(word)!r} is not pinyin (cannot read "
                                f"{_short(chunk)!r} as initials and finals)")
        out.extend(parts)
    return out


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[:limit] + "…"


def syllable_phones(syl: str) -> str:
    """ARPAbet phones (space-separated) of one toneless syllable."""
    parsed = _parse(syl)
    if parsed is None:
        raise LanguageError(f"{_short(syl)!r} is not a pinyin syllable")
    initial, final = parsed
    return " ".join(p for p in (INITIALS.get(initial, ""), FINALS[final]) if p)


def word_phones(word: str) -> str:
    """ARPAbet phones of one pinyin word."""
    return " ".join(syllable_phones(s) for s in syllables(word))


def is_pinyin(word: str) -> bool:
    """Whether ``word`` reads as pinyin syllables."""
    try:
        return bool(syllables(word))
    except LanguageError:
        return False
