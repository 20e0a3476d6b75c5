"""Lip sync on MBROLA diphone voices (issue 17): the audio is rendered by ``mbrola`` from
espeak-ng's ``.pho`` output, so the phone timings are exact; the voices are installed by
scripts/install-mbrola-voices.sh, which scripts/install-system-packages.sh runs. A small
held-out slice: test-set sentences (never fitted on) at speeds no fit used, driven through
``mpeg4fa lipsync``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.speech.phonemes import PhoneRecognizer, PhoneSegment
from mpeg4fa.speech.viseme_map import viseme_table
from mpeg4fa.speech.viseme_scoring import (
    bilabial_segments,
    closure_hits,
    dominant_visemes,
    frame_labels,
    score,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "benchmarks"))
import lipsync as bench  # noqa: E402
import make_lipsync_testset as testset  # noqa: E402

#: Lowest audio-only accuracy of the slice (measured 49.0, 68.5, 51.4 % with the shipped
#: pair shifts + frame classifier; plain allphone 44.1, 52.1, 51.8 %).
AUDIO_ONLY_MIN = 0.45
#: (MBROLA voice, words per minute, test-set sentence): other speeds than the voice set's.
SLICE = (("mb-us1", 135, testset.SENTENCES[0]),   # Please bring the blue map …
         ("mb-us2", 185, testset.SENTENCES[16]),  # The boy pushed the heavy box …
         ("mb-en1", 140, testset.SENTENCES[5]))   # A big gray goat kicked …


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    """The slice rendered to FLAC: ``[(path, text, phones)]``."""
    out = tmp_path_factory.mktemp("mbrola")
    items = []
    for k, (voice, wpm, text) in enumerate(SLICE):
        samples, rate, phones = testset.synth_mbrola(text, voice, wpm)
        path = out / f"{voice}_{k}.flac"
        testset.write_flac(path, samples, rate)
        items.append((path, text, phones))
    return items


def test_mbrola_rendering_keeps_the_pho_durations():
    pho = testset.subprocess.run(["espeak-ng", "-v", "mb-us3", "-s", "170", "-q", "--pho",
                                  testset.SENTENCES[3]], check=True, capture_output=True,
                                 text=True).stdout
    durations = [int(line.split()[1]) for line in pho.splitlines() if line.strip()]
    samples, rate, phones = testset.synth_mbrola(testset.SENTENCES[3], "mb-us3", 170)
    assert rate == 16000 and samples.dtype == np.int16
    # the segments tile the audio from 0 and start where the summed durations say
    assert phones[0][2] == 0.0 and phones[-1][3] == pytest.approx(len(samples) / rate, abs=1e-5)
    assert all(a[3] == b[2] for a, b in zip(phones, phones[1:], strict=False))
    starts = {round(sum(durations[:i]) / 1000, 5) for i in range(len(durations))}
    assert {p[2] for p in phones} <= starts
    assert abs(sum(durations) / 1000 - len(samples) / rate) < 0.02
    table = viseme_table("en")
    assert {table.viseme(p[0]) for p in phones} >= {0, 1, 2, 3, 4, 8, 10}  # My father thinks


def test_mbrola_voices_render_every_vowel_the_truth_names(monkeypatch):
    # espeak-ng's mb-us3 writes O2 ("along"), which the us3 database has no diphones for:
    # renamed to O, the vowel is in the audio where the truth puts it
    text = testset.TRAIN_SENTENCES[0]  # The old man walked his dog along the beach.
    samples, rate, phones = testset.synth_mbrola(text, "mb-us3", 175)
    x = samples.astype(np.float64)
    peak = np.max(np.convolve(x * x, np.ones(160) / 160, mode="valid"))
    vowels = [p for p in phones if p[0] == "AO"]
    assert [p[1] for p in vowels] == ["O", "O"]  # walked, along
    for _, _, start, end in vowels:
        inside = x[int(start * rate):int(end * rate)]
        assert np.mean(inside * inside) > peak / 100  # within 20 dB of the loudest 10 ms
    # without the renaming mbrola would have rendered silence there: the build stops
    monkeypatch.setattr(testset, "MBROLA_SUBSTITUTES", {})
    with pytest.raises(SystemExit, match="O2"):
        testset.synth_mbrola(text, "mb-us3", 175)


def test_substitute_phonemes_keeps_durations_and_pitch():
    pho = "u\t60\t0 120\nl=\t80\t50 110\nl=\t70\n_\t100\n"
    out = testset.substitute_phonemes(pho, {"u l=": "l", "O2": "O"})
    assert out == "u\t60\t0 120\nl\t80\t50 110\nl=\t70\n_\t100\n"


def test_every_mbrola_phoneme_of_the_voice_set_is_mapped():
    table = viseme_table("en")
    for name, arpa in testset.MBROLA_TO_ARPABET.items():
        assert table.viseme(arpa) in range(15), name
    with pytest.raises(SystemExit, match="not installed"):
        testset.synth_mbrola("Hello.", "mb-xx9", 160)


def test_lipsync_with_transcript_on_held_out_diphone_speech(spoken, tmp_path):
    plain = PhoneRecognizer(**bench.PLAIN)
    ours, theirs = [], []
    for path, text, phones in spoken:
        out = tmp_path / f"{path.stem}.fap"
        assert main(["lipsync", str(path), "--text", text, "--fps", "100", "-o", str(out)]) == 0
        seq = read_fap(out)
        truth = frame_labels([(p[0], p[2], p[3]) for p in phones], len(seq))
        ours.append(score(dominant_visemes(seq), truth).accuracy)
        aligned = plain.align(bench.as_samples(path), text)
        theirs.append(score(bench.phone_labels(aligned, len(seq)), truth).accuracy)
        assert all(isinstance(p, PhoneSegment) for p in aligned)
    # 75.2, 85.0, 89.8 % measured (plain forced alignment 74.8, 52.6, 51.8 %; the held-out
    # diphone voices: docs/benchmarks.md)
    assert min(ours) > 0.75
    assert np.mean(ours) >= np.mean(theirs)


def test_bilabials_close_on_diphone_speech(spoken, tmp_path):
    hits = []
    for path, text, phones in spoken:
        out = tmp_path / f"{path.stem}.fap"
        assert main(["lipsync", str(path), "--text", text, "--fps", "30", "-o", str(out)]) == 0
        hits += list(closure_hits(read_fap(out), bilabial_segments(
            [(p[0], p[2], p[3]) for p in phones])))
    assert len(hits) >= 8 and all(hits)


def test_lipsync_audio_only_on_held_out_diphone_speech(spoken, tmp_path):
    """Without the transcript (the shipped audio-only steps, frame classifier included when
    the held-out run kept it on) above plain pocketsphinx allphone decoding."""
    plain = PhoneRecognizer(**bench.PLAIN)
    ours, theirs = [], []
    for path, _, phones in spoken:
        out = tmp_path / f"{path.stem}-heard.fap"
        assert main(["lipsync", str(path), "--fps", "100", "-o", str(out)]) == 0
        seq = read_fap(out)
        truth = frame_labels([(p[0], p[2], p[3]) for p in phones], len(seq))
        ours.append(score(dominant_visemes(seq), truth).accuracy)
        heard = plain.recognize(bench.as_samples(path))
        theirs.append(score(bench.phone_labels(heard, len(seq)), truth).accuracy)
    assert min(ours) > AUDIO_ONLY_MIN
    assert np.mean(ours) > np.mean(theirs) + 0.03
