"""Lip-sync benchmark: frame-level viseme accuracy on the espeak-ng test set
(``tests/data/lipsync/``, built by ``scripts/make_lipsync_testset.py``), scored as
``shared/spec/viseme-scoring.md`` says, with an ablation of every step of the pipeline.

Run: ``.venv/bin/python benchmarks/lipsync.py [--every N] [--json] [--no-docs]
[--part closure|languages]``; the bilabial-closure share and the other-language transcripts
(issue 17) have their own sections.
``--fit`` instead synthesises the training set (other espeak-ng voices and sentences,
``scripts/make_lipsync_testset.py --set train``) and fits the boundary-shift tables the
library ships (``mpeg4fa/data/lipsync/timing.json``), so the test set stays unseen.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.speech.boundaries import STEPS as TIMING_STEPS  # noqa: E402
from mpeg4fa.speech.boundaries import (  # noqa: E402
    TIMING_FILE,
    enabled_steps,
    shift_boundaries,
    timing_table,
)
from mpeg4fa.speech.boundary_model import (  # noqa: E402
    FEATURE_SETS,
    LANGUAGE_FEATURES,
    MAX_MOVE,
    AudioFeatures,
    BoundaryModel,
    boundary_features,
    boundary_model,
    fit_boundary_model,
    model_file,
    move_boundaries,
)
from mpeg4fa.speech.broad_classes import class_accuracy  # noqa: E402
from mpeg4fa.speech.coarticulation import VisemeSegment, to_visemes  # noqa: E402
from mpeg4fa.speech.frame_classifier import (  # noqa: E402
    CLASSIFIER_FILE,
    GATE,
    FrameClassifier,
    classify_frames,
    fit_frame_classifier,
    frame_features,
    segment_labels,
)
from mpeg4fa.speech.lipsync import as_samples, lipsync, visemes_to_sequence  # noqa: E402
from mpeg4fa.speech.phonemes import (  # noqa: E402
    TIME_OFFSET,
    PhoneRecognizer,
    PhoneSegment,
    fill_inner_silence,
    frame_energy_db,
    quiet_to_silence,
)
from mpeg4fa.speech.streaming import CMN_FILE, StreamingLipSync, mean_utterance_cmn  # noqa: E402
from mpeg4fa.speech.viseme_map import viseme_table  # noqa: E402
from mpeg4fa.speech.viseme_scoring import (  # noqa: E402
    CLOSED_GAP,
    SCORE_RATE,
    bilabial_segments,
    boundary_errors,
    closure_hits,
    dominant_visemes,
    frame_labels,
    score,
)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "lipsync"
PACKAGE_DATA = Path(__file__).resolve().parents[1] / "mpeg4fa" / "data" / "lipsync"
CHUNK = 320  # 20 ms of 16 kHz audio per streaming feed
#: The plain pipeline: pocketsphinx's own defaults (spectral noise removal, phone LM weight
#: 6.5, beams 1e-48, optional silences between words) and none of our steps.
PLAIN = {"noise_removal": True, "phone_lw": 6.5, "phone_beam": 1e-48, "time_offset": 0.0,
         "speech_floor_db": None, "align_retry": False, "quiet_floor_db": None,
         "align_fillers": True}


def load_set(every: int, data: Path = DATA) -> list[dict]:
    """The utterances of a set built by ``scripts/make_lipsync_testset.py``, with samples
    and 100 Hz ground-truth labels."""
    truth = json.loads((data / "truth.json").read_text())
    utts = truth["utterances"][::every]
    for u in utts:
        u["samples"] = as_samples(data / u["file"])
        n = int(np.ceil(u["duration"] * SCORE_RATE - 1e-9))
        u["labels"] = frame_labels([(p[0], p[2], p[3]) for p in u["phones"]], n)
    return utts


def shifted(segs: list[PhoneSegment], dt: float) -> list[PhoneSegment]:
    return [PhoneSegment(s.phone, max(0.0, s.start + dt), s.end + dt) for s in segs]


def phone_labels(segs: list[PhoneSegment], n: int) -> np.ndarray:
    return frame_labels([(s.phone, s.start, s.end) for s in segs], n)


def sequence_labels(seq: FapSequence, n: int) -> np.ndarray:
    return dominant_visemes(seq)[:n]


def evaluate(utts: list[dict], predict: Callable[[dict], np.ndarray]) -> dict:
    """Mean scores over ``utts`` (and per voice) of a predictor of 100 Hz labels."""
    scores, per_voice = [], {}
    cpu = 0.0
    for u in utts:
        t0 = time.process_time()
        labels = predict(u)
        cpu += time.process_time() - t0
        s = score(labels, u["labels"])
        scores.append(s)
        per_voice.setdefault(u["voice"], []).append(s.accuracy)
    audio = sum(u["duration"] for u in utts)
    keys = ("accuracy", "speech_accuracy", "speech_silence_accuracy", "boundary_error_ms",
            "boundary_bias_ms")
    out = {k: float(np.mean([getattr(s, k) for s in scores])) for k in keys}
    out["per_voice"] = {v: float(np.mean(a)) for v, a in per_voice.items()}
    out["cpu_rtf"] = cpu / audio
    return out


def streaming_run(utts: list[dict], rec: PhoneRecognizer, cmn: str | None = None) -> dict:
    """Streaming at 100 fps in 20 ms chunks: accuracy of the emitted frames and latency
    (``cmn``: the initial cepstral mean, default the fitted one)."""
    lat_mean, lat_max, cpu = [], [], 0.0

    def predict(u: dict) -> np.ndarray:
        nonlocal cpu
        t0 = time.process_time()
        s = StreamingLipSync(fps=SCORE_RATE, recognizer=rec, cmn=cmn)
        frames = []
        x = u["samples"]
        for i in range(0, len(x), CHUNK):
            frames += s.feed(x[i:i + CHUNK])
        frames += s.flush()
        cpu += time.process_time() - t0
        mean, worst = s.latency()
        lat_mean.append(mean)
        lat_max.append(worst)
        return dominant_visemes(FapSequence.from_frames(frames, SCORE_RATE))

    out = evaluate(utts, predict)
    out["cpu_rtf"] = cpu / sum(u["duration"] for u in utts)
    out["latency_mean_ms"] = float(np.mean(lat_mean) * 1000)
    out["latency_max_ms"] = float(np.max(lat_max) * 1000)
    return out


def fit_shifts(pairs: list[tuple[np.ndarray, np.ndarray]], prior: float = 5.0) -> np.ndarray:
    """Boundary shifts (s) per (viseme left, viseme entered) from (pred, truth) label pairs:
    minus the mean signed error of the matched changes, each pair's mean shrunk towards its
    entered viseme's, and that towards 0, as if ``prior`` more changes had that value."""
    table = np.concatenate([boundary_errors(p, t, pairs=True) for p, t in pairs])
    left, entered, err = table[:, 0].astype(int), table[:, 1].astype(int), table[:, 2]
    e_sum, e_n = np.zeros(15), np.zeros(15)
    np.add.at(e_sum, entered, err)
    np.add.at(e_n, entered, 1)
    by_entered = e_sum / (e_n + prior)
    p_sum, p_n = np.zeros((15, 15)), np.zeros((15, 15))
    np.add.at(p_sum, (left, entered), err)
    np.add.at(p_n, (left, entered), 1)
    return -(p_sum + prior * by_entered[None, :]) / (p_n + prior)


def truth_segments(u: dict) -> list[VisemeSegment]:
    """Ground-truth viseme segments of an utterance (neighbours with one viseme joined)."""
    table = viseme_table("en")
    out: list[VisemeSegment] = []
    for phone, _, start, end in u["phones"]:
        v = table.viseme(phone)
        if out and out[-1].viseme == v:
            out[-1] = VisemeSegment(v, out[-1].start, end)
        else:
            out.append(VisemeSegment(v, start, end))
    return out


def matched_starts(pred: list[VisemeSegment], truth: list[VisemeSegment]) -> dict[int, float]:
    """For predicted segments ``k`` whose boundary with ``k - 1`` corresponds to a true
    one (both segments matched, in order, by an edit-distance alignment of the viseme
    sequences), the true boundary time (s)."""
    a, b = [t.viseme for t in truth], [p.viseme for p in pred]
    cost = np.zeros((len(a) + 1, len(b) + 1))
    cost[:, 0] = np.arange(len(a) + 1)
    cost[0, :] = np.arange(len(b) + 1)
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost[i, j] = min(cost[i - 1, j] + 1, cost[i, j - 1] + 1,
                             cost[i - 1, j - 1] + (a[i - 1] != b[j - 1]))
    match = {}
    i, j = len(a), len(b)
    while i and j:
        if cost[i, j] == cost[i - 1, j - 1] + (a[i - 1] != b[j - 1]):
            if a[i - 1] == b[j - 1]:
                match[j - 1] = i - 1
            i, j = i - 1, j - 1
        elif cost[i, j] == cost[i - 1, j] + 1:
            i -= 1
        else:
            j -= 1
    return {k: truth[match[k]].start for k in match
            if k - 1 in match and match[k - 1] == match[k] - 1}


