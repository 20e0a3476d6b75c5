"""Regenerate the codec's golden conformance suite (sources, streams, expected outputs,
manifest) in ``mpeg4fa/conformance/suite/``, the package data ``mpeg4fa conformance`` runs.

Run ``.venv/bin/python -m mpeg4fa._tools.fba_golden`` in a checkout. The sources are
deterministic synthetic sequences written there as ``sources/*.fap`` plus real third-party
sequences copied into ``sources/third_party/`` (each folder with its SOURCE.md). Every
stream is what our encoder makes from its source with the entry's options; every expected
file is what our decoder must produce from the stream (the encoder's closed-loop
reconstruction). Running this again must leave every file unchanged; ``mpeg4fa conformance``
checks that the installed library still agrees.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict

import numpy as np

from mpeg4fa.conformance.runner import DEFAULT_DIR
from mpeg4fa.fap.fapfile import read_fap, write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.raw import decode_raw, encode_raw
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import full_face, talking_head
from mpeg4fa.fap.tables import QP

ROOT = DEFAULT_DIR
THIRD_PARTY = "sources/third_party"  # relative to the suite; copies with their SOURCE.md


def _masked(n: int, faps: list[int], rate: float = 25.0, seed: int = 0,
            amplitude: float = 40.0, name: str = "") -> FapSequence:
    """Smooth random walks (in QP steps) on the low-level FAPs ``faps``."""
    rng = np.random.default_rng(seed)
    seq = FapSequence.empty(n, rate, name=name)
    cols = np.array(faps) - 1
    seq.mask[:, cols] = True
    walk = np.cumsum(rng.normal(0, 1, (n, len(cols))), axis=0)
    walk -= walk.mean(axis=0)
    scale = amplitude / max(1e-9, float(np.abs(walk).max()))
    seq.values[:, cols] = np.rint(walk * scale * QP[cols])
    return seq


def _sources() -> dict[str, tuple[FapSequence | str, dict, list[str]]]:
    """name -> (sequence or external path, encoder options, what it covers)."""
    partial = [3, 4, 5, 19, 20, 31, 33, 48, 49, 50, 51, 52]
    out: dict[str, tuple[FapSequence | str, dict, list[str]]] = {}
    out["all68_q1"] = (full_face(120, 25.0, seed=1, amplitude=60), {"quant": 1,
                       "intra_period": 50}, ["mask type 3 in every group", "all 66 low-level "
                       "FAPs", "fap_quant 1", "min/max tables on every intra frame"])
    out["partial_type1"] = (_masked(80, partial, seed=2, name="partial"), {"quant": 4},
                            ["mask type 1 (explicit bits)", "mask type 3 (group 7)",
                             "mask type 0 (groups 1, 5, 6, 9, 10)"])
    out["partial_type2"] = (_masked(80, partial, seed=2, name="partial"),
                            {"quant": 4, "explicit_mask_type": 2}, ["mask type 2"])
    out["open_jaw_only"] = (_masked(60, [3], seed=3, amplitude=100, name="jaw"),
                            {"quant": 2, "intra_period": 0}, ["a single FAP",
                             "mask type 0 in nine groups", "one intra frame"])
    change = _masked(120, partial, seed=4, name="mask_change")
    change.mask[40:80] = False
    other = np.array([19, 20, 21, 22, 31, 32, 33, 34, 35, 36]) - 1
    change.mask[40:80, other] = True
    walk = _masked(120, list(other + 1), seed=5).values
    change.values[40:80] = walk[40:80]
    out["mask_change"] = (change, {"quant": 4, "intra_period": 0},
                          ["masks changing mid-stream (intra frames at 40 and 80)"])
    auto = _masked(150, [3, 19, 20, 48], seed=6, amplitude=20, name="auto")
    auto.values[60:120, 2] -= 7000  # FAP 3 (QP 4): -7000 -> +7000 MNS at frame 120 is a
    auto.values[120:, 2] += 7000  # change beyond the widest P range: intra frame there
    out["minmax_auto"] = (auto, {"quant": 2, "minmax": "auto", "intra_period": 50},
                          ["decoder default ranges (no min/max sent)", "new min/max when "
                           "the data outgrows them", "P range overflow forcing an intra frame"])
    out["time_codes"] = (_masked(300, [3, 19, 48, 49], seed=7, name="tc"),
                         {"quant": 3, "time_codes": True, "intra_period": 50},
                         ["time codes in intra frames", "plane start codes"])
    gaps = _masked(60, [3, 4, 19], seed=8, name="gaps")
    gaps.frame_numbers[:] = np.cumsum(np.r_[0, np.resize([1, 2, 4, 16, 21, 1, 1, 41], 59)])
    out["skip_frames"] = (gaps, {"quant": 2}, ["skip_frames (1, 3, 15, 20, 40 frames: "
                                               "nibbles continued after 15)"])
    out["viseme_expression"] = (talking_head(150, 30.0, seed=1), {"quant": 8, "intra_period": 30},
                                ["FAP 1 viseme segment", "FAP 2 expression segment",
                                 "blend/intensity scaled by fap_quant 8", "eyelids, head"])
    out["quant_mid"] = (talking_head(150, 30.0, seed=2), {"quant": 16},
                        ["fap_quant 16 (mid)"])
    out["quant31"] = (talking_head(150, 30.0, seed=3), {"quant": 31}, ["fap_quant 31"])
    out["quant0"] = (_masked(60, [3, 19, 31], seed=9, amplitude=5, name="q0"), {"quant": 0},
                     ["fap_quant 0 (no quantisation, lossless)"])
    big = _masked(50, [3, 49], seed=10, name="big")
    big.values[:, 48] = np.rint(np.linspace(-250000, 250000, 50))
    out["quant_raised"] = (big, {"quant": 0}, ["values too large for fap_quant 0: the "
                                               "encoder raises fap_quant for the period"])
    out["long"] = (talking_head(3000, 30.0, seed=4), {"quant": 2, "intra_period": 300},
                   ["a long stream (3000 frames, 100 s)"])
    out["no_start_codes"] = (_masked(100, partial, seed=11, name="nosc"),
                             {"quant": 2, "intra_period": 25, "start_codes": False},
                             ["no plane start codes (reference-encoder layout)"])
    out["xface_joy"] = (f"{THIRD_PARTY}/xface/joy.fap", {"quant": 2},
                        ["real sequence: Xface joy (25 fps, 108 frames)"])
    out["vreng_eyes"] = (f"{THIRD_PARTY}/vreng/eyes.fap", {"quant": 1, "intra_period": 10},
                         ["real sequence: VREng eyes (FAP 2.0, 1-based frame numbers)"])
    out["crystal_emotion"] = (f"{THIRD_PARTY}/crystal/basic_emotion.fap", {"quant": 1},
                              ["real sequence with decimal values (rounded to integers)"])
    return out


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _source(name: str, src: FapSequence | str) -> tuple[str, FapSequence]:
    if isinstance(src, str):
        return src, read_fap(ROOT / src)
    path = f"sources/{name}.fap"
    write_fap(src, ROOT / path, name)
    return path, read_fap(ROOT / path)


def main() -> None:
    for sub in ("sources", "streams", "expected"):
        (ROOT / sub).mkdir(exist_ok=True)
    entries = []
    for name, (src, options, covers) in _sources().items():
        source, seq = _source(name, src)
        result = FbaEncoder(FbaEncoderOptions(**options)).encode(seq)
        stream, expected = f"streams/{name}.fba", f"expected/{name}.fap"
        (ROOT / stream).write_bytes(result.data)
        decoded = decode_fba(result.data).sequence
        assert decoded.equals(result.reconstruction)
        write_fap(decoded, ROOT / expected, name)
        entries.append({
            "kind": "fba-golden", "name": name, "covers": covers, "source": source,
            "options": {**asdict(FbaEncoderOptions()), **options}, "stream": stream,
            "expected": expected, "sha256": _sha(result.data), "frames": len(seq),
            "bytes": len(result.data), "intra_frames": result.intra_frames,
            "adjusted": [list(a) for a in result.adjusted]})
    raws = {"raw_talk": (talking_head(300, 30.0, seed=5), {}, ["raw stream, 9 FAPs, 30 fps"]),
            "raw_gaps": (_sources()["skip_frames"][0], {"drop_other": True},
                         ["raw stream with frame numbers (gaps)", "FAPs 3 and 4 dropped"])}
    for name, (src, options, covers) in raws.items():
        source, seq = _source(name, src)
        data = encode_raw(seq, **options)
        stream, expected = f"streams/{name}.fapr", f"expected/{name}.fap"
        (ROOT / stream).write_bytes(data)
        write_fap(decode_raw(data), ROOT / expected, name)
        entries.append({"kind": "raw-golden", "name": name, "covers": covers, "source": source,
                        "options": options, "stream": stream, "expected": expected,
                        "sha256": _sha(data), "frames": len(seq), "bytes": len(data)})
    entries.append(_damaged())
    # entries of other kinds (other modules' checkers) are kept as they are
    path = ROOT / "manifest.json"
    if path.exists():
        mine = {"fba-golden", "raw-golden", "fba-resync"}
        entries += [e for e in json.loads(path.read_text())["entries"]
                    if e.get("kind") not in mine]
    manifest = {"suite": "mpeg4fa FBA face bitstream conformance", "version": 1,
                "generator": "python -m mpeg4fa._tools.fba_golden", "entries": entries}
    (ROOT / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{len(entries)} entries")


def _damaged() -> dict:
    """The time-code golden stream with 6 bytes zeroed in its second intra period."""
    data = bytearray((ROOT / "streams/time_codes.fba").read_bytes())
    good = decode_fba(bytes(data))
    at = int(good.bit_offset[60]) // 8
    data[at:at + 6] = bytes(6)
    stream, expected = "streams/damaged_time_codes.fba", "expected/damaged_time_codes.fap"
    (ROOT / stream).write_bytes(bytes(data))
    result = decode_fba(bytes(data), errors="resync")
    write_fap(result.sequence, ROOT / expected, "damaged_time_codes")
    return {"kind": "fba-resync", "name": "damaged_time_codes",
            "covers": ["corrupted bytes: typed error, resynchronisation at the next plane "
                       "start code"], "stream": stream, "expected": expected,
            "sha256": _sha(bytes(data)), "lost": len(result.lost),
            "frames": len(result.sequence)}


if __name__ == "__main__":
    main()
