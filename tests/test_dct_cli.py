"""``mpeg4fa encode --mode dct``, ``decode`` and ``inspect --show-frames`` on DCT streams."""

from __future__ import annotations

import json

import numpy as np

from mpeg4fa.cli import main
from mpeg4fa.fap.codecs import detect_fap_stream
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.tables import QP


def test_encode_decode_inspect(tmp_path, shared_data, capsys):
    src = shared_data / "fap" / "xface" / "joy.fap"
    out = tmp_path / "joy.fba"
    assert main(["encode", str(src), "-o", str(out), "--mode", "dct", "--quant", "5",
                 "--intra", "48"]) == 0
    data = out.read_bytes()
    assert detect_fap_stream(data) == "dct"
    result = decode_fba(data)
    assert result.intra_headers[0].quant == 5
    assert list(np.flatnonzero(result.is_intra)) == [0, 48, 96]
    dec = tmp_path / "joy.dec.fap"
    assert main(["decode", str(out), "-o", str(dec)]) == 0
    assert read_fap(dec).equals(result.sequence)
    capsys.readouterr()
    assert main(["inspect", str(out), "--show-frames", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["coding"] == "dct" and info["frame_count"] == len(read_fap(src))
    assert info["segments"][0]["type"] == "I" and info["segments"][0]["length"] == 16
    # a FAP within half a DC step (QP·5/2) of 0 over a whole intra period is left out of
    # its mask (held)
    seq = read_fap(src)
    sent = {int(row["track"][3:]) for row in info["segment_tracks"]}
    assert sent <= set(seq.faps_used()) and len(sent) >= 30
    for fap in set(seq.faps_used()) - sent:
        assert np.abs(seq.values[:, fap - 1]).max() <= QP[fap - 1] * 5 / 2


def test_bad_dct_stream_is_a_clean_cli_error(tmp_path, capsys):
    src = tmp_path / "talk.fap"
    src.write_text("2.1 t 25 2\n" + "0 0 1" + " 0" * 65 + "\n0 120\n" + "0 0 1" + " 0" * 65
                   + "\n1 130\n")
    out = tmp_path / "t.fba"
    assert main(["encode", str(src), "-o", str(out), "--mode", "dct"]) == 0
    data = bytearray(out.read_bytes())
    bad = tmp_path / "bad.fba"
    bad.write_bytes(bytes(data[:-7]))  # cut inside the segment
    capsys.readouterr()
    assert main(["decode", str(bad), "-o", str(tmp_path / "x.fap")]) == 2
    err = capsys.readouterr().err
    assert "bit" in err and "frame 0" in err


def test_encode_dct_to_an_rms_budget(tmp_path, shared_data, capsys):
    src = shared_data / "fap" / "xface" / "anger.fap"
    out, dec = tmp_path / "anger.fba", tmp_path / "anger.dec.fap"
    assert main(["encode", str(src), "-o", str(out), "--mode", "dct", "--max-rms", "15"]) == 0
    assert main(["decode", str(out), "-o", str(dec)]) == 0
    seq, got = read_fap(src), read_fap(dec)
    low = seq.mask.copy()
    low[:, :2] = False
    rms = float(np.sqrt(np.mean((got.values.astype(float) - seq.values)[low] ** 2)))
    assert 12 <= rms <= 15
    # an intra segment every 2 s by default: 48 frames at 25 fps
    assert list(np.flatnonzero(decode_fba(out.read_bytes()).is_intra)) == [0, 48, 96]
    capsys.readouterr()
    assert main(["encode", str(src), "-o", str(out), "--max-rms", "15"]) == 2
    assert capsys.readouterr().err.strip() == (
        "mpeg4fa encode: error: --max-rms needs --mode dct, without --epf")
    assert main(["encode", str(src), "-o", str(out), "--mode", "dct", "--max-rms", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exceeds max_rms 0.1" in err[0]


def test_cli_dct_default_is_one_plane_per_segment_through_mux(tmp_path, shared_data,
                                                               capsys):
    """``encode --mode dct`` writes a plane per segment (48-frame intra periods at 25 fps:
    planes at 0, 16, 32, 48, ...), ``inspect`` counts the planes and every frame, and
    ``mux --fap-codec dct`` into VRT and MP4 carries units that decode to the same frames
    at the same times."""
    from mpeg4fa.container.files import read_talk
    from mpeg4fa.container.payloads import fap_sequence

    src = shared_data / "fap" / "xface" / "anger.fap"
    seq = read_fap(src)
    out = tmp_path / "anger.fba"
    assert main(["encode", str(src), "-o", str(out), "--mode", "dct"]) == 0
    capsys.readouterr()
    assert main(["inspect", str(out), "--show-frames", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    planes = [f["index"] for f in info["frames"] if f["bits"]]
    assert info["frame_count"] == len(seq) and info["planes"] == len(planes)
    assert planes == [s["frame"] for s in info["segments"]]
    assert planes == [k for period in range(0, len(seq), 48)
                      for k in range(period, min(period + 48, len(seq)), 16)]
    decoded = decode_fba(out.read_bytes()).sequence
    for suffix in ("vrt", "mp4"):
        muxed = tmp_path / f"anger.{suffix}"
        assert main(["mux", "--faps", str(src), "--fap-codec", "dct", "-o", str(muxed)]) == 0
        if suffix == "vrt":
            track = read_talk(muxed).faps
            assert [u.index for u in track.units] == planes
            assert fap_sequence(track).equals(decoded)
        back = tmp_path / f"back-{suffix}.fap"
        assert main(["decode", str(muxed), "-o", str(back)]) == 0
        got = read_fap(back)
        assert np.array_equal(got.values, decoded.values)
        assert got.frame_numbers.tolist() == decoded.frame_numbers.tolist()
