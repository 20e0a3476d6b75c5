"""Transcripts in German, French, Spanish and Mandarin (issue 17, item 3): espeak-ng's
phonemiser (Mandarin pinyin: our table), the nearest English model phones, forced alignment;
scored on espeak-ng speech in each language against its own phoneme events
(``tests/data/lipsync-languages``: the held-out test sentences, built by
``scripts/make_lipsync_testset.py --set languages``). Also the broad-class fallback without
a transcript."""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.speech.boundary_model import LANGUAGE_FEATURES
from mpeg4fa.speech.broad_classes import CLASS_VISEME, class_accuracy, classes_of
from mpeg4fa.speech.languages import (
    TO_ARPABET,
    VOICES,
    LanguageError,
    arpabet,
    check_language,
    pronunciations,
)
from mpeg4fa.speech.lipsync import lipsync
from mpeg4fa.speech.pinyin import FINALS, INITIALS, syllables, word_phones
from mpeg4fa.speech.viseme_map import viseme_table
from mpeg4fa.speech.viseme_scoring import SCORE_RATE, dominant_visemes, frame_labels, score

DATA = Path(__file__).resolve().parent / "data" / "lipsync-languages"
UTTS = json.loads((DATA / "truth.json").read_text())["utterances"]
DOC = Path(__file__).resolve().parents[1] / "docs" / "lipsync-languages.md"
ENGLISH = viseme_table("en")


def truth_of(u: dict) -> np.ndarray:
    n = math.ceil(u["duration"] * SCORE_RATE - 1e-9)
    return frame_labels([(p[0], p[2], p[3]) for p in u["phones"]], n)


def visemes(words: list[str]) -> list[int]:
    """Viseme string of a pronunciation, repeats merged."""
    out: list[int] = []
    for p in " ".join(words).split():
        v = ENGLISH.viseme(p)
        if not out or out[-1] != v:
            out.append(v)
    return out


def test_phonemiser_gives_model_phones():
    # espeak-ng reads "Bonjour" as b O~ Z 'u r: nasal O → OW, the uvular r → G
    assert pronunciations("Bonjour", "fr") == ["B OW ZH UW G"]
    assert pronunciations("Mañana", "es") == ["M AA N Y AA N AA"]
    assert arpabet("'y:", "de") == "UW"  # ü: lips rounded like u
    for table in TO_ARPABET.values():
        for phones in table.values():
            for p in phones.split():
                ENGLISH.viseme(p)  # every target is a model phone with a viseme


def test_pinyin_spelling_rules():
    assert word_phones("ni3") == "N IY" and word_phones("hao3") == "HH AW"
    # tone digits, tone marks and no tones read alike: tones do not move the lips
    assert word_phones("ni3hao3") == word_phones("nǐhǎo") == word_phones("nihao") == "N IY HH AW"
    assert word_phones("lü4") == word_phones("lv4") == word_phones("lu:4") == "L UW"
    assert word_phones("ju4") == "JH UW"           # j q x + u is ü
    assert word_phones("liu2") == "L Y OW"         # iu = iou
    assert word_phones("gui4") == "G W EY"         # ui = uei
    assert word_phones("lun2") == "L W AH N"       # un = uen
    assert word_phones("yuan2") == "UW AE N" and word_phones("wo3") == "W AO"
    assert word_phones("zhi1") == "JH ER" and word_phones("si4") == "S IH"  # apical vowels
    assert syllables("xi'an1") == ["xi", "an"] and syllables("xian1") == ["xian"]
    assert syllables("Bei3jing1") == ["bei", "jing"]
    for bad in ("hello", "ge9x", "qa1"):
        with pytest.raises(LanguageError, match=re.escape(bad)):
            word_phones(bad)
    # a long run that splits many ways until its last letter: refused, the message short
    with pytest.raises(LanguageError, match="is not pinyin") as err:
        syllables("an" * 5000 + "x")
    assert len(str(err.value)) < 200
    assert len(syllables("a" * 100000)) == 100000
    for phones in (*INITIALS.values(), *FINALS.values()):
        for p in phones.split():
            ENGLISH.viseme(p)


