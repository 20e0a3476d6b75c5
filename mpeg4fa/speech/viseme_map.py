"""Phoneme → viseme tables, one per language and phone set.

The 15 viseme_select values are those of §9.1 (0 silence, 1..14 the MPEG-4 visemes, see
:data:`mpeg4fa.fap.tables.VISEMES`). The standard lists a few example phonemes per viseme;
every other phoneme of a language needs a nearest-class choice. Our English table follows
``shared/spec/viseme-scoring.md`` so that the benchmark and the lip-sync output agree; the
starred entries there (``DX NG HH ZH ER AE AH AY AW EY IY Y AO OW OY UW W``) are our
choices, not the standard's. A new language is one more :class:`VisemeTable` in
:data:`TABLES` (the paper also did Mandarin; a pinyin table would go here).
"""

from __future__ import annotations

from dataclasses import dataclass

from mpeg4fa.errors import VisemeMapError

__all__ = ["ENGLISH_ARPABET", "TABLES", "VisemeTable", "phone_to_viseme", "viseme_table"]


@dataclass(frozen=True)
class VisemeTable:
    """Phoneme → viseme number for one language; ``silence`` phones map to viseme 0."""

    language: str
    phone_set: str
    mapping: dict[str, int]
    silence: frozenset[str]
    #: Vowels of the phone set, and the consonants that only colour a vowel they follow
    #: when no vowel comes next (see :meth:`colours`).
    vowels: frozenset[str] = frozenset()
    vowel_colouring: frozenset[str] = frozenset()

    def viseme(self, phone: str) -> int:
        """Viseme number of ``phone`` (case-insensitive; stress digits and ``(2)`` dropped)."""
        key = phone.split("(")[0].rstrip("012").upper()
        if key in self.silence or key.startswith("+"):
            return 0
        try:
            return self.mapping[key]
        except KeyError:
            raise VisemeMapError(f"no viseme for {self.phone_set} phone {phone!r} "
                                 f"({self.language})") from None

    def colours(self, before: str, phone: str, after: str | None) -> bool:
        """Whether ``phone`` between ``before`` and ``after`` (``None``: not known yet) only
        colours the vowel ``before`` and so keeps that vowel's mouth shape."""
        def key(p: str) -> str:
            return p.split("(")[0].rstrip("012").upper()
        return (after is not None and key(phone) in self.vowel_colouring
                and key(before) in self.vowels and key(after) not in self.vowels)


def _table(rows: dict[int, str]) -> dict[str, int]:
    return {phone: viseme for viseme, phones in rows.items() for phone in phones.split()}


#: American English, CMU/ARPAbet phones (the phone set of pocketsphinx's en-us model).
#: Diphthongs take the class of their nucleus. Post-vocalic R (after a vowel, before a
#: consonant or a pause: "harbor", "north") is the r-colouring of that vowel in rhotic
#: accents and silent in non-rhotic ones; the lips keep the vowel's shape, so it takes the
#: vowel's viseme (our choice: the dictionary splits "ar" into AA + R, while the lips — and
#: espeak-ng's single r-coloured phonemes — do not; measured in benchmarks/lipsync.py).
ENGLISH_ARPABET = VisemeTable(
    language="en",
    phone_set="ARPAbet",
    mapping=_table({
        1: "P B M", 2: "F V", 3: "TH DH", 4: "T D DX", 5: "K G NG HH",
        6: "CH JH SH ZH", 7: "S Z", 8: "N L", 9: "R ER", 10: "AA AE AH AY AW",
        11: "EH EY", 12: "IH IY Y", 13: "AO OW OY", 14: "UH UW W",
    }),
    silence=frozenset({"SIL", "SP", "<SIL>", "<S>", "</S>", "[NOISE]", "[SPEECH]"}),
    vowels=frozenset({"AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW",
                      "OY", "UH", "UW"}),
    vowel_colouring=frozenset({"R"}),
)

TABLES: dict[str, VisemeTable] = {"en": ENGLISH_ARPABET}


def viseme_table(language: str = "en") -> VisemeTable:
    """The table for ``language`` (an ISO 639-1 code)."""
    try:
        return TABLES[language]
    except KeyError:
        raise VisemeMapError(f"no viseme table for language {language!r} "
                             f"(have {', '.join(sorted(TABLES))})") from None


def phone_to_viseme(phone: str, language: str = "en") -> int:
    """Viseme number (0..14) of one phone of ``language``."""
    return viseme_table(language).viseme(phone)
