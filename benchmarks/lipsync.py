"""Lip-sync benchmark: frame-level viseme accuracy on the espeak-ng test set
(``tests/data/lipsync/``, built by ``scripts/make_lipsync_testset.py``), scored as
``shared/spec/viseme-scoring.md`` says, with an ablation of every step of the pipeline.

Run: ``.venv/bin/python benchmarks/lipsync.py [--every N] [--json] [--no-docs]``; it also
prints the per-viseme boundary shifts fitted on all voices (the tables
``RECOGNISED_SHIFT``/``ALIGNED_SHIFT`` of :mod:`mpeg4fa.speech.lipsync` are copied from it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.speech.boundaries import (  # noqa: E402
    refine_boundaries,
    shift_boundaries,
    spectral_flux,
)
from mpeg4fa.speech.coarticulation import VisemeSegment, to_visemes  # noqa: E402
from mpeg4fa.speech.lipsync import as_samples, lipsync, visemes_to_sequence  # noqa: E402
from mpeg4fa.speech.phonemes import (  # noqa: E402
    TIME_OFFSET,
    PhoneRecognizer,
    PhoneSegment,
    fill_inner_silence,
    frame_energy_db,
    quiet_to_silence,
)
from mpeg4fa.speech.streaming import StreamingLipSync  # noqa: E402
from mpeg4fa.speech.viseme_scoring import (  # noqa: E402
    SCORE_RATE,
    boundary_errors,
    dominant_visemes,
    frame_labels,
    score,
)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "lipsync"
CHUNK = 320  # 20 ms of 16 kHz audio per streaming feed


def load_set(every: int) -> list[dict]:
    truth = json.loads((DATA / "truth.json").read_text())
    utts = truth["utterances"][::every]
    for u in utts:
        u["samples"] = as_samples(DATA / u["file"])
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


def streaming_run(utts: list[dict], rec: PhoneRecognizer) -> dict:
    """Streaming at 100 fps in 20 ms chunks: accuracy of the emitted frames and latency."""
    lat_mean, lat_max, cpu = [], [], 0.0

    def predict(u: dict) -> np.ndarray:
        nonlocal cpu
        t0 = time.process_time()
        s = StreamingLipSync(fps=SCORE_RATE, recognizer=rec)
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
    """Per entered viseme, minus the mean signed boundary error of (pred, truth) label
    pairs, shrunk towards 0 as if ``prior`` extra changes had no error (seconds)."""
    sums, counts = np.zeros(15), np.zeros(15)
    for pred, truth in pairs:
        table = boundary_errors(pred, truth, entered=True)
        np.add.at(sums, table[:, 0].astype(int), table[:, 1])
        np.add.at(counts, table[:, 0].astype(int), 1)
    return -sums / (counts + prior)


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
    fitted: dict[str, list[float]] = {}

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

    def shifted_lovo(name: str, vsegs: dict[str, list[VisemeSegment]]) -> None:
        """Boundary shifts fitted on the other voices (leave one voice out), and the table
        fitted on all voices (what the library ships)."""
        pairs = {u["name"]: (segs_labels(vsegs[u["name"]], n_of(u)), u["labels"])
                 for u in utts}
        by_voice = {}
        for v in {u["voice"] for u in utts}:
            by_voice[v] = fit_shifts([pairs[u["name"]] for u in utts if u["voice"] != v])
        results[name] = evaluate(utts, lambda u: track(
            shift_boundaries(vsegs[u["name"]], by_voice[u["voice"]]), u))
        fitted[name] = [round(1000 * x, 1) for x in fit_shifts(list(pairs.values()))]
        results[name[:2] + "b + spectral boundary refinement"] = evaluate(
            utts, lambda u: track(refine_boundaries(
                shift_boundaries(vsegs[u["name"]], by_voice[u["voice"]]),
                spectral_flux(u["samples"])), u))

    plain = PhoneRecognizer(noise_removal=True, phone_lw=6.5, phone_beam=1e-48,
                            time_offset=0.0, speech_floor_db=None, align_retry=False,
                            quiet_floor_db=None, align_fillers=True)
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
                                            frame_energy_db(u["samples"]), -35.0)
              for u in utts}
    results["A4 + silence filled in loud audio"] = evaluate(
        utts, lambda u: phone_labels(filled[u["name"]], n_of(u)))
    quiet_a = {u["name"]: quiet_to_silence(filled[u["name"]], frame_energy_db(u["samples"]),
                                           -40.0) for u in utts}
    results["A5 + quiet stretches to silence"] = evaluate(
        utts, lambda u: phone_labels(quiet_a[u["name"]], n_of(u)))
    a_vsegs = {k: to_visemes(v) for k, v in quiet_a.items()}
    results["A6 + coarticulated FAP 1 track"] = evaluate(
        utts, lambda u: track(a_vsegs[u["name"]], u))
    shifted_lovo("A7 + per-viseme boundary shift (leave-one-voice-out)", a_vsegs)
    final = PhoneRecognizer()
    results["A8 lipsync(), audio only (shipped shifts)"] = evaluate(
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
    t_vsegs = {k: to_visemes(v) for k, v in quiet.items()}
    results["T5 + coarticulated FAP 1 track"] = evaluate(
        utts, lambda u: track(t_vsegs[u["name"]], u))
    shifted_lovo("T6 + per-viseme boundary shift (leave-one-voice-out)", t_vsegs)
    results["T7 lipsync(), with transcript (shipped shifts)"] = evaluate(
        utts, lambda u: dominant_visemes(lipsync(u["samples"], u["text"], fps=SCORE_RATE,
                                                 recognizer=final))[:n_of(u)])

    results["S streaming, audio only, 20 ms chunks"] = streaming_run(utts, final)
    return {"utterances": len(utts), "audio_seconds": sum(u["duration"] for u in utts),
            "voices": sorted({u["voice"] for u in utts}), "results": results,
            "fitted_shifts_ms": fitted}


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
    voices = sorted(res["A8 lipsync(), audio only (shipped shifts)"]["per_voice"])
    per_voice = _report.markdown_table(
        ["configuration", *voices],
        [[name, *(round(100 * res[name]["per_voice"][v], 1) for v in voices)]
         for name in ("A0 allphone, pocketsphinx defaults",
                      "A8 lipsync(), audio only (shipped shifts)",
                      "T0 forced alignment, pocketsphinx defaults",
                      "T7 lipsync(), with transcript (shipped shifts)")])
    return (
        f"{data['utterances']} utterances, {data['audio_seconds']:.1f} s of espeak-ng speech "
        f"(formant voices {', '.join(data['voices'])}), frames at 100 Hz. Each row adds one "
        "step to the row above it (A: audio only, T: with transcript). CPU RTF is CPU time "
        "per second of audio (single-threaded pocketsphinx). Reference plain pipeline "
        "(viseme-scoring.md): 54.5 % audio only, 78.9 % with transcript.\n\n"
        + _report.markdown_table(COLUMNS, rows(data))
        + f"\n\nStreaming latency (audio fed − end of emitted frame): mean "
        f"{s['latency_mean_ms']:.0f} ms, max {s['latency_max_ms']:.0f} ms.\n\n"
        "Accuracy per voice (%):\n\n" + per_voice + "\n\n"
        "Tried and dropped (exploratory runs on every 4th utterance, not repeated here): "
        "decoding words with the bundled trigram LM and dictionary and aligning that "
        "hypothesis, 33 % (the word decoder loses most words of these voices; CPU RTF 0.9); "
        "allphone decoding with context-dependent phones, 44 % at CPU RTF 5; phone "
        "minimum-duration smoothing (20–50 ms), no gain; moving the dominant-viseme switch "
        "±10 ms ahead of the boundary, −2 %.\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--every", type=int, default=1,
                        help="use every N-th utterance (default: all)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--no-docs", action="store_true",
                        help="do not update docs/benchmarks.md")
    parser.add_argument("--render", type=Path, metavar="JSON",
                        help="only rewrite the docs section from a saved --json output")
    args = parser.parse_args()
    if args.render:
        return render(args.render)
    data = run(args.every)
    if args.json:
        _report.emit_json(json.loads(json.dumps(data, default=lambda o: asdict(o))))
    else:
        _report.print_table("lip sync (espeak-ng set)", COLUMNS, rows(data))
        s = data["results"]["S streaming, audio only, 20 ms chunks"]
        print(f"streaming latency: mean {s['latency_mean_ms']:.0f} ms, "
              f"max {s['latency_max_ms']:.0f} ms")
        for name, shifts in data["fitted_shifts_ms"].items():
            print(f"boundary shifts fitted on all voices for {name[:2]} (ms, viseme 0..14): "
                  f"{shifts}")
    if not args.no_docs and args.every == 1:
        _report.update_section("lipsync", markdown(data))
    return 0


def render(path: Path) -> int:
    """Rewrite the docs section from a saved ``--json`` output (no re-run)."""
    _report.update_section("lipsync", markdown(json.loads(path.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