def fit(out_dir: Path, train_set: Path | None = None,
        enabled: dict[str, list[str]] | None = None, **model_options: int) -> int:
    """Fit the shift tables and the boundary models on a training set and write them to
    ``out_dir``: ``train_set`` (a folder with ``truth.json`` and audio in the layout of
    ``scripts/make_lipsync_testset.py``), or by default every utterance of the
    leave-one-voice-out set (formant and MBROLA voices; other sentences than the test
    set's); ``enabled`` (the steps on per kind) defaults to what the last ``--part voices``
    run kept (without one, what the package ships); ``model_options`` go to
    :func:`fit_boundary_model` (its defaults are the shipped ones). Besides each kind's
    model on its :data:`FEATURE_SETS`, the aligned kind gets one on every other feature set
    :data:`LANGUAGE_FEATURES` names (the other languages' transcripts)."""
    if train_set is not None:
        utts = load_set(1, train_set)
        source = str(train_set)
        rec = PhoneRecognizer()
        phones = {"recognised": {u["name"]: rec.recognize(u["samples"]) for u in utts},
                  "aligned": {u["name"]: rec.align(u["samples"], u["text"]) for u in utts}}
    else:
        utts = voice_set()
        source = "scripts/make_lipsync_testset.py --set voices"
        phones = decoded(utts, {"recognised": PhoneRecognizer(), "aligned": PhoneRecognizer()})
    if enabled is None:
        enabled = (json.loads(LOVO_FILE.read_text())["voices"]["enabled"]
                   if LOVO_FILE.is_file() else
                   {k: list(enabled_steps(k)) for k in ("recognised", "aligned")})
    fitted = fit_components(utts, phones, enabled, **model_options)
    if "classifier" in enabled["recognised"]:
        table, model, _ = fitted["recognised"]
        before = tuple(st for st in enabled["recognised"] if st != "classifier")
        (out_dir / CLASSIFIER_FILE.split("/")[-1]).write_bytes(fit_classifier(
            utts, phones["recognised"], before, table, model).to_bytes())
    tables, report = {}, {}
    for kind, (table, model, rep) in fitted.items():
        tables[kind] = [[round(1000 * x, 1) for x in row] for row in table]
        (out_dir / model_file(kind, FEATURE_SETS[kind]).split("/")[-1]).write_bytes(
            model.to_bytes())
        report[kind] = rep
    for features in sorted(set(LANGUAGE_FEATURES.values()) - {FEATURE_SETS["aligned"]}):
        _, model, rep = fit_kind(utts, phones["aligned"], "shift" in enabled["aligned"],
                                 feature_set=features,
                                 **{**model_options, **FEATURE_NETWORKS.get(features, {})})
        (out_dir / model_file("aligned", features).split("/")[-1]).write_bytes(
            model.to_bytes())
        report[f"aligned-{features}"] = rep
    voices = sorted({u["voice"] for u in utts})
    data = {"generator": "benchmarks/lipsync.py --fit",
            "training_set": {"utterances": len(utts), "voices": voices,
                             "sentences": len({u["text"] for u in utts}),
                             "source": source},
            "boundary_models": report,
            "enabled": enabled,
            "shrinkage_prior": 5.0,
            "layout": "shift_ms[kind][viseme left][viseme entered]; positive: later",
            "shift_ms": tables}
    text = json.dumps(data, indent=1)
    # one table row per line
    text = re.sub(r"\[\s+(-?[\d.]+(?:,\s+-?[\d.]+)*)\s+\]",
                  lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]", text)
    (out_dir / TIMING_FILE.split("/")[-1]).write_text(text + "\n")
    fit_stream_cmn(utts, out_dir, data["training_set"])
    print(f"fitted on {len(utts)} utterances ({', '.join(voices)}) → {out_dir}: {report}")
    return 0


def fit_stream_cmn(utts: list[dict], out_dir: Path, training_set: dict) -> None:
    """Write the initial cepstral mean of a stream (:func:`initial_cmn`): the mean over
    ``utts`` of each utterance's own cepstral mean."""
    cmn = mean_utterance_cmn((u["samples"] for u in utts), PhoneRecognizer())
    data = {"generator": "benchmarks/lipsync.py --fit", "training_set": training_set,
            "initial_cmn": [round(float(x), 2) for x in cmn]}
    (out_dir / CMN_FILE.split("/")[-1]).write_text(json.dumps(data, indent=1) + "\n")


def fit_components(utts: list[dict], phones: dict[str, dict[str, list[PhoneSegment]]],
                   enabled: dict[str, list[str]] | None = None, **model_options: float
                   ) -> dict[str, tuple[np.ndarray, BoundaryModel, dict]]:
    """Per kind of ``phones`` (``{kind: {utterance name: phones}}``): the pair-shift table
    (s), the boundary model fitted on the segments the steps before it leave (shifted
    unless ``enabled[kind]`` leaves the shift off), and a report of the fit."""
    return {kind: fit_kind(utts, of_kind, "shift" in (enabled or {}).get(kind, TIMING_STEPS),
                           feature_set=FEATURE_SETS[kind],
                           **{**model_options, **FEATURE_NETWORKS.get(FEATURE_SETS[kind], {})})
            for kind, of_kind in phones.items()}


def fit_kind(utts: list[dict], phones: dict[str, list[PhoneSegment]], shift: bool = True,
             network: bool = True, feature_set: str = "local",
             audio: dict[str, AudioFeatures] | None = None, **model_options: float
             ) -> tuple[np.ndarray, BoundaryModel | None, dict]:
    """The pair-shift table (s) of one kind of phones, and (if ``network``) the boundary
    model fitted on the segments after the shift (or without it, ``shift=False``) on the
    boundary feature set ``feature_set`` (``FEATURE_SETS[kind]``); ``audio``: the
    utterances' features by name, when already computed."""
    vsegs = {u["name"]: to_visemes(phones[u["name"]]) for u in utts}
    pairs = [(segs_labels(vsegs[u["name"]], len(u["labels"])), u["labels"]) for u in utts]
    table = fit_shifts(pairs)
    if not network:
        return table, None, {}
    features, targets = [], []
    for u in utts:
        moved = shift_boundaries(vsegs[u["name"]], table) if shift else vsegs[u["name"]]
        feats = audio[u["name"]] if audio else AudioFeatures.of(u["samples"])
        x, index = boundary_features(moved, feats, feature_set)
        truth = matched_starts(moved, truth_segments(u))
        for row, k in zip(x, index, strict=True):
            if k in truth and abs(truth[k] - moved[k].start) < 2 * MAX_MOVE:
                features.append(row)
                targets.append(truth[k] - moved[k].start)
    model = fit_boundary_model(np.array(features), np.array(targets), **model_options)
    err = np.abs(np.array(targets) - model.predict(np.array(features)))
    return table, model, {
        "boundaries": len(targets),
        "mean_abs_before_ms": round(1000 * float(np.mean(np.abs(targets))), 2),
        "mean_abs_after_ms": round(1000 * float(np.mean(err)), 2)}


def segs_labels(segs: list[VisemeSegment], n: int) -> np.ndarray:
    """100 Hz labels of viseme segments (frame centres, as frame_labels)."""
    labels = np.zeros(n, dtype=np.int32)
    centres = (np.arange(n) + 0.5) / SCORE_RATE
    for s in segs:
        labels[(centres >= s.start) & (centres < s.end)] = s.viseme
    return labels


