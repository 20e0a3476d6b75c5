"""``mpeg4fa encode`` / ``decode`` / ``inspect`` on FBA and raw streams."""

from __future__ import annotations

import json

from mpeg4fa.cli import main
from mpeg4fa.fap.fapfile import read_fap, write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.raw import decode_raw
from mpeg4fa.fap.synthetic import talking_head


def test_encode_decode_round_trip(tmp_path, capsys):
    seq = talking_head(60, 30.0, seed=1)
    write_fap(seq, tmp_path / "in.fap")
    assert main(["encode", str(tmp_path / "in.fap"), "-o", str(tmp_path / "out.bin"),
                 "--quant", "0", "--intra", "20"]) == 0
    assert "kbit/s" in capsys.readouterr().out
    decoded = decode_fba((tmp_path / "out.bin").read_bytes())
    assert len(decoded.intra_headers) == 3
    # fap_quant 0 is lossless for the eyelids; head rotations (±12000 AU) need a step
    assert (decoded.sequence.values[:, 18:22] == seq.values[:, 18:22]).all()
    # the output format comes from --mode, not from the name
    assert main(["decode", str(tmp_path / "out.bin"), "-o", str(tmp_path / "x.fba")]) == 0
    assert read_fap(tmp_path / "x.fba").equals(decoded.sequence)
    assert main(["decode", str(tmp_path / "out.bin"), "-o", str(tmp_path / "r.fap"),
                 "--mode", "raw"]) == 0
    assert decode_raw((tmp_path / "r.fap").read_bytes()).equals(decoded.sequence)


def test_encode_raw_and_epf(tmp_path, shared_data):
    seq = talking_head(30, 30.0, seed=2)
    write_fap(seq, tmp_path / "in.fap")
    assert main(["encode", str(tmp_path / "in.fap"), "-o", str(tmp_path / "o.raw"),
                 "--mode", "raw"]) == 0
    assert decode_raw((tmp_path / "o.raw").read_bytes()).equals(seq)
    ref = shared_data / "fba" / "visage-ref"
    assert main(["encode", str(shared_data / "fap" / "vreng" / "joy.fap"), "--epf",
                 str(ref / "vreng_joy.q8.epf"), "-o", str(tmp_path / "joy.fba")]) == 0
    assert (tmp_path / "joy.fba").read_bytes() == (ref / "vreng_joy.q8.fba").read_bytes()


def test_bad_input_exits_2(tmp_path, capsys):
    (tmp_path / "bad.fba").write_bytes(b"\x00\x00\x01\xba\xff\xff")
    assert main(["decode", str(tmp_path / "bad.fba"), "-o", str(tmp_path / "o.fap")]) == 2
    err = capsys.readouterr().err
    assert "frame 0" in err and "bit" in err
    write_fap(talking_head(5), tmp_path / "in.fap")
    assert main(["encode", str(tmp_path / "in.fap"), "-o", str(tmp_path / "o"), "--quant",
                 "40"]) == 2


def test_decode_resync_reports_lost_frames(tmp_path, capsys):
    from mpeg4fa.conformance import DEFAULT_DIR

    stream = DEFAULT_DIR / "streams" / "damaged_time_codes.fba"
    assert main(["decode", str(stream), "-o", str(tmp_path / "o.fap")]) == 2
    assert main(["decode", str(stream), "-o", str(tmp_path / "o.fap"), "--resync"]) == 0
    assert "frames lost from frame" in capsys.readouterr().err


def test_inspect_fba_json(tmp_path, capsys):
    seq = talking_head(50, 25.0, seed=3)
    write_fap(seq, tmp_path / "in.fap")
    main(["encode", str(tmp_path / "in.fap"), "-o", str(tmp_path / "s.fba"), "--intra", "25"])
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "s.fba"), "--show-frames", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "fba" and info["frame_count"] == 50
    assert info["frame_rate"] == 25.0 and info["duration"] == 2.0
    assert info["bytes"] == (tmp_path / "s.fba").stat().st_size
    assert info["bitrate"] == 8 * info["bytes"] / 2.0  # bit/s
    f0, f1 = info["frames"][0], info["frames"][1]
    assert (f0["type"], f1["type"], f0["paramset"]) == ("I", "P", 1)
    assert f0["mask"] == [1, 2, 19, 20, 21, 22, 48, 49, 50] and f1["pts"] == 0.04
    assert f0["quant"] == 2 and f0["bits"] > f1["bits"] > 0


def test_inspect_raw(tmp_path, capsys):
    write_fap(talking_head(30, 30.0), tmp_path / "in.fap")
    main(["encode", str(tmp_path / "in.fap"), "-o", str(tmp_path / "s.raw"), "--mode", "raw"])
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "s.raw"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "raw-fap" and abs(info["bitrate"] - 8640) < 1e-6