def test_pinyin_table_agrees_with_espeak_ng_on_every_syllable():
    # our pinyin table and espeak-ng's reading of the same syllables (the cmn-latn-pinyin
    # voice reads tone-digit pinyin, the plain cmn voice does not) give the same visemes
    syls = sorted({s for u in UTTS if u["language"] == "zh" for s in
                   [x for w in u["pinyin"].replace(",", " ").replace(".", " ").split()
                    for x in syllables(w)]})
    out = subprocess.run(["espeak-ng", "-q", "-x", "--sep=+", "-v", VOICES["zh"],
                          " ".join(f"{s}1" for s in syls)], capture_output=True, text=True,
                         check=True).stdout.split()
    assert len(out) == len(syls)
    for syl, word in zip(syls, out, strict=True):
        espeak = [arpabet(p, "zh") for p in word.split("+")]
        assert visemes([p for p in espeak if p != "SIL"]) == visemes([word_phones(syl)]), syl


def test_characters_and_pinyin_read_alike():
    # espeak-ng's reading of the characters and our reading of their pinyin: the same lips
    for u in (u for u in UTTS if u["language"] == "zh"):
        assert visemes(pronunciations(u["text"], "zh")) == \
            visemes(pronunciations(u["pinyin"], "zh")), u["text"]
    # mixed: characters, numbers and pinyin in one transcript, in order
    assert pronunciations("你好 ma5 3", "cmn") == ["N IY", "HH AW", "M AA", "S AA N"]


def test_unknown_language_is_one_line_exit_2(tmp_path, capsys):
    with pytest.raises(LanguageError, match="xx"):
        pronunciations("hola", "xx")
    assert check_language("cmn") == "zh"
    u = UTTS[0]
    for cmd in (["lipsync", str(DATA / u["file"]), "--text", u["text"], "--language", "xx",
                 "-o", str(tmp_path / "x.fap")],
                ["talk", str(DATA / u["file"]), "--text", u["text"], "--language", "xx",
                 "-o", str(tmp_path / "x.vrt")]):
        capsys.readouterr()
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"mpeg4fa {cmd[0]}: error: ")
        assert "'xx'" in err[0] and "zh" in err[0]
    assert not (tmp_path / "x.fap").exists() and not (tmp_path / "x.vrt").exists()