def run(every: int) -> dict:
    utts = load_set(every)
    results: dict[str, dict] = {}

    def n_of(u: dict) -> int:
        return len(u["labels"])

    # trivial reference: open mouth (viseme 10) on every loud frame
    def open_mouth(u: dict) -> np.ndarray:
        e = frame_energy_db(u["samples"])[:n_of(u)]
        return np.where(e > e.max() - 35, 10, 0)
    results["open mouth on loud frames"] = evaluate(utts, open_mouth)

    def track(segs: list[VisemeSegment], u: dict) -> np.ndarray:
        return sequence_labels(visemes_to_sequence(segs, u["samples"], fps=SCORE_RATE),
                               n_of(u))

    no_colouring = replace(viseme_table("en"), vowel_colouring=frozenset())

    def timing_rows(tag: str, phones: dict[str, list[PhoneSegment]], kind: str) -> None:
        """The rows from viseme segments on: R colouring, pair shifts, refinement."""
        results[f"{tag}a + coarticulated FAP 1 track"] = evaluate(
            utts, lambda u: track(to_visemes(phones[u["name"]], no_colouring), u))
        vsegs = {k: to_visemes(v) for k, v in phones.items()}
        results[f"{tag}b + post-vocalic R keeps the vowel's viseme"] = evaluate(
            utts, lambda u: track(vsegs[u["name"]], u))
        moved = {k: shift_boundaries(v, timing_table(kind)) for k, v in vsegs.items()}
        results[f"{tag}c + viseme-pair boundary shift (fitted on the training set)"] = evaluate(
            utts, lambda u: track(moved[u["name"]], u))
        results[f"{tag}d + learned boundary model (fitted on the training set)"] = evaluate(
            utts, lambda u: track(move_boundaries(moved[u["name"]],
                                                  AudioFeatures.of(u["samples"]),
                                                  boundary_model(kind)), u))

    plain = PhoneRecognizer(**PLAIN)
    results["A0 allphone, pocketsphinx defaults"] = evaluate(
        utts, lambda u: phone_labels(plain.recognize(u["samples"]), n_of(u)))
    nonoise = PhoneRecognizer(phone_lw=6.5, phone_beam=1e-48, time_offset=0.0,
                              speech_floor_db=None, align_retry=False, quiet_floor_db=None)
    results["A1 + noise removal off"] = evaluate(
        utts, lambda u: phone_labels(nonoise.recognize(u["samples"]), n_of(u)))
    raw = PhoneRecognizer(time_offset=0.0, speech_floor_db=None, quiet_floor_db=None)
    decoded = {u["name"]: raw.recognize(u["samples"]) for u in utts}
    results["A2 + phone LM weight 0.25, beams 1e-20"] = evaluate(
        utts, lambda u: phone_labels(decoded[u["name"]], n_of(u)))
    results["A3 + frame-time offset"] = evaluate(
        utts, lambda u: phone_labels(shifted(decoded[u["name"]], TIME_OFFSET), n_of(u)))
    filled = {u["name"]: fill_inner_silence(shifted(decoded[u["name"]], TIME_OFFSET),
                                            frame_energy_db(u["samples"]), float("-inf"))
              for u in utts}
    results["A4 + every inner silence given to its neighbours"] = evaluate(
        utts, lambda u: phone_labels(filled[u["name"]], n_of(u)))
    quiet_a = {u["name"]: quiet_to_silence(filled[u["name"]], frame_energy_db(u["samples"]),
                                           -40.0) for u in utts}
    results["A5 + quiet stretches to silence"] = evaluate(
        utts, lambda u: phone_labels(quiet_a[u["name"]], n_of(u)))
    timing_rows("A6", quiet_a, "recognised")
    final = PhoneRecognizer()
    results["A7 lipsync(), audio only"] = evaluate(
        utts, lambda u: dominant_visemes(lipsync(u["samples"], fps=SCORE_RATE,
                                                 recognizer=final))[:n_of(u)])

    results["T0 forced alignment, pocketsphinx defaults"] = evaluate(
        utts, lambda u: phone_labels(plain.align(u["samples"], u["text"]), n_of(u)))
    fillers = PhoneRecognizer(time_offset=0.0, speech_floor_db=None, align_retry=False,
                              quiet_floor_db=None, align_fillers=True)
    results["T1 + noise removal off"] = evaluate(
        utts, lambda u: phone_labels(fillers.align(u["samples"], u["text"]), n_of(u)))
    nonoise_align = PhoneRecognizer(time_offset=0.0, speech_floor_db=None, align_retry=False,
                                    quiet_floor_db=None)
    results["T1b + no optional silences between words"] = evaluate(
        utts, lambda u: phone_labels(nonoise_align.align(u["samples"], u["text"]), n_of(u)))
    aligned = {u["name"]: raw.align(u["samples"], u["text"]) for u in utts}
    results["T2 + wide-beam retry"] = evaluate(
        utts, lambda u: phone_labels(aligned[u["name"]], n_of(u)))
    results["T3 + frame-time offset"] = evaluate(
        utts, lambda u: phone_labels(shifted(aligned[u["name"]], TIME_OFFSET), n_of(u)))
    quiet = {u["name"]: quiet_to_silence(shifted(aligned[u["name"]], TIME_OFFSET),
                                         frame_energy_db(u["samples"]), -40.0)
             for u in utts}
    results["T4 + quiet stretches to silence"] = evaluate(
        utts, lambda u: phone_labels(quiet[u["name"]], n_of(u)))
    timing_rows("T5", quiet, "aligned")
    results["T6 lipsync(), with transcript"] = evaluate(
        utts, lambda u: dominant_visemes(lipsync(u["samples"], u["text"], fps=SCORE_RATE,
                                                 recognizer=final))[:n_of(u)])

    results["S streaming, audio only, 20 ms chunks"] = streaming_run(utts, final)
    return {"utterances": len(utts), "audio_seconds": sum(u["duration"] for u in utts),
            "voices": sorted({u["voice"] for u in utts}), "results": results,
            "closure": closure_run(utts, final), "languages": languages_run(final)}


def closure_run(utts: list[dict], rec: PhoneRecognizer) -> dict:
    """Share of the true bilabial closures (p b m) during which the FAP output's inner-lip
    gap closes (:func:`closure_hits`), per frame rate, with and without the transcript, and
    without the guaranteed closure frame (``close_bilabials`` off)."""
    import mpeg4fa.speech.coarticulation as coart

    closures = {u["name"]: bilabial_segments([(p[0], p[2], p[3]) for p in u["phones"]])
                for u in utts}
    out: dict[str, dict] = {}

    def share(fps: float, text: bool) -> dict:
        hits, per_voice = [], {}
        for u in utts:
            seq = lipsync(u["samples"], u["text"] if text else None, fps=fps, recognizer=rec)
            h = closure_hits(seq, closures[u["name"]])
            hits += list(h)
            per_voice.setdefault(u["voice"], []).extend(h)
        return {"closures": len(hits), "closed": float(np.mean(hits)),
                "per_voice": {v: float(np.mean(h)) for v, h in per_voice.items()}}

    for fps in (25.0, 30.0, 100.0):
        out[f"with transcript, {fps:g} fps"] = share(fps, True)
    out["audio only, 30 fps"] = share(30.0, False)
    keep = coart.close_bilabials
    coart.close_bilabials = lambda track, segs, times: track
    try:
        for fps in (25.0, 30.0):
            out[f"with transcript, {fps:g} fps, no closure frame"] = share(fps, True)
    finally:
        coart.close_bilabials = keep
    return out


def closure_markdown(data: dict) -> str:
    res = data["closure"]
    voices = sorted(next(iter(res.values()))["per_voice"])
    table = _report.markdown_table(
        ["configuration", "closures", "closed %", *voices],
        [[name, r["closures"], round(100 * r["closed"], 1),
          *(round(100 * r["per_voice"][v], 1) for v in voices)] for name, r in res.items()])
    worst = min(r["closed"] for k, r in res.items()
                if k.startswith("with transcript") and "no closure" not in k)
    verdict = "met" if worst >= 0.95 else "**not met**"
    return (
        f"Target (issue 17, item 4): with the transcript ≥ 95 % of the true bilabial "
        f"closures closed — lowest over 25/30/100 fps {100 * worst:.1f} %: {verdict}.\n\n"
        f"{data['utterances']} utterances of the espeak-ng test set (espeak-ng's own phoneme "
        "timings; touching p/b/m are one closure). A closure counts as closed when some "
        "output frame whose interval overlaps it has an inner-lip gap — open_jaw (FAP 3) − "
        "lower_t_midlip (FAP 4) − raise_b_midlip (FAP 5) — of at most "
        f"{CLOSED_GAP} MNS FAPU (1/32 of the mouth–nose separation, ≈ 1 mm; our choice). "
        "*no closure frame* switches off `close_bilabials` (the frames inside each "
        "bilabial segment, or the one nearest a short one's middle, forced to viseme 1 "
        "alone).\n\n" + table + "\n")


