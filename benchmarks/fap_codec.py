"""FAP codec benchmark: bit rate and dequantisation error of the arithmetic-coded FBA
stream vs the raw stream, and encode/decode speed.

Run ``.venv/bin/python benchmarks/fap_codec.py [--json] [--quick]``. Writes its section of
docs/benchmarks.md. Error is measured on the low-level FAPs in FAPU (AU for rotations),
over masked values; "steps" is the largest error divided by the FAP's quantiser step
QP · fap_quant (≤ 0.5 means within half a step).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fap_rd  # noqa: E402
from _report import (  # noqa: E402
    best_cpu,
    emit_json,
    markdown_table,
    print_table,
    update_section,
)

from mpeg4fa.fap.bitio import BitReader  # noqa: E402
from mpeg4fa.fap.fapfile import read_fap  # noqa: E402
from mpeg4fa.fap.fba.decoder import decode_fba  # noqa: E402
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions  # noqa: E402
from mpeg4fa.fap.raw import HEADER, encode_raw  # noqa: E402
from mpeg4fa.fap.synthetic import full_face, talking_head  # noqa: E402
from mpeg4fa.fap.tables import QP  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "third_party" / "fap"
QUANTS = (1, 2, 4, 8, 16)


def _errors(seq, recon, quant):
    low = seq.mask[:, 2:]
    diff = np.abs(recon.values[:, 2:].astype(np.float64) - seq.values[:, 2:])[low]
    steps = (np.abs(recon.values[:, 2:].astype(np.float64) - seq.values[:, 2:])
             / np.maximum(QP[2:] * quant, 1))[low]
    if not diff.size:
        return 0.0, 0.0, 0.0
    return float(diff.max()), float(np.sqrt((diff ** 2).mean())), float(steps.max())


def rate_rows(sequences: dict, intra: int) -> list[list[object]]:
    rows = []
    for name, seq in sequences.items():
        raw_kbps = 8 * (len(encode_raw(seq, drop_other=True)) - HEADER.size) / seq.duration / 1e3
        for q in QUANTS:
            res = FbaEncoder(FbaEncoderOptions(quant=q, intra_period=intra)).encode(seq)
            kbps = 8 * len(res.data) / seq.duration / 1e3
            mx, rms, steps = _errors(seq, res.reconstruction, q)
            rows.append([name, q, round(kbps, 3), round(raw_kbps, 3), mx, round(rms, 2),
                         round(steps, 3)])
    return rows


def speed(seq, quant: int, intra: int, repeat: int) -> tuple[float, float, float]:
    options = FbaEncoderOptions(quant=quant, intra_period=intra)
    encoder = FbaEncoder(options)
    data = encoder.encode(seq).data
    decode_fba(data)  # compile
    enc = best_cpu(lambda: encoder.encode(seq), 1)
    dec = best_cpu(lambda: decode_fba(data), repeat)
    return len(seq) / enc, len(seq) / dec, 8 * len(data) / seq.duration / 1e3


def bitio_speed(n: int = 100000) -> tuple[float, float]:
    """Fields per second: our BitReader vs bitstring (``Bits`` slices)."""
    import bitstring

    rng = np.random.default_rng(0)
    widths = rng.integers(1, 17, n)
    data = rng.integers(0, 256, int(widths.sum()) // 8 + 8, dtype=np.uint8).tobytes()

    def ours():
        r = BitReader(data)
        return sum(r.read(int(w)) for w in widths)

    def theirs():
        s = bitstring.Bits.from_bytes(data)
        pos = total = 0
        for w in widths:
            total += s[pos:pos + int(w)].u
            pos += int(w)
        return total

    return n / best_cpu(ours, 2), n / best_cpu(theirs, 2)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="smaller sequences")
    args = ap.parse_args()
    n68, n9 = (1000, 3000) if args.quick else (5000, 18000)
    talk = talking_head(900, 30.0, seed=0)
    sequences = {"synthetic talk (9 FAPs, 30 fps)": talk}
    for sub in ("xface", "vreng", "crystal"):
        for path in sorted((DATA / sub).glob("*.fap")):
            sequences[f"{sub}/{path.stem}"] = read_fap(path)
    rows = rate_rows(sequences, intra=300)
    talk_rows = [r for r in rows if r[0].startswith("synthetic")]
    # the finest fap_quant that meets the 1 kbit/s target (errors are within half a step
    # at every fap_quant by construction)
    fits = [r for r in talk_rows if r[2] <= 1.0 and r[6] <= 1.0]
    best = min(fits, key=lambda r: r[1]) if fits else None

    full = full_face(n68, 25.0, seed=0, amplitude=100)
    talk9 = talking_head(n9, 30.0, seed=1)
    enc68, dec68, kbps68 = speed(full, 4, 250, 3)
    enc9, dec9, kbps9 = speed(talk9, 2, 300, 3)
    ours, theirs = bitio_speed(30000 if args.quick else 100000)
    result = {
        "rates": [dict(zip(("sequence", "fap_quant", "arith_kbps", "raw_kbps", "max_error",
                            "rms_error", "max_error_steps"), r, strict=True)) for r in rows],
        "talk_best": None if best is None else {"fap_quant": best[1], "arith_kbps": best[2],
                                                "raw_kbps": best[3], "max_error_steps": best[6]},
        "encode_fps_68": enc68, "decode_fps_68": dec68, "kbps_68": kbps68,
        "encode_fps_9": enc9, "decode_fps_9": dec9, "kbps_9": kbps9,
        "bitreader_fields_per_s": ours, "bitstring_fields_per_s": theirs,
    }
    cols = ["sequence", "fap_quant", "arith kbit/s", "raw kbit/s", "max err", "RMS err",
            "max err / step"]
    speed_cols = ["stream", "encode frames/s", "decode frames/s", "kbit/s"]
    speed_rows = [["68 FAPs, 25 fps, fap_quant 4", round(enc68), round(dec68),
                   round(kbps68, 2)],
                  ["9 FAPs, 30 fps, fap_quant 2", round(enc9), round(dec9), round(kbps9, 3)]]
    io_rows = [["mpeg4fa BitReader.read", round(ours)], ["bitstring 5 Bits slice .u",
                                                         round(theirs)]]
    result["rate_distortion"] = rd = fap_rd.run()  # raw vs arithmetic vs DCT (issue 4)
    if args.json:
        emit_json(result)
    else:
        fap_rd.show(rd)
        print_table("FAP codec: bit rate and error", cols, rows)
        print_table("FAP codec: speed (frames per CPU second, best of 3)", speed_cols,
                    speed_rows)
        print_table("bit reader: fields read per second", ["reader", "fields/s"], io_rows)
    summary = ("" if best is None else
               f"Synthetic 9-FAP talk at 30 fps: **{best[2]} kbit/s** arithmetic-coded at "
               f"fap_quant {best[1]}, the finest step meeting 1 kbit/s (max error {best[6]} of "
               f"a step: {best[4]:g} FAPU/AU), vs **{best[3]} kbit/s** raw.\n\n")
    md = (summary + "Intra frame (with min/max tables and a plane start code) every 300 "
          "frames and at every mask change (the crystal files change their mask every frame). "
          "\"raw kbit/s\" is the raw stream of the 9 high-level FAPs at the sequence's rate "
          "(the other FAPs of the third-party files dropped).\n\n" + markdown_table(cols, rows)
          + "\n\nSpeed in frames per CPU second on one core (best of 3; 68-FAP stream: intra "
          "every 250 frames, 9-FAP: every 300):"
          "\n\n" + markdown_table(speed_cols, speed_rows)
          + "\n\nBit reader (why the decoder does not use bitstring):\n\n"
          + markdown_table(["reader", "fields/s"], io_rows))
    update_section("fap_codec", md)
    fap_rd.publish(rd)


if __name__ == "__main__":
    main()
