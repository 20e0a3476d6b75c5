"""Bilabials close the lips (issue 17, item 4): the inner-lip gap of the FAP output reaches
closure during every /p b m/ of espeak-ng's own phoneme timings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.keyframes import VISEME_KEYFRAMES
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech.coarticulation import VisemeSegment
from mpeg4fa.speech.lipsync import as_samples, visemes_to_sequence
from mpeg4fa.speech.phonemes import PhoneRecognizer
from mpeg4fa.speech.viseme_scoring import (
    CLOSED_GAP,
    bilabial_segments,
    closure_hits,
    lip_gap,
)

DATA = Path(__file__).resolve().parent / "data" / "lipsync"
UTTS = json.loads((DATA / "truth.json").read_text())["utterances"]


def one_frame(faps: np.ndarray) -> FapSequence:
    values = np.rint(faps).astype(np.int32)[None, :]
    return FapSequence(values, np.ones_like(values, dtype=bool), np.zeros((1, 4)),
                       np.zeros((1, 6)), frame_rate=25.0)


def test_lip_gap_of_the_key_frames():
    # viseme 1 (p b m) keeps the neutral face's touching lips; aa opens by jaw + both lips
    assert lip_gap(one_frame(VISEME_KEYFRAMES[1]))[0] == 0
    assert lip_gap(one_frame(VISEME_KEYFRAMES[0]))[0] == 0
    assert lip_gap(one_frame(VISEME_KEYFRAMES[10]))[0] == 680 + 90 + 70
    assert all(lip_gap(one_frame(VISEME_KEYFRAMES[v]))[0] > CLOSED_GAP
               for v in range(2, 15))


def test_bilabial_segments_join_touching_closures():
    phones = [("AH", 0.0, 0.1), ("M", 0.1, 0.15), ("P", 0.15, 0.2), ("S", 0.2, 0.3),
              ("B", 0.3, 0.34)]
    assert bilabial_segments(phones) == [(0.1, 0.2), (0.3, 0.34)]


@pytest.mark.parametrize("fps", [25.0, 30.0, 100.0])
def test_a_short_bilabial_between_open_vowels_closes(fps):
    """A 30 ms /b/ between two /a/ at 25 fps: no frame centre lies in it and a cross-fade
    alone leaves the lips apart; the closure frame still closes them."""
    segs = [VisemeSegment(10, 0.0, 0.3), VisemeSegment(1, 0.3, 0.33),
            VisemeSegment(10, 0.33, 0.6)]
    seq = visemes_to_sequence(segs, np.full(16000 * 6 // 10, 0.1, np.float32), fps=fps)
    assert closure_hits(seq, [(0.3, 0.33)]).all()
    gap = lip_gap(seq)
    assert gap.min() <= CLOSED_GAP < gap.max()
    # the vowels stay open: only frames near the /b/ are closed
    closed = np.flatnonzero(gap <= CLOSED_GAP)
    assert np.all(np.abs((closed + 0.5) / fps - 0.315) < 0.06)


def test_cli_output_closes_every_bilabial_of_a_held_out_slice(tmp_path):
    """Every 10th utterance (voices and sentences no fitting saw), the transcript given, at
    25 fps through ``mpeg4fa lipsync``: ≥ 95 % of the true closures are closed."""
    hits = []
    for u in UTTS[::10]:
        out = tmp_path / f"{u['name']}.fap"
        assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--fps", "25",
                     "-o", str(out)]) == 0
        seq = read_fap(out)
        closures = bilabial_segments([(p[0], p[2], p[3]) for p in u["phones"]])
        hits += list(closure_hits(seq, closures))
    assert len(hits) >= 15
    assert np.mean(hits) >= 0.95


def test_an_alignment_that_stops_early_is_retried_with_wide_beams(tmp_path):
    """pocketsphinx's default beams end this alignment at ``</s>`` after "yellow", without
    "bowl" (its /b/ never closed the lips); the aligner tries the wide beams instead and
    the CLI output closes every bilabial of the utterance."""
    u = next(u for u in UTTS if u["name"] == "us_f3_140_10")  # … the yellow bowl?
    phones = [p.phone for p in PhoneRecognizer().align(as_samples(DATA / u["file"]),
                                                       u["text"])]
    assert [p for p in phones if p != "SIL"][-6:] == ["EH", "L", "OW", "B", "OW", "L"]
    out = tmp_path / "bowl.fap"
    assert main(["lipsync", str(DATA / u["file"]), "--text", u["text"], "--fps", "30",
                 "-o", str(out)]) == 0
    closures = bilabial_segments([(p[0], p[2], p[3]) for p in u["phones"]])
    assert len(closures) == 3 and closure_hits(read_fap(out), closures).all()