def test_bad_pinyin_is_one_line_exit_2(tmp_path, capsys):
    u = next(u for u in UTTS if u["language"] == "zh")
    assert main(["lipsync", str(DATA / u["file"]), "--text", "ni3 hello4", "--language", "zh",
                 "-o", str(tmp_path / "x.fap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hello4" in err[0] and "pinyin" in err[0]


@pytest.mark.parametrize("language", ["de", "fr", "es"])
def test_cli_aligns_transcripts_in_the_language(language, tmp_path):
    # all eight held-out sentences: the target (≥ 80 %) is on their mean, and two sentences
    # alone spread ±3 points around it
    utts = [u for u in UTTS if u["language"] == language]
    accuracies = []
    for u in utts:
        out = tmp_path / f"{u['name']}.fap"
        assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--language",
                     language, "--fps", "100", "-o", str(out)]) == 0
        accuracies.append(score(dominant_visemes(read_fap(out)), truth_of(u)).accuracy)
    assert np.mean(accuracies) > 0.8


@pytest.mark.parametrize("field,code", [("text", "zh"), ("pinyin", "cmn")])
def test_cli_lipsync_mandarin(field, code, tmp_path):
    # held-out sentences, characters or pinyin with tone digits, through the command
    utts = [u for u in UTTS if u["language"] == "zh"][:2]
    accuracies = []
    for u in utts:
        out = tmp_path / f"{u['name']}.fap"
        assert main(["lipsync", str(DATA / u["file"]), "--text", u[field], "--language",
                     code, "--fps", "100", "-o", str(out)]) == 0
        accuracies.append(score(dominant_visemes(read_fap(out)), truth_of(u)).accuracy)
    assert np.mean(accuracies) > 0.8


@pytest.mark.parametrize("field", ["text", "pinyin"])
def test_cli_talk_mandarin(field, tmp_path):
    u = [u for u in UTTS if u["language"] == "zh"][2]
    out = tmp_path / "zh.vrt"
    assert main(["talk", str(DATA / u["file"]), "--text", u[field], "--language", "zh",
                 "--quiet", "-o", str(out)]) == 0
    assert main(["decode", str(out), "-o", str(tmp_path / "zh.fap")]) == 0
    faps = read_fap(tmp_path / "zh.fap")
    # the talk's viseme track follows the truth: every bilabial of the sentence (b m p)
    # shows as viseme 1 in the frames it covers
    v = dominant_visemes(faps)
    t = faps.timestamps       # the rate control leaves out frames where nothing moves
    for ph in (p for p in u["phones"] if p[0] in ("B", "P", "M")):
        inside = (t >= ph[2] - 0.05) & (t <= ph[3] + 0.05)
        assert (v[inside] == 1).any(), ph


def test_broad_class_fallback_without_transcript():
    # audio alone in another language: only the classes' representative visemes, and more
    # frames in the right class than an open mouth on every speech frame
    gains = []
    for u in (u for u in UTTS if u["language"] in ("fr", "zh")):
        seq = lipsync(DATA / u["file"], fps=SCORE_RATE, language=u["language"])
        pred = dominant_visemes(seq)
        assert set(np.unique(pred)) <= set(CLASS_VISEME.values())
        truth = truth_of(u)
        gains.append(class_accuracy(pred, truth)
                     - class_accuracy(np.where(pred == 0, 0, 10), truth))
    assert np.mean(gains) > 0.05
    assert list(classes_of(np.arange(15))) == [0, 1, 1, 4, 2, 2, 3, 4, 2, 3, 2, 4, 4, 3, 3]


def test_docs_tables_are_the_code():
    # every table of docs/lipsync-languages.md holds exactly the code's entries
    text = DOC.read_text()

    def rows(heading: str) -> dict[str, tuple[str, str]]:
        body = text.split(heading, 1)[1].split("\n### ", 1)[0]
        out = {}
        for line in body.splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == 3 and not set(cells[0]) <= set("-") and cells[1] != "model phones":
                out[cells[0].strip("`")] = (cells[1], cells[2])
        return out

    def expect(table: dict[str, str]) -> dict[str, tuple[str, str]]:
        return {k: (v, " ".join(str(ENGLISH.viseme(p)) for p in v.split()))
                for k, v in table.items()}

    for lang in ("de", "fr", "es", "zh"):
        assert rows(f"### {lang} (espeak-ng voice `{VOICES[lang]}`)") == expect(TO_ARPABET[lang])
    assert rows("### zh pinyin initials") == expect(INITIALS)
    assert rows("### zh pinyin finals") == expect(FINALS)
    # the boundary network per language (item 3a's table, last column)
    shipped = {}
    for line in text.split("3a. **Boundary network per language**", 1)[1].split("\n4. ")[0] \
            .splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] in VOICES:
            shipped[cells[0]] = cells[3]
    assert shipped == LANGUAGE_FEATURES


def test_test_sentences_are_held_out_from_the_tuning_sentences():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from make_lipsync_testset import LANGUAGE_SENTENCES

    def first(s: str | tuple) -> str:
        return s[0] if isinstance(s, tuple) else s

    for language, parts in LANGUAGE_SENTENCES.items():
        tune = {first(s) for s in parts["tune"]}
        test = [first(s) for s in parts["test"]]
        assert not tune & set(test) and len(test) == len(set(test)) == 8
        # the committed audio is the test sentences, in order
        assert [u["text"] for u in UTTS if u["language"] == language] == test