VOICES_DATA = Path(__file__).resolve().parents[1] / ".cache" / "lipsync-voices"
#: The last leave-one-voice-out result (``--part voices``); ``--fit`` ships its steps.
LOVO_FILE = VOICES_DATA / "lovo.json"
#: Finished folds of the leave-one-voice-out run (per voice and configuration).
FOLDS_FILE = VOICES_DATA / "folds.json"
#: Leave-one-voice-out folds: voice ``i`` of the voice set is held out with its sentences
#: ``k ≡ i (mod SENTENCE_GROUPS)``; its fold is fitted on the other voices speaking the
#: other sentences, so neither the voice nor the sentences were seen by the fit.
SENTENCE_GROUPS = 4
#: Boundary networks of the leave-one-voice-out folds and of the shipped fit: 2 networks of
#: 32 units, 200 L-BFGS steps (our choice for the CPU budget of 9 folds × 2 kinds; the
#: formant-voice study in :func:`fit_boundary_model` measured 32 × 3 units 0.6 ms worse
#: than 128 × 5).
NETWORKS = {"hidden": 32, "members": 2, "max_iter": 200}
#: Per boundary feature set, fit options that differ from :data:`NETWORKS` and the fit's
#: defaults: with the ``"utterance"`` features, L2 10⁻² gained 0.5–1 point held out
#: (docs/conformance.md, lip sync); the ``"local"`` networks keep the default.
FEATURE_NETWORKS: dict[str, dict[str, float]] = {"utterance": {"l2": 1e-2}}
#: The configurations of our timing steps compared per fold (``enabled`` in timing.json
#: names the best one); a network is fitted on what the steps before it leave.
CONFIGS: dict[str, tuple[str, ...]] = {"none": (), "shift": ("shift",),
                                       "shift+network": ("shift", "network"),
                                       "network": ("network",),
                                       "shift+classifier": ("shift", "classifier"),
                                       "shift+classifier gated 0.5": ("shift", "classifier"),
                                       "shift+classifier gated 0.7": ("shift", "classifier")}
#: The frame classifier's gate (:func:`classify_frames`) per configuration (default 0: the
#: classifier decides every frame); the gate needs no fit of its own.
CONFIG_GATES = {"shift+classifier gated 0.5": 0.5, "shift+classifier gated 0.7": 0.7}


#: The frame classifier's fit (folds and shipped): every CLASSIFIER_STRIDE-th training
#: frame, CLASSIFIER_ITER L-BFGS steps (our choice for the CPU budget of 9 folds).
CLASSIFIER_STRIDE, CLASSIFIER_ITER = 2, 200


#: Configurations the leave-one-voice-out run no longer repeats (CPU budget: each is a
#: network fit per fold on a machine shared by several jobs); every one of them stayed
#: below the kept configurations of its kind on the held-out mean of the last run that had
#: them (2026-12-20, docs/conformance.md, lip sync): with transcript pair shifts + network
#: 81.5 % against network alone 81.7; audio only pair shifts + network 57.3 and network
#: alone 57.0 against pair shifts + frame classifier 61.8.
DROPPED_CONFIGS = {"aligned": {"shift+network"}, "recognised": {"shift+network", "network"}}


def kind_configs(kind: str) -> dict[str, tuple[str, ...]]:
    """The :data:`CONFIGS` compared for ``kind``: the frame classifier is audio-only; the
    :data:`DROPPED_CONFIGS` are left out."""
    return {c: st for c, st in CONFIGS.items()
            if (kind == "recognised" or "classifier" not in st)
            and c not in DROPPED_CONFIGS[kind]}


def voice_set() -> list[dict]:
    """The leave-one-voice-out set (``scripts/make_lipsync_testset.py --set voices``; built
    into the gitignored ``.cache/`` on first use, and again when the builder's revision
    changed; needs the MBROLA voices)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import make_lipsync_testset

    truth = VOICES_DATA / "truth.json"
    if not truth.is_file() or json.loads(truth.read_text())["generator"] != \
            make_lipsync_testset.VOICES_GENERATOR:
        make_lipsync_testset.build_voices(VOICES_DATA)
    return load_set(1, VOICES_DATA)


def decoding_key() -> str:
    """What the decoded phones depend on: stale when pocketsphinx, the decoding code, the
    plain settings or the voice set's truth (so its audio) change."""
    from importlib.metadata import version

    import mpeg4fa.speech.phonemes

    truth = VOICES_DATA / "truth.json"
    digest = hashlib.sha256(Path(mpeg4fa.speech.phonemes.__file__).read_bytes()
                            + json.dumps(PLAIN).encode()
                            + (truth.read_bytes() if truth.is_file() else b"")).hexdigest()
    return f"pocketsphinx {version('pocketsphinx')} {digest}"


def decoded(utts: list[dict], recognizers: dict[str, PhoneRecognizer]) -> dict[str, dict]:
    """``{decoding: {utterance: phones}}`` for ``recognizers`` ({name: recogniser}; a name
    ending in ``aligned`` aligns the transcript, else recognises), cached in the set's
    folder (the recognisers are not fitted: one decoding serves every fold)."""
    cache = VOICES_DATA / "phones.json"
    key = decoding_key()
    stored = json.loads(cache.read_text()) if cache.is_file() else {}
    if stored.get("key") != key or not set(recognizers) <= set(stored["phones"]):
        stored = {"key": key, "phones": {
            n: {u["name"]: [list(asdict(p).values()) for p in (
                r.align(u["samples"], u["text"]) if n.endswith("aligned")
                else r.recognize(u["samples"]))] for u in utts}
            for n, r in recognizers.items()}}
        cache.write_text(json.dumps(stored))
    return {n: {name: [PhoneSegment(*p) for p in segs] for name, segs in by_utt.items()}
            for n, by_utt in stored["phones"].items() if n in recognizers}


def with_steps(segs: list[VisemeSegment], steps: tuple[str, ...], audio: AudioFeatures,
               table: np.ndarray, model: BoundaryModel | None,
               classifier: FrameClassifier | None = None, gate: float = 0.0
               ) -> list[VisemeSegment]:
    """``segs`` after the timing ``steps`` (a subset of :data:`TIMING_STEPS`, in order;
    ``gate``: the classifier's)."""
    if "shift" in steps:
        segs = shift_boundaries(segs, table)
    if "network" in steps and model is not None:
        segs = move_boundaries(segs, audio, model)
    if "classifier" in steps and classifier is not None:
        segs = classify_frames(segs, audio, classifier, gate)
    return segs


