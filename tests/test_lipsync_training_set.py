"""The lip sync's training set (scripts/make_lipsync_testset.py --set train): disjoint from
the test set, and every phoneme espeak-ng says in it has an ARPAbet name and a viseme."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mpeg4fa.speech.viseme_map import viseme_table

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import make_lipsync_testset as testset  # noqa: E402


def test_training_set_is_disjoint_from_the_test_set():
    assert not set(testset.TRAIN_SENTENCES) & set(testset.SENTENCES)
    assert not {v for _, v, _ in testset.TRAIN_VOICES} & {v for _, v, _ in testset.VOICES}
    assert len(testset.TRAIN_SENTENCES) == len(set(testset.TRAIN_SENTENCES)) == 60
    assert len({n for n, _, _ in testset.TRAIN_VOICES}) == len(testset.TRAIN_VOICES) == 10


def test_every_training_phoneme_is_mapped():
    engine = testset.Espeak()
    table = viseme_table("en")
    seen = set()
    for _, voice, wpm in testset.TRAIN_VOICES:
        for text in testset.TRAIN_SENTENCES:
            samples, events = engine.synth(text, voice, wpm)
            segs = testset.segments(events, len(samples), engine.rate)
            assert segs and samples.dtype == np.int16
            for arpa, name, start, end in segs:
                table.viseme(arpa)
                assert 0 <= start < end <= len(samples) / engine.rate + 1e-5  # 10 µs rounding
                seen.add(name)
    assert {"VR", "aI2", "@-"} <= seen  # the mnemonics only the training voices use
