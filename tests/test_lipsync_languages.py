"""Transcripts in German, French and Spanish (issue 17, item 3): espeak-ng's phonemiser, the
nearest English model phones, forced alignment; scored on espeak-ng speech in each language
against its own phoneme events (``tests/data/lipsync-languages``, built by
``scripts/make_lipsync_testset.py --set languages``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.speech.languages import TO_ARPABET, LanguageError, arpabet, pronunciations
from mpeg4fa.speech.viseme_map import viseme_table
from mpeg4fa.speech.viseme_scoring import SCORE_RATE, dominant_visemes, frame_labels, score

DATA = Path(__file__).resolve().parent / "data" / "lipsync-languages"
UTTS = json.loads((DATA / "truth.json").read_text())["utterances"]


def test_phonemiser_gives_model_phones():
    # espeak-ng reads "Bonjour" as b O~ Z 'u r: nasal O → OW, the rest one to one
    assert pronunciations("Bonjour", "fr") == ["B OW ZH UW R"]
    assert pronunciations("Mañana", "es") == ["M AA N Y AA N AA"]
    assert arpabet("'y:", "de") == "UW"  # ü: lips rounded like u
    english = viseme_table("en")
    for table in TO_ARPABET.values():
        for phones in table.values():
            for p in phones.split():
                english.viseme(p)  # every target is a model phone with a viseme


def test_unknown_language_is_refused(tmp_path):
    with pytest.raises(LanguageError, match="xx"):
        pronunciations("hola", "xx")
    u = UTTS[0]
    assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--language", "xx",
                 "-o", str(tmp_path / "x.fap")]) == 2


@pytest.mark.parametrize("language", ["de", "fr", "es"])
def test_cli_aligns_transcripts_in_the_language(language, tmp_path):
    utts = [u for u in UTTS if u["language"] == language][:2]
    accuracies = []
    for u in utts:
        out = tmp_path / f"{u['name']}.fap"
        assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--language",
                     language, "--fps", "100", "-o", str(out)]) == 0
        n = math.ceil(u["duration"] * SCORE_RATE - 1e-9)
        truth = frame_labels([(p[0], p[2], p[3]) for p in u["phones"]], n)
        accuracies.append(score(dominant_visemes(read_fap(out)), truth).accuracy)
    assert np.mean(accuracies) > 0.75