def fit_classifier(utts: list[dict], phones: dict[str, list[PhoneSegment]],
                   steps: tuple[str, ...], table: np.ndarray, model: BoundaryModel | None,
                   audio: dict[str, AudioFeatures] | None = None) -> FrameClassifier:
    """The frame classifier fitted on ``utts``' recognised segments after the ``steps``
    before it (with their fitted ``table`` and ``model``) against the true visemes."""
    features, truths = [], []
    for u in utts:
        feats = audio[u["name"]] if audio else AudioFeatures.of(u["samples"])
        segs = with_steps(to_visemes(phones[u["name"]]), steps, feats, table, model)
        n = min(len(u["labels"]), (len(feats.bands) + 1) // 2)
        # every 2nd frame: neighbouring frames say nearly the same (halves the CPU)
        features.append(frame_features(segment_labels(segs, n), feats)[::CLASSIFIER_STRIDE])
        truths.append(np.asarray(u["labels"][:n])[::CLASSIFIER_STRIDE])
    return fit_frame_classifier(features, truths, max_iter=CLASSIFIER_ITER)


#: Folds run in this many processes (the machine has 2 cores; 1 runs them in order in this
#: process).
FOLD_PROCESSES = 2
#: What a fold reads (:func:`_fold_input`): the voice set, its decodings, audio features
#: and true closures, loaded once per process.
_FOLD_INPUT: dict = {}


def _fold_input() -> dict:
    """:data:`_FOLD_INPUT`, loaded on first use (from the caches :func:`voices_run` made)."""
    if not _FOLD_INPUT:
        utts = voice_set()
        plain = PhoneRecognizer(**PLAIN)
        _FOLD_INPUT.update(utts=utts, phones=decoded(utts, {
            "plain recognised": plain, "plain aligned": plain,
            "recognised": PhoneRecognizer(), "aligned": PhoneRecognizer()}), audio={
            u["name"]: AudioFeatures.of(u["samples"]) for u in utts}, closures={
            u["name"]: bilabial_segments([(p[0], p[2], p[3]) for p in u["phones"]])
            for u in utts})
    return _FOLD_INPUT


def voices_run() -> dict:
    """Leave-one-voice-out over the voice set: per held-out voice and kind (audio only /
    with transcript), plain pocketsphinx and each :data:`CONFIGS` of ours with the tables
    and networks refitted without the voice and its sentences — accuracy, boundary error
    and the bilabial closure share at 30 fps. Finished folds are kept in
    :data:`FOLDS_FILE`, so a run goes on where the last one stopped; folds run in
    :data:`FOLD_PROCESSES` processes."""
    utts = _fold_input()["utts"]  # builds the set and decodes it (cached) before any fold
    voices = list(dict.fromkeys(u["voice"] for u in utts))
    key = json.dumps([decoding_key(), NETWORKS, FEATURE_NETWORKS, FEATURE_SETS,
                      SENTENCE_GROUPS, voices])
    stored = json.loads(FOLDS_FILE.read_text()) if FOLDS_FILE.is_file() else {}
    folds = stored["folds"] if stored.get("key") == key else {}
    todo = [(i, v, folds.get(v)) for i, v in enumerate(voices)
            if not fold_done(folds.get(v, {}))]
    if FOLD_PROCESSES > 1 and len(todo) > 1:
        # spawned, not forked: a fork of a process that has run espeak-ng or pocketsphinx
        # can deadlock; each worker loads the cached set once
        from multiprocessing import get_context

        pool = get_context("spawn").Pool(FOLD_PROCESSES)
        finished = pool.imap_unordered(_run_fold, todo)
    else:
        pool, finished = None, map(_run_fold, todo)
    for voice, fold in finished:
        folds[voice] = fold
        FOLDS_FILE.write_text(json.dumps({"key": key, "folds": folds}))
        print(f"fold {voices.index(voice) + 1}/{len(voices)} {voice} "
              f"({fold['fit_cpu_s']} s CPU): " + ", ".join(
                  f"{k} {100 * r['accuracy']:.1f}" for k, r in fold["rows"].items()),
              flush=True)
    if pool is not None:
        pool.close()
        pool.join()
    folds = {v: folds[v] for v in voices}
    return {"voices": voices, "utterances": len(utts),
            "sentences": len({u["text"] for u in utts}), "folds": folds,
            "enabled": choose_steps(folds), "best": best_configs(folds)}


def fold_done(fold: dict) -> bool:
    """Whether a stored fold has every row :func:`_run_fold` makes."""
    rows = fold.get("rows", {})
    return all(f"plain {k}" in rows and all(f"{k} {c}" in rows for c in kind_configs(k))
               for k in ("recognised", "aligned"))


def _run_fold(job: tuple[int, str, dict | None]) -> tuple[str, dict]:
    """Fold ``job`` = (index, held-out voice, its stored part or None) of
    :func:`voices_run`: the voice's rows, each kind's steps refitted on the other voices
    and sentences."""
    i, voice, stored = job
    utts, phones, audio, closures = (_fold_input()[k] for k in
                                     ("utts", "phones", "audio", "closures"))

    def group(u: dict) -> int:
        return int(u["name"].rsplit("_", 1)[1]) % SENTENCE_GROUPS
    test = [u for u in utts if u["voice"] == voice and group(u) == i % SENTENCE_GROUPS]
    train = [u for u in utts if u["voice"] != voice and group(u) != i % SENTENCE_GROUPS]
    fold = stored or {
        "family": test[0]["family"], "utterances": len(test),
        "train_utterances": len(train), "train_voices": len({u["voice"] for u in train}),
        "rows": {}}
    rows = fold["rows"]
    t0 = time.process_time()
    for kind in ("recognised", "aligned"):
        if f"plain {kind}" not in rows:
            rows[f"plain {kind}"] = evaluate(test, lambda u, k=kind: phone_labels(
                phones[f"plain {k}"][u["name"]], len(u["labels"])))
        fitted: dict[tuple[bool, bool], tuple] = {}  # by (shift, network)
        classifiers: dict[tuple[str, ...], FrameClassifier] = {}
        for config, steps in kind_configs(kind).items():
            if f"{kind} {config}" in rows:
                continue
            fkey = ("shift" in steps, "network" in steps)
            if fkey not in fitted:
                fitted[fkey] = fit_kind(train, phones[kind], *fkey, audio=audio,
                                        feature_set=FEATURE_SETS[kind],
                                        **NETWORKS, **FEATURE_NETWORKS.get(FEATURE_SETS[kind], {}))
            table, model, _ = fitted[fkey]
            before = tuple(st for st in steps if st != "classifier")
            if "classifier" in steps and before not in classifiers:
                classifiers[before] = fit_classifier(train, phones[kind], before, table,
                                                     model, audio)
            segs = {u["name"]: with_steps(to_visemes(phones[kind][u["name"]]), steps,
                                          audio[u["name"]], table, model,
                                          classifiers.get(before), CONFIG_GATES.get(config, 0.0))
                    for u in test}
            row = evaluate(test, lambda u, sg=segs: sequence_labels(
                visemes_to_sequence(sg[u["name"]], u["samples"], fps=SCORE_RATE),
                len(u["labels"])))
            hits = np.concatenate([closure_hits(visemes_to_sequence(
                segs[u["name"]], u["samples"], fps=30.0), closures[u["name"]])
                for u in test])
            row["closures"], row["closed"] = int(hits.size), float(np.mean(hits))
            rows[f"{kind} {config}"] = row
    fold["fit_cpu_s"] = round(fold.get("fit_cpu_s", 0.0) + time.process_time() - t0, 1)
    return voice, fold


def best_configs(folds: dict) -> dict[str, str]:
    """Per kind, the :data:`CONFIGS` with the best held-out accuracy averaged over the
    voices."""
    return {kind: max(kind_configs(kind), key=lambda c, k=kind: float(np.mean(
        [f["rows"][f"{k} {c}"]["accuracy"] for f in folds.values()])))
        for kind in ("recognised", "aligned")}


def choose_steps(folds: dict) -> dict[str, list[str]]:
    """Per kind, the timing steps kept on: those of :func:`best_configs` (a gated
    classifier's gate is :data:`~mpeg4fa.speech.frame_classifier.GATE`)."""
    return {kind: list(CONFIGS[c]) for kind, c in best_configs(folds).items()}


def shipped_run(every: int = 2) -> dict:
    """The shipped lip sync (the package's tables, networks and enabled steps) on every
    ``every``-th utterance of the committed formant test set (voices and sentences outside
    the voice set): accuracy per voice with the transcript and audio only, and streaming
    (latency, CPU RTF)."""
    utts = load_set(every)
    rec = PhoneRecognizer()
    out = {"utterances": len(utts), "enabled": {k: list(enabled_steps(k))
                                                for k in ("recognised", "aligned")}}
    for key, text in (("with_transcript", True), ("audio_only", False)):
        out[key] = evaluate(utts, lambda u, t=text: dominant_visemes(lipsync(
            u["samples"], u["text"] if t else None, fps=SCORE_RATE,
            recognizer=rec))[:len(u["labels"])])
    out["streaming"] = streaming_run(utts, rec)
    out["streaming_model_cmn"] = streaming_run(utts, rec, cmn=model_cmn(rec))
    return out


def model_cmn(rec: PhoneRecognizer) -> str:
    """The acoustic model's own initial cepstral mean (streams started from it before the
    fitted :func:`initial_cmn`)."""
    dec = rec.new_phone_decoder()  # a reused decoder is reset to the model's mean
    cmn = dec.get_cmn()
    rec.release_phone_decoder(dec)
    return cmn


def shipped_markdown(res: dict) -> str:
    s = res["streaming"]
    rows = [[name, round(100 * r["accuracy"], 1), round(r["boundary_error_ms"], 1),
             round(r["cpu_rtf"], 3), *(round(100 * a, 1) for _, a in sorted(
                 r["per_voice"].items()))]
            for name, r in (("with transcript", res["with_transcript"]),
                            ("audio only", res["audio_only"]),
                            ("streaming, audio only, 20 ms chunks", s),
                            *((("streaming, the model's initial cepstral mean",
                                res["streaming_model_cmn"]),) if "streaming_model_cmn" in res
                              else ()))]
    voices = sorted(res["with_transcript"]["per_voice"])
    return (
        "The shipped fit (every voice of the voice set, enabled steps "
        f"{res['enabled']}) on the committed formant test set (`tests/data/lipsync`, every "
        f"2nd utterance: {res['utterances']}; its 4 voices and 20 sentences are outside the "
        "voice set). Streaming latency: mean "
        f"{s['latency_mean_ms']:.0f} ms, max {s['latency_max_ms']:.0f} ms (target ≤ 200 ms: "
        f"{'met' if s['latency_max_ms'] <= 200 else '**not met**'}); CPU RTF ≤ 0.2: "
        f"{'met' if max(r[3] for r in rows) <= 0.2 else '**not met**'}.\n\n"
        + _report.markdown_table(["configuration", "accuracy %", "boundary err ms", "CPU RTF",
                                  *voices], rows) + "\n")


def voices_markdown(data: dict) -> str:
    """Per held-out voice and per family: the plain pipeline and each timing step."""
    res = data["voices"]
    folds = res["folds"]
    steps = {"none": "no fitted step", "shift": "pair shifts",
             "shift+network": "pair shifts + network", "network": "network (no shift)",
             "shift+classifier": "pair shifts + frame classifier",
             **{c: f"pair shifts + frame classifier where its probability ≥ {g:g}"
                for c, g in CONFIG_GATES.items()}}
    names = {}
    for kind, tag, plain in (("aligned", "with transcript", "plain forced alignment"),
                             ("recognised", "audio only", "plain allphone")):
        names[f"plain {kind}"] = f"{plain} (pocketsphinx defaults)"
        names |= {f"{kind} {c}": f"{tag}, {steps[c]}" for c in kind_configs(kind)}
    voices = list(folds)

    def cell(voice: str, row: str) -> str:
        r = folds[voice]["rows"][row]
        return f"{100 * r['accuracy']:.1f}"

    def family_mean(family: str, row: str, key: str) -> float:
        return float(np.mean([f["rows"][row][key] for f in folds.values()
                              if family in ("all", f["family"])]))
    families = _report.markdown_table(
        ["configuration", *(f"{fam} %" for fam in ("formant", "diphone", "all")),
         "boundary err ms (all)", "bilabials closed % (all)"],
        [[label, *(round(100 * family_mean(fam, row, "accuracy"), 1)
                   for fam in ("formant", "diphone", "all")),
          round(family_mean("all", row, "boundary_error_ms"), 1),
          round(100 * family_mean("all", row, "closed"), 1) if "closed" in folds[
              voices[0]]["rows"][row] else "–"]
         for row, label in names.items()])
    enabled = res["enabled"]
    shipped = {k: f"{k} " + res.get("best", {}).get(k, next(
        c for c, st in CONFIGS.items() if list(st) == enabled[k])) for k in enabled}

    def worst(row: str, key: str = "accuracy") -> float:
        return min(f["rows"][row][key] for f in folds.values())

    def verdict(ok: bool) -> str:
        return "met" if ok else "**not met**"
    text, audio = shipped["aligned"], shipped["recognised"]
    below_plain = [v for v in voices if folds[v]["rows"][text]["accuracy"]
                   < folds[v]["rows"]["plain aligned"]["accuracy"]]
    worst_family = {fam: min(f["rows"][audio]["accuracy"] for f in folds.values()
                             if f["family"] == fam) for fam in ("formant", "diphone")}
    targets = _report.markdown_table(
        ["target (issue 17, held-out voices)", "measured (shipped steps)", "verdict"],
        [["with transcript ≥ 90 % on every voice",
          f"lowest {100 * worst(text):.1f} %", verdict(worst(text) >= 0.9)],
         ["with transcript never below plain forced alignment",
          f"below on {len(below_plain)} of {len(voices)} voices"
          + (f" ({', '.join(below_plain)})" if below_plain else ""), verdict(not below_plain)],
         ["audio only ≥ 70 % on every diphone voice",
          f"lowest {100 * worst_family['diphone']:.1f} %",
          verdict(worst_family["diphone"] >= 0.7)],
         ["audio only ≥ 55 % on every formant voice",
          f"lowest {100 * worst_family['formant']:.1f} %",
          verdict(worst_family["formant"] >= 0.55)],
         ["boundary error with the transcript ≤ 15 ms",
          f"mean {family_mean('all', text, 'boundary_error_ms'):.1f} ms, worst voice "
          f"{max(f['rows'][text]['boundary_error_ms'] for f in folds.values()):.1f} ms",
          verdict(max(f["rows"][text]["boundary_error_ms"] for f in folds.values()) <= 15)],
         ["bilabials closed with the transcript ≥ 95 % (item 4)",
          f"lowest voice {100 * worst(text, 'closed'):.1f} %",
          verdict(worst(text, "closed") >= 0.95)]])
    per_voice = _report.markdown_table(
        ["configuration", *(f"{v} ({folds[v]['family'][0]})" for v in voices)],
        [[label, *(cell(v, row) for v in voices)] for row, label in names.items()]
        + [[f"{names[text]}: boundary err ms",
            *(round(folds[v]["rows"][text]["boundary_error_ms"], 1) for v in voices)],
           [f"{names[text]}: bilabials closed % (of n)",
            *(f"{100 * folds[v]['rows'][text]['closed']:.0f} "
              f"({folds[v]['rows'][text]['closures']})" for v in voices)],
           [f"{names[audio]}: bilabials closed %",
            *(round(100 * folds[v]["rows"][audio]["closed"]) for v in voices)]])
    first = folds[voices[0]]
    return (
        f"Leave-one-voice-out (issue 17, items 1, 2, 4): {len(voices)} voices — "
        f"{sum(f['family'] == 'formant' for f in folds.values())} espeak-ng formant voices "
        f"(f) and {sum(f['family'] == 'diphone' for f in folds.values())} MBROLA diphone "
        "voices (d), audio rendered by `mbrola` from espeak-ng's `.pho` output so the "
        "phone timings are exact (`scripts/install-mbrola-voices.sh`, "
        "`scripts/make_lipsync_testset.py --set voices`; the voices and the audio are not "
        f"committed) — each speaking the {res['sentences']} training sentences. Fold *v* "
        f"holds out voice *v* with a quarter of the sentences ({first['utterances']} "
        f"utterances) and refits every fitted step (pair-shift tables, boundary networks, "
        "frame classifier) "
        f"on the other voices speaking the other sentences ({first['train_utterances']} "
        f"utterances of {first['train_voices']} voices); the numbers are on the held-out "
        "voice and sentences only. *No fitted step* is our decoding (phone LM weight, "
        "beams, frame offset, silences, R colouring, FAP 1 track) without the fitted "
        "corrections; the decoder settings are fixed, not fitted. The networks read the "
        f"boundary features {FEATURE_SETS['aligned']!r} with the transcript and "
        f"{FEATURE_SETS['recognised']!r} audio only (`FEATURE_SETS`; fit options per "
        f"feature set {json.dumps(FEATURE_NETWORKS)}); a *gated* classifier changes only "
        "the frames where its own probability reaches the gate. Shipped steps "
        f"(`enabled` in `mpeg4fa/data/lipsync/timing.json`, the configuration with the best "
        f"mean held-out accuracy): with transcript *{names[text]}*, audio only "
        f"*{names[audio]}*. Bilabials closed: share of the true p/b/m "
        "closures during which the 30 fps FAP output's lips close (as in the closure "
        "section).\n\n"
        + targets + "\n\nAccuracy per held-out voice (%):\n\n" + per_voice
        + "\n\nPer family (mean over the family's voices):\n\n" + families + "\n\n"
        "Why the pair shifts help one family and hurt the other: the two families' truths "
        "put the same acoustic boundaries a few ms apart (espeak-ng's phoneme events for "
        "the formant voices, the `.pho` durations mbrola renders for the diphone voices). "
        "An exploratory probe (forced alignment alone, 15 utterances per voice, not "
        "repeated here): the +7.8 ms frame-time offset, measured on the formant test set "
        "before issue 17, gives 80.5 % on en-us+m1 (77.1 % without) but 75.8 % on mb-us1 "
        "(83.3 % without); spectral noise removal and optional silences changed either by "
        "< 1 point on mb-us1. A table fitted on both families lands between the two "
        "conventions; the network, which sees the audio around each boundary, recovers "
        "most of it on both.\n\n"
        "Not repeated by this run (`DROPPED_CONFIGS`: a network fit per fold each, and each "
        "below the kept configuration of its kind in the last full run, 2026-12-20, before "
        "the complete-alignment fix): with transcript pair shifts + network 81.5 % (network "
        "alone 81.7); audio only pair shifts + network 57.3 and network alone 57.0 (pair "
        "shifts + frame classifier 61.8). The gated classifier rows trade one family for "
        "the other (a voice's family is not known at run time), so the gate stays off "
        f"(`GATE` = {GATE:g}).\n\n" + audio_only_notes()
        + ("\n" + shipped_markdown(data["shipped"]) if "shipped" in data else ""))


def audio_only_notes() -> str:
    """What was tried for audio-only decoding in issue 17 and left off (exploratory runs,
    not repeated by the benchmark)."""
    return (
        "Audio only, tried and left off (exploratory, no fitted step, on tuning utterances "
        "outside the voice set's sentences: every 2nd utterance of the committed formant "
        "test set, and the four MBROLA voices speaking its 20 sentences at other speeds; "
        "formant / diphone points against 50.3 / 57.3 %): pocketsphinx's allphone search "
        "takes its phone insertion penalty from `wip` (`pip` and `silprob` change nothing "
        "there) — `wip` 0.1–4 instead of 0.65, −1.1 … 0 / −0.4 … +0.2; `topn` 8 instead "
        "of 4, +0.5 / +0.5; a vocal-tract-length warp chosen per utterance by the decoder's "
        "score among 0.88, 1.0 and 1.12, −2.3 / +0.3 (0.88 alone −2.3 / +0.2, 1.12 alone "
        "−2.3 / −1.1); offline live cepstral-mean normalisation started from the voice "
        "set's mean instead of each utterance's own batch mean, +1.4 / −1.7 (a stream has "
        "no batch mean: there it pays, below); a frame-wise majority vote of three or five "
        "of these decodings, +0.3 … +0.4 / +0.3 … +0.8 at 3–5 times the CPU.\n")


LANGUAGES_DATA = DATA.parent / "lipsync-languages"


def languages_run(rec: PhoneRecognizer, tune: Path | None = None) -> dict:
    """Per language, on the held-out test sentences (``tests/data/lipsync-languages``) and
    the tuning sentences (``tune``, or synthesised into a temporary folder by
    ``scripts/make_lipsync_testset.py --set languages-tune``): viseme accuracy with the
    transcript (Mandarin: characters and pinyin), the English recogniser alone, the
    broad-class fallback (:mod:`mpeg4fa.speech.broad_classes`), the bilabial closure share,
    and the espeak-ng phonemes that lose most frames with the transcript."""
    if tune is None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
        from make_lipsync_testset import build_languages

        with tempfile.TemporaryDirectory(prefix="lipsync-tune-") as tmp:
            build_languages(Path(tmp), "tune")
            tuned = _languages_of(load_set(1, Path(tmp)), rec)
    else:
        tuned = _languages_of(load_set(1, tune), rec)
    return {"test": _languages_of(load_set(1, LANGUAGES_DATA), rec), "tune": tuned}


def _languages_of(utts: list[dict], rec: PhoneRecognizer) -> dict:
    out = {}
    for language in sorted({u["language"] for u in utts}):
        subset = [u for u in utts if u["language"] == language]
        seqs = {u["name"]: lipsync(u["samples"], u["text"], fps=SCORE_RATE,
                                   language=language, recognizer=rec) for u in subset}
        r: dict = {"utterances": len(subset), "with_transcript": evaluate(
            subset, lambda u, seqs=seqs: dominant_visemes(seqs[u["name"]])[:len(u["labels"])])}
        if all("pinyin" in u for u in subset):
            r["with_pinyin"] = evaluate(subset, lambda u, lang=language: dominant_visemes(
                lipsync(u["samples"], u["pinyin"], fps=SCORE_RATE, language=lang,
                        recognizer=rec))[:len(u["labels"])])
        r["audio_only"] = evaluate(subset, lambda u: dominant_visemes(
            lipsync(u["samples"], fps=SCORE_RATE, recognizer=rec))[:len(u["labels"])])
        broad = {u["name"]: dominant_visemes(lipsync(
            u["samples"], fps=SCORE_RATE, language=language, recognizer=rec))
            for u in subset}
        r["broad_classes"] = float(np.mean([class_accuracy(broad[u["name"]], u["labels"])
                                            for u in subset]))
        # baseline: the same speech/silence decisions, an open mouth on every speech frame
        r["broad_open_baseline"] = float(np.mean([class_accuracy(
            np.where(broad[u["name"]] == 0, 0, 10), u["labels"]) for u in subset]))
        r["broad_speech_silence"] = evaluate(
            subset, lambda u, broad=broad: broad[u["name"]][:len(u["labels"])]
        )["speech_silence_accuracy"]
        hits = np.concatenate([closure_hits(seqs[u["name"]], bilabial_segments(
            [(p[0], p[2], p[3]) for p in u["phones"]])) for u in subset])
        r["closures"] = int(hits.size)
        r["closed"] = float(np.mean(hits)) if hits.size else 0.0
        r["lost_frames"] = _lost_frames(subset, seqs)
        out[language] = r
    return out


def _lost_frames(utts: list[dict], seqs: dict[str, FapSequence], top: int = 6) -> dict:
    """espeak-ng phoneme → frames labelled wrong with the transcript (the largest ``top``)."""
    lost: dict[str, int] = {}
    for u in utts:
        pred = dominant_visemes(seqs[u["name"]])[:len(u["labels"])]
        for _, name, start, end in u["phones"]:
            i, j = round(start * SCORE_RATE), min(round(end * SCORE_RATE), len(pred))
            lost[name] = lost.get(name, 0) + int(np.sum(pred[i:j] != u["labels"][i:j]))
    return dict(sorted(lost.items(), key=lambda kv: -kv[1])[:top])


def languages_markdown(data: dict) -> str:
    res = data["languages"]

    def row(lang: str, r: dict) -> list[object]:
        text = r["with_transcript"]["accuracy"]
        pinyin = r.get("with_pinyin", {}).get("accuracy")
        worst = min(text, pinyin if pinyin is not None else text)
        return [lang, r["utterances"], round(100 * text, 1),
                round(100 * pinyin, 1) if pinyin is not None else "",
                "met" if worst >= 0.8 else "**not met**",
                round(r["with_transcript"]["boundary_error_ms"], 1),
                round(100 * r["audio_only"]["accuracy"], 1),
                round(100 * r["broad_classes"], 1), round(100 * r["broad_open_baseline"], 1),
                round(100 * r["broad_speech_silence"], 1),
                f"{100 * r['closed']:.1f} ({r['closures']})"]

    columns = ["language", "utterances", "with transcript %", "with pinyin %",
               "verdict (≥ 80 %)", "boundary err ms", "audio only, visemes %",
               "audio only, broad classes %", "open-mouth baseline, broad classes %",
               "audio only, speech/silence %",
               "bilabials closed %"]
    test = _report.markdown_table(columns, [row(k, r) for k, r in res["test"].items()])
    tune = _report.markdown_table(columns, [row(k, r) for k, r in res["tune"].items()])
    lost = _report.markdown_table(
        ["language", "espeak-ng phonemes losing most frames, test sentences (frames)"],
        [[k, ", ".join(f"`{p}` {n}".replace("|", "\\|") for p, n in r["lost_frames"].items())]
         for k, r in res["test"].items()])
    return (
        "Transcripts in other languages (issue 17, item 3): espeak-ng's phonemiser (Mandarin "
        "characters: voice `cmn-latn-pinyin`; pinyin: our table), the nearest en-us model "
        "phones (docs/lipsync-languages.md), forced alignment with the English model. "
        "Truth: espeak-ng's formant voice of the language at 160 wpm and its phoneme events "
        "(`scripts/make_lipsync_testset.py`). The language tables were adjusted on the "
        "**tuning** sentences (6 per language, synthesised on the fly); the **test** "
        "sentences (`tests/data/lipsync-languages`, 8 per language) were scored once before "
        "the last change (French r aligned as L, chosen on the tuning sentences; French "
        "78.2 % then) and not otherwise looked at. "
        "Nothing is fitted on either: the timing tables and networks are the English ones. "
        "*Audio only, visemes*: the English recogniser's visemes; *broad classes*: the "
        "language-independent fallback `lipsync(..., language=X)` without a transcript "
        "gives, scored as silence / closed / open / rounded / spread (docs/lipsync-"
        "languages.md); *open-mouth baseline*: the fallback's speech/silence with an open "
        "mouth on every speech frame.\n\n**Test sentences**\n\n" + test
        + "\n\n**Tuning sentences**\n\n" + tune + "\n\n" + lost + "\n")


COLUMNS = ["configuration", "accuracy %", "speech frames %", "speech/silence %",
           "boundary err ms", "bias ms", "CPU RTF"]


def rows(data: dict) -> list[list[object]]:
    out = []
    for name, r in data["results"].items():
        out.append([name, round(100 * r["accuracy"], 1), round(100 * r["speech_accuracy"], 1),
                    round(100 * r["speech_silence_accuracy"], 1),
                    round(r["boundary_error_ms"], 1), round(r["boundary_bias_ms"], 1),
                    round(r["cpu_rtf"], 3)])
    return out


def markdown(data: dict) -> str:
    res = data["results"]
    s = res["S streaming, audio only, 20 ms chunks"]
    voices = sorted(res["A7 lipsync(), audio only"]["per_voice"])
    per_voice = _report.markdown_table(
        ["configuration", *voices],
        [[name, *(round(100 * res[name]["per_voice"][v], 1) for v in voices)]
         for name in ("A0 allphone, pocketsphinx defaults",
                      "A7 lipsync(), audio only",
                      "T0 forced alignment, pocketsphinx defaults",
                      "T6 lipsync(), with transcript")])
    audio, text = res["A7 lipsync(), audio only"], res["T6 lipsync(), with transcript"]
    plain = res["A0 allphone, pocketsphinx defaults"]["accuracy"]

    def verdict(ok: bool) -> str:
        return "met" if ok else "**not met**"
    targets = _report.markdown_table(
        ["target (issue 8)", "measured", "verdict"],
        [["audio only ≥ 70 %", f"{100 * audio['accuracy']:.1f} %",
          verdict(audio["accuracy"] >= 0.7)],
         ["with transcript ≥ 90 %", f"{100 * text['accuracy']:.1f} %",
          verdict(text["accuracy"] >= 0.9)],
         ["CPU RTF ≤ 0.2 (offline / streaming)",
          f"{audio['cpu_rtf']:.3f}, {text['cpu_rtf']:.3f} / {s['cpu_rtf']:.3f}",
          verdict(max(audio["cpu_rtf"], text["cpu_rtf"], s["cpu_rtf"]) <= 0.2)],
         ["streaming latency ≤ 200 ms", f"mean {s['latency_mean_ms']:.0f} ms, max "
          f"{s['latency_max_ms']:.0f} ms", verdict(s["latency_max_ms"] <= 200)]])
    return (
        targets + "\n\n"
        "Audio only, the bundled en-us acoustic model recognises espeak-ng's formant voices "
        f"poorly (plain allphone: {100 * plain:.1f} % here; viseme-scoring.md measured 41 % "
        "on formant "
        "voices and 63 % on MBROLA voices, which Debian ships outside `main`); every step "
        "below together lifts it to the figure above, short of the target.\n\n"
        f"{data['utterances']} utterances, {data['audio_seconds']:.1f} s of espeak-ng speech "
        f"(formant voices {', '.join(data['voices'])}), frames at 100 Hz. Each row adds one "
        "step to the row above it (A: audio only, T: with transcript). CPU RTF is CPU time "
        "per second of audio (single-threaded pocketsphinx). Reference plain pipeline "
        "(viseme-scoring.md): 54.5 % audio only, 78.9 % with transcript.\n\n"
        + _report.markdown_table(COLUMNS, rows(data))
        + f"\n\nStreaming latency (audio fed − end of emitted frame): mean "
        f"{s['latency_mean_ms']:.0f} ms, max {s['latency_max_ms']:.0f} ms.\n\n"
        "Accuracy per voice (%):\n\n" + per_voice + "\n\n"
        "The rows marked *fitted on the training set* use the tables and networks in "
        "`mpeg4fa/data/lipsync/`, fitted by `benchmarks/lipsync.py --fit` on the voice set "
        "(540 utterances: 60 other sentences × 5 other espeak-ng formant voices and 4 MBROLA "
        "voices); nothing is fitted on this test set. `lipsync()` applies only the steps "
        "the leave-one-voice-out run kept on (section lipsync-voices).\n\n"
        "Tried and dropped (exploratory runs on every 2nd or 4th utterance, not repeated "
        "here): decoding words with the bundled trigram LM and dictionary and aligning that "
        "hypothesis, 44–45 % (the word decoder loses most words of these voices, e.g. "
        "*Please bring the blue map…* → *the ring the two*; CPU RTF 0.3–0.9); allphone "
        "decoding with context-dependent phones, 44 % at CPU RTF 5; vocal-tract-length "
        "warping of the front end (inverse linear, 0.8–1.2), +0.7 points at best (1.1) and no "
        "voice gains more than 3; alignment at 200 frames/s (5 ms), +0.3; phone LM weight "
        "0.1–1, within ±2; re-aligning the recognised phone string with the triphone aligner, "
        "+1.2 at CPU RTF 0.25; a recognised-phone → viseme remap fitted on the training "
        "set's confusions, +0.7; live cepstral-mean normalisation carried over from earlier "
        "utterances, +2 to +3 — a session-level mean helps these short clips, but it makes "
        "a file's result depend on what was decoded before, so each utterance keeps its "
        "own batch mean (with the model's initial mean instead, −8); "
        "a linear model instead of the networks for the boundary offsets, "
        "85 % instead of 89–91 % with the transcript; phone minimum-duration smoothing "
        "(20–50 ms), no gain; moving the dominant-viseme switch ±10 ms ahead of the "
        "boundary, −2 %. Forcing the aligner onto espeak-ng's own phone sequence (an oracle "
        "for the pronunciation) gave 85.7 % before the learned boundary model: the aligner's "
        "timing, not the dictionary, was the limit with the transcript.\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--every", type=int, default=1,
                        help="use every N-th utterance (default: all)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--no-docs", action="store_true",
                        help="do not update docs/benchmarks.md")
    parser.add_argument("--render", type=Path, metavar="JSON",
                        help="only rewrite the docs section from a saved --json output")
    parser.add_argument("--part", choices=("all", "closure", "languages", "voices"),
                        default="all",
                        help="run only one part (its own docs section): closure = bilabial "
                             "lip closure, languages = other-language transcripts, voices = "
                             "leave-one-voice-out over formant and MBROLA voices (writes "
                             "the steps it keeps on to .cache/lipsync-voices/lovo.json for "
                             "--fit; default: all)")
    parser.add_argument("--tune-set", type=Path, metavar="DIR",
                        help="with --part languages: the tuning sentences already built by "
                             "scripts/make_lipsync_testset.py --set languages-tune -o DIR")
    parser.add_argument("--fit", action="store_true",
                        help="fit the boundary-shift tables and boundary models on the "
                             "training set and write them to mpeg4fa/data/lipsync/ "
                             "(no benchmark)")
    parser.add_argument("--train-set", type=Path, metavar="DIR",
                        help="with --fit: a labelled set (truth.json + audio) instead of "
                             "the synthesised espeak-ng training set")
    parser.add_argument("--out", type=Path, default=PACKAGE_DATA, metavar="DIR",
                        help="with --fit: where to write the fitted files "
                             "(default: mpeg4fa/data/lipsync/)")
    args = parser.parse_args()
    if args.render:
        return render(args.render)
    if args.fit:
        return fit(args.out, args.train_set, **NETWORKS)
    if args.part == "closure":
        utts = load_set(args.every)
        data = {"utterances": len(utts), "closure": closure_run(utts, PhoneRecognizer())}
        if args.json:
            _report.emit_json(data)
        else:
            print(closure_markdown(data))
        if not args.no_docs and args.every == 1:
            _report.update_section("lipsync-closure", closure_markdown(data))
        return 0
    if args.part == "voices":
        data = {"voices": voices_run()}
        LOVO_FILE.write_text(json.dumps(data, indent=1) + "\n")
        if any(data["voices"]["enabled"][k] == list(enabled_steps(k))
               for k in ("recognised", "aligned")):
            # the package ships what this run chose for a kind (after --fit): measure the
            # package as shipped (its table names the steps each kind ships)
            data["shipped"] = shipped_run()
            LOVO_FILE.write_text(json.dumps(data, indent=1) + "\n")
        return emit_part(args, data, "lipsync-voices", voices_markdown)
    if args.part == "languages":
        return emit_part(args, {"languages": languages_run(PhoneRecognizer(), args.tune_set)},
                         "lipsync-languages", languages_markdown)
    data = run(args.every)
    if args.json:
        _report.emit_json(json.loads(json.dumps(data, default=lambda o: asdict(o))))
    else:
        _report.print_table("lip sync (espeak-ng set)", COLUMNS, rows(data))
        s = data["results"]["S streaming, audio only, 20 ms chunks"]
        print(f"streaming latency: mean {s['latency_mean_ms']:.0f} ms, "
              f"max {s['latency_max_ms']:.0f} ms")
    if not args.no_docs and args.every == 1:
        _report.update_section("lipsync", markdown(data))
        _report.update_section("lipsync-closure", closure_markdown(data))
        _report.update_section("lipsync-languages", languages_markdown(data))
    return 0


def emit_part(args: argparse.Namespace, data: dict, section: str,
              to_markdown: Callable[[dict], str]) -> int:
    """Print one part's result (JSON or Markdown) and rewrite its docs section."""
    if args.json:
        _report.emit_json(data)
    else:
        print(to_markdown(data))
    if not args.no_docs:
        _report.update_section(section, to_markdown(data))
    return 0


def render(path: Path) -> int:
    """Rewrite the docs section from a saved ``--json`` output (no re-run)."""
    data = json.loads(path.read_text())
    if "voices" in data and "results" not in data:  # --part voices (lovo.json)
        _report.update_section("lipsync-voices", voices_markdown(data))
        return 0
    _report.update_section("lipsync", markdown(data))
    if "closure" in data:
        _report.update_section("lipsync-closure", closure_markdown(data))
        _report.update_section("lipsync-languages", languages_markdown(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
