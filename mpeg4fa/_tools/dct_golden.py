"""Write the DCT golden streams of the conformance suite: ``python -m
mpeg4fa._tools.dct_golden [DIR]`` rewrites ``DIR/dct`` (sources, streams, expected values;
``DIR`` defaults to ``mpeg4fa/conformance/suite``) and replaces the DCT entries of
``DIR/manifest.json`` (other entries are kept); run it only when the profile changes. The
entries are checked by :mod:`mpeg4fa.conformance.dct`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpeg4fa._tools.dct_train import speech_like
from mpeg4fa.conformance.dct import CHECKER_MODULE, KIND, RESYNC_KIND
from mpeg4fa.conformance.runner import DEFAULT_DIR, sha256
from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba
from mpeg4fa.fap.fapfile import write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.tables import QP

SUITE = "dct"


def _talk() -> FapSequence:
    return speech_like(150, 30.0, seed=21, lips=False)


def _lips() -> FapSequence:
    return speech_like(100, 25.0, seed=22, lips=True)


def _mask_changes() -> FapSequence:
    seq = speech_like(80, 30.0, seed=23, lips=True)
    seq.mask[21:, 18:22] = False  # eyelids off mid-segment
    seq.mask[37:, 3] = False      # one lip FAP off: explicit group masks
    seq.mask[60:, 18] = True
    seq.mask[50:, 1] = False      # FAP 2 off
    return seq


def _short() -> FapSequence:
    seq = speech_like(5, 25.0, seed=24, lips=False)
    seq.mask[:, 1:] = False       # FAP 1 only, a single short segment
    return seq


def _gaps() -> FapSequence:
    seq = speech_like(60, 25.0, seed=25, lips=False)
    seq.frame_numbers[30:] += 7   # skipped frames mid-stream
    return seq


def _extremes() -> FapSequence:
    """Values at the codable limits: escapes, large DC differences, sign changes."""
    n = 40
    seq = FapSequence.empty(n, 30.0, name="extremes")
    rng = np.random.default_rng(26)
    for fap in (3, 23, 47, 48, 52, 63):
        limit = int(1860 * QP[fap - 1])
        seq.mask[:, fap - 1] = True
        seq.values[:, fap - 1] = rng.integers(-limit, limit + 1, n)
    seq.values[:, 47] = np.where(np.arange(n) % 2, 1860 * 170, -1860 * 170)
    return seq


@dataclass(frozen=True)
class GoldenCase:
    """One golden stream: its name, what it covers, its source and encoder options."""

    name: str
    covers: str
    source: Callable[[], FapSequence]
    options: dict


CASES: tuple[GoldenCase, ...] = (
    GoldenCase("dct_talk_q4", "9 high-level FAPs at 30 fps, inter segments, intra period",
               _talk, {"quant": 4, "intra_period": 64}),
    GoldenCase("dct_talk_q1", "fap_quant 1 (finest steps, many AC levels)", _talk,
               {"quant": 1, "intra_seconds": None}),
    GoldenCase("dct_talk_q31", "fap_quant 31 (coarsest steps)", _talk, {"quant": 31}),
    GoldenCase("dct_talk_q0", "fap_quant 0 (acts as 1)", _talk, {"quant": 0}),
    GoldenCase("dct_lips_q8", "jaw/lip FAPs at 25 fps, no rate-distortion choice (plain "
               "rounding)", _lips, {"quant": 8, "rd_lambda": 0.0, "rd_lambda_high": 0.0}),
    GoldenCase("dct_talk_rms", "rate control to an RMS budget (fap_quant and λ chosen)", _talk,
               {"max_rms": 40.0}),
    GoldenCase("dct_mask_changes", "masks changing mid-segment (new intra segments), "
               "explicit group masks of type 2", _mask_changes,
               {"quant": 3, "explicit_mask_type": 2}),
    GoldenCase("dct_short", "one 5-frame segment, FAP 1 only", _short, {"quant": 2}),
    GoldenCase("dct_gaps_timecodes", "skipped frames and time codes (a segment ends at a "
               "gap; its plane skips the segment's other frames and the gap)", _gaps,
               {"quant": 5, "time_codes": True}),
    GoldenCase("dct_talk_per_frame", "one plane per frame (header-only planes inside "
               "segments, padded before start codes)", _talk,
               {"quant": 4, "intra_period": 64, "plane_per_frame": True}),
    GoldenCase("dct_gaps_per_frame", "one plane per frame with skipped frames", _gaps,
               {"quant": 5, "plane_per_frame": True}),
    GoldenCase("dct_no_start_codes", "no plane start codes", _talk,
               {"quant": 6, "intra_period": 48, "start_codes": False}),
    GoldenCase("dct_extremes", "values at the codable limits: escapes, size-coded levels",
               _extremes, {"quant": 1}),
)


def make_suite(directory: Path) -> list[dict]:
    """Write every case's source, stream and expected values into ``directory/dct`` and
    return the manifest entries (paths relative to ``directory``)."""
    out = directory / SUITE
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for case in CASES:
        seq = case.source()
        seq.name = case.name
        write_fap(seq, out / f"{case.name}.fap")
        data = encode_dct_fba(seq, DctEncoderOptions(**case.options))
        (out / f"{case.name}.fba").write_bytes(data)
        write_fap(decode_fba(data).sequence, out / f"{case.name}.dec.fap", name=case.name)
        entries.append({
            "name": case.name, "kind": KIND, "checker_module": CHECKER_MODULE,
            "covers": case.covers, "source": f"{SUITE}/{case.name}.fap",
            "options": case.options, "stream": f"{SUITE}/{case.name}.fba",
            "expected": f"{SUITE}/{case.name}.dec.fap", "sha256": sha256(data)})
    entries.append(_damaged(out, "dct_talk_q4"))
    return entries


def _damaged(out: Path, name: str) -> dict:
    """``name``'s stream with bytes wiped inside its second intra period: strict decoding
    fails, resync loses that period and recovers at the third intra plane."""
    data = bytearray((out / f"{name}.fba").read_bytes())
    code = (0x000001BB).to_bytes(4, "big")
    second = data.find(code, data.find(code) + 4)
    data[second + 12:second + 40] = bytes(28)
    damaged = f"{name}_damaged"
    (out / f"{damaged}.fba").write_bytes(bytes(data))
    result = decode_fba(bytes(data), errors="resync")
    write_fap(result.sequence, out / f"{damaged}.dec.fap", name=damaged)
    return {"name": damaged, "kind": RESYNC_KIND, "checker_module": CHECKER_MODULE,
            "covers": "a damaged DCT intra segment: typed error, resync at the next intra plane",
            "stream": f"{SUITE}/{damaged}.fba", "expected": f"{SUITE}/{damaged}.dec.fap",
            "lost": len(result.lost), "sha256": sha256(bytes(data))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="write the DCT golden streams")
    parser.add_argument("directory", nargs="?", type=Path,
                        default=DEFAULT_DIR)
    args = parser.parse_args(argv)
    entries = make_suite(args.directory)
    path = args.directory / "manifest.json"
    manifest = json.loads(path.read_text()) if path.exists() else {"entries": []}
    manifest["entries"] = [e for e in manifest["entries"]
                           if e.get("kind") not in (KIND, RESYNC_KIND)] + entries
    path.write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{len(entries)} DCT entries written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
