"""Streams from elsewhere go through the commands unchanged (issue #14, items 1-6):
``mux`` carries a given stream byte for byte, ``decode`` reads a container's FAP track,
``encode --clamp`` clamps and reports, errors name the user's file, decoded values past 63
are written, read and rendered, the conformance runner fails what it could not check."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mpeg4fa.cli import main
from mpeg4fa.container.files import read_talk
from mpeg4fa.container.payloads import fap_stream_bytes, stream_track
from mpeg4fa.fap.fapfile import read_fap, write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.sequence import CODABLE_MAX, FapSequence
from mpeg4fa.speech.audio import save_wav
from mpeg4fa.speech.silence import speech_like_signal

THIRD_PARTY = Path(__file__).resolve().parent / "data" / "third_party"
REF = THIRD_PARTY / "fba" / "visage-ref"
TALK = REF / "inputs" / "synth_talk.fap"  # 150 frames at 25 fps, FAP 1 and 2
PLACEHOLDERS = ("<string>", "<input>", "<fba stream>", "<stream>")


@pytest.fixture(scope="module")
def streams(tmp_path_factory) -> dict[str, Path]:
    """Streams of every layout a user may hold: the reference encoder's (no plane start
    code), ours with start codes before intra frames only, without any, DCT, raw, and a
    packetised one (one start code per frame, as ``demux`` writes from a ``.fap`` mux)."""
    d = tmp_path_factory.mktemp("streams")
    out = {"visage": d / "visage.fba"}
    shutil.copy(REF / "synth_talk.q8.fba", out["visage"])
    for name, extra in (("quant1", ["--quant", "1"]), ("bare", ["--no-start-codes"]),
                        ("dct", ["--mode", "dct"]), ("raw", ["--mode", "raw", "--drop-other"])):
        out[name] = d / f"{name}.fba"
        assert main(["encode", str(TALK), "-o", str(out[name]), *extra]) == 0
    assert main(["mux", "--faps", str(TALK), "-o", str(d / "p.vrt")]) == 0
    assert main(["demux", str(d / "p.vrt"), "-o", str(d / "p")]) == 0
    out["packetised"] = d / "p" / "faps.fba"
    return out


@pytest.fixture(scope="module")
def speech(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("speech") / "speech.wav"
    save_wav(path, speech_like_signal(6.0, 16000, ((2.0, 3.0),)), 16000)
    return path


def _start_codes(data: bytes) -> int:
    return data.count(b"\x00\x00\x01\xbb")


def test_the_layouts_differ_as_intended(streams):
    data = {k: p.read_bytes() for k, p in streams.items()}
    assert _start_codes(data["visage"]) == _start_codes(data["bare"]) == 0
    assert 0 < _start_codes(data["quant1"]) < 150
    assert _start_codes(data["packetised"]) == 150


@pytest.mark.parametrize("container", ["vrt", "asf"])
@pytest.mark.parametrize("kind", ["visage", "quant1", "bare", "dct", "raw", "packetised"])
def test_mux_then_demux_gives_the_stream_back_byte_for_byte(streams, speech, kind, container,
                                                            tmp_path, capsys):
    given = streams[kind]
    out = tmp_path / f"t.{container}"
    capsys.readouterr()
    assert main(["mux", "--faps", str(given), "--speech", str(speech), "-o", str(out)]) == 0
    assert "transcod" not in capsys.readouterr().err  # carried as is: nothing to say
    assert main(["demux", str(out), "-o", str(tmp_path / "d")]) == 0
    (back,) = tmp_path.glob("d/faps.*")
    assert back.read_bytes() == given.read_bytes()
    # decode reads the container's FAP track: the same frames as the stream
    assert main(["decode", str(out), "-o", str(tmp_path / "c.fap")]) == 0
    assert main(["decode", str(given), "-o", str(tmp_path / "s.fap")]) == 0
    assert read_fap(tmp_path / "c.fap").equals(read_fap(tmp_path / "s.fap"))
    assert f"FAP track of the {container.upper()} file" in capsys.readouterr().out


def test_stream_track_cuts_units_where_frames_end(streams):
    for kind, framing in (("visage", "stream"), ("bare", "stream"), ("quant1", "stream"),
                          ("packetised", "plane"), ("raw", "plane")):
        data = streams[kind].read_bytes()
        track = stream_track(data)
        assert fap_stream_bytes(track) == data
        assert track.framing == framing, kind
        assert [u.index for u in track.units] == sorted({u.index for u in track.units})
        assert all(u.data for u in track.units)
    planes = stream_track(streams["packetised"].read_bytes())
    assert len(planes.units) == 150
    assert all(u.data.startswith(b"\x00\x00\x01\xbb") for u in planes.units)
    # a unit completes its frame: the stream decoder fed unit by unit has that frame by then
    from mpeg4fa.fap.fba.decoder import FbaStreamDecoder

    track = stream_track(streams["visage"].read_bytes())
    dec = FbaStreamDecoder()
    done = len(dec.feed(track.config))
    for unit in track.units:
        done += len(dec.feed(unit.data))
        assert done >= unit.index  # at most the look-ahead of one frame behind


def test_frames_ending_in_one_byte_share_a_unit(tmp_path):
    """A still face: P frames of a few bits, several ending in the same byte; the unit that
    completes them carries them, the byte layout stays exact through VRT and ASF."""
    from mpeg4fa.fap.fba.encoder import encode_fba

    seq = FapSequence.empty(60, 25.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = 120
    data = encode_fba(seq, FbaEncoderOptions(start_codes=False, intra_period=0))
    track = stream_track(data)
    assert track.framing == "stream" and len(track.units) < len(seq)  # 46 of 60 here
    assert fap_stream_bytes(track) == data
    fba = tmp_path / "still.fba"
    fba.write_bytes(data)
    for container in ("vrt", "asf"):
        out = tmp_path / f"t.{container}"
        assert main(["mux", "--faps", str(fba), "-o", str(out)]) == 0
        assert fap_stream_bytes(read_talk(out).faps) == data
        assert main(["decode", str(out), "-o", str(tmp_path / "x.fap")]) == 0
        assert read_fap(tmp_path / "x.fap").equals(decode_fba(data).sequence)


def test_containers_keep_the_stream_framing(streams, tmp_path, capsys):
    for container in ("vrt", "asf"):
        out = tmp_path / f"t.{container}"
        assert main(["mux", "--faps", str(streams["bare"]), "-o", str(out)]) == 0
        track = read_talk(out).faps
        assert track.framing == "stream"
        if container == "vrt":
            capsys.readouterr()
            assert main(["inspect", str(out), "--json"]) == 0
            (data,) = json.loads(capsys.readouterr().out)["streams"]
            assert (data["frames"], data["framing"]) == (150, "stream")
            assert data["units"] == len(track.units)
        assert main(["mux", "--faps", str(streams["packetised"]), "-o", str(out)]) == 0
        assert read_talk(out).faps.framing == "plane"


def test_mux_transcodes_only_on_request_and_says_so(streams, tmp_path, capsys):
    out = tmp_path / "t.vrt"
    capsys.readouterr()
    assert main(["mux", "--faps", str(TALK), "-o", str(out)]) == 0
    assert "coding the .fap file as arith" in capsys.readouterr().err
    assert main(["mux", "--faps", str(streams["quant1"]), "--quant", "8", "-o", str(out)]) == 0
    assert "transcoding the arith stream as arith at fap_quant 8" in capsys.readouterr().err
    assert read_talk(out).faps.framing == "plane"
    assert main(["mux", "--faps", str(streams["quant1"]), "--fap-codec", "dct", "-o",
                 str(out)]) == 0
    assert "transcoding the arith stream as dct" in capsys.readouterr().err
    assert read_talk(out).faps.codec == "dct"
    # same codec named explicitly: still carried as is
    assert main(["mux", "--faps", str(streams["quant1"]), "--fap-codec", "arith", "-o",
                 str(out)]) == 0
    assert capsys.readouterr().err == ""
    assert fap_stream_bytes(read_talk(out).faps) == streams["quant1"].read_bytes()


def test_issue_example_values_survive_mux(streams, tmp_path):
    """The issue's case: a quant-1 stream muxed and demuxed decodes to the same values
    (before, a FAP 48 of 10030 came back 10200 after a silent re-encode)."""
    out = tmp_path / "t.asf"
    assert main(["mux", "--faps", str(streams["quant1"]), "-o", str(out)]) == 0
    carried = decode_fba(fap_stream_bytes(read_talk(out).faps)).sequence
    assert carried.equals(decode_fba(streams["quant1"].read_bytes()).sequence)


# -- decoded values past 63 --------------------------------------------------------------

def test_files_and_renderer_take_drifted_blends(tmp_path):
    """P-frame drift can decode any value: files keep it, the renderer takes the weight
    clamped to 0..1 (a blend of 200 draws as 63), only the encoder refuses it."""
    seq = FapSequence.empty(2, 25.0)
    seq.mask[:, 0] = True
    seq.viseme[:] = [[3, 7, 200, 0], [3, 7, 63, 0]]
    path = tmp_path / "drift.fap"
    write_fap(seq, path)
    assert read_fap(path).viseme[0, 2] == 200
    assert main(["render", str(path), "-o", str(tmp_path / "r"), "--size", "32", "-q"]) == 0
    first, second = (np.asarray(Image.open(p)) for p in sorted(tmp_path.glob("r/*.png")))
    assert np.array_equal(first, second)
    assert main(["encode", str(path), "-o", str(tmp_path / "x.fba")]) == 2


def test_encoder_raises_fap_quant_for_a_blend_of_64_and_says_so(tmp_path, capsys):
    seq = FapSequence.empty(3, 25.0)
    seq.mask[:, 0] = True
    seq.viseme[:, 2] = [64, 60, 63]
    path = tmp_path / "b.fap"
    write_fap(seq, path)
    capsys.readouterr()
    assert main(["encode", str(path), "-o", str(tmp_path / "b.fba"), "--quant", "1"]) == 0
    assert "fap_quant raised from 1" in capsys.readouterr().err
    decoded = decode_fba((tmp_path / "b.fba").read_bytes()).sequence
    # q 2 for that period; 60 + 4 would pass the 63 asked for, so the encoder rounds down
    assert decoded.viseme[:, 2].tolist() == [64, 60, 62]


# -- encode --clamp ----------------------------------------------------------------------

def _eyeball(tmp_path: Path) -> Path:
    seq = FapSequence.empty(3, 25.0)
    seq.mask[:, 22] = True  # FAP 23, QP 128: codable to ±1860·128 = ±238,080
    seq.values[:, 22] = [1000, 245161, -300000]
    path = tmp_path / "eyes.fap"
    write_fap(seq, path)
    return path


def test_encode_refuses_what_no_stream_carries(tmp_path, capsys):
    path = _eyeball(tmp_path)
    assert main(["encode", str(path), "-o", str(tmp_path / "x.fba")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "frame 1, FAP 23" in err and "238080" in err


def test_encode_clamp_clamps_and_reports(tmp_path, capsys):
    path = _eyeball(tmp_path)
    out = tmp_path / "x.fba"
    capsys.readouterr()
    assert main(["encode", str(path), "-o", str(out), "--clamp", "--quant", "1"]) == 0
    err = capsys.readouterr().err
    assert "clamped 2 value(s) in 2 frame(s)" in err and "frames 1-2" in err
    assert "frame 1 FAP 23 245161->238080" in err and "frame 2 FAP 23 -300000->-238080" in err
    decoded = decode_fba(out.read_bytes()).sequence
    assert decoded.values[:, 22].tolist() == [1024, 238080, -238080]  # step 128 at q 1
    # the library result lists the same values
    result = FbaEncoder(FbaEncoderOptions(quant=1, clamp=True)).encode(read_fap(path))
    assert [(c.frame, c.fap, c.value, c.clamped) for c in result.clamped.values] == [
        (1, 23, 245161, CODABLE_MAX[22]), (2, 23, -300000, -CODABLE_MAX[22])]
    assert result.clamped.frames == [1, 2] and result.clamped.faps == [23]


def test_clamp_for_the_raw_stream_uses_its_six_bits(tmp_path, capsys):
    fap = tmp_path / "x.fap"
    assert main(["decode", str(REF / "synth_talk.q8.fba"), "-o", str(fap)]) == 0
    raw = ["encode", str(fap), "-o", str(tmp_path / "r"), "--mode", "raw", "--drop-other"]
    assert main(raw) == 2
    assert "0..63" in capsys.readouterr().err
    assert main([*raw, "--clamp"]) == 0
    assert "FAP 1 viseme_blend 64->63" in capsys.readouterr().err


# -- errors name the user's file ---------------------------------------------------------

def _error(argv: list[str], capsys) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not any(p in err for p in PLACEHOLDERS), err
    return err


def test_errors_name_the_users_file(tmp_path, capsys):
    bad = tmp_path / "bad.fap"
    bad.write_text("2.1 bad 25 1\n" + " ".join(["1"] * 68) + "\n0 1 2 3\n")
    cut = tmp_path / "cut.fba"
    cut.write_bytes((REF / "synth_talk.q8.fba").read_bytes()[:100])
    for path in (bad, cut):
        for argv in (["decode", str(path), "-o", str(tmp_path / "o.fap")],
                     ["encode", str(path), "-o", str(tmp_path / "o.fba")],
                     ["mux", "--faps", str(path), "-o", str(tmp_path / "o.vrt")],
                     ["render", str(path), "-o", str(tmp_path / "o"), "-q"]):
            assert str(path) in _error(argv, capsys), argv
    assert f"{bad}:3" in _error(["encode", str(bad), "-o", str(tmp_path / "o.fba")], capsys)
    assert "frame 2" in _error(["decode", str(cut), "-o", str(tmp_path / "o.fap")], capsys)


def test_wrong_kind_of_file_says_which_command_to_use(tmp_path, capsys):
    err = _error(["demux", str(REF / "synth_talk.q8.fba"), "-o", str(tmp_path / "d")], capsys)
    assert "not a container" in err and "mpeg4fa decode" in err
    err = _error(["demux", str(TALK), "-o", str(tmp_path / "d")], capsys)
    assert "ASCII .fap file" in err and "mpeg4fa decode" in err
    other = tmp_path / "notes.txt"
    other.write_text("hello\n")
    err = _error(["decode", str(other), "-o", str(tmp_path / "o.fap")], capsys)
    assert str(other) in err and "VRT/ASF" in err
    assert main(["mux", "--faps", str(TALK), "-o", str(tmp_path / "t.vrt")]) == 0
    assert main(["decode", str(tmp_path / "t.vrt"), "-o", str(tmp_path / "o.fap")]) == 0


# -- conformance runner ------------------------------------------------------------------

def test_a_check_that_cannot_run_fails_and_the_summary_counts_checks(tmp_path, capsys):
    from mpeg4fa.conformance import DEFAULT_DIR, Summary, run_conformance

    entry = json.loads((DEFAULT_DIR / "manifest.json").read_text())["entries"][0]
    entry = {**entry, **{k: str(DEFAULT_DIR / entry[k]) for k in ("stream", "expected")},
             "source": str(tmp_path / "missing.fap")}
    (tmp_path / "manifest.json").write_text(json.dumps({"entries": [entry]}))
    (result,) = run_conformance(tmp_path)
    assert not result.passed
    assert [c.passed for c in result.checks] == [True, True, None]
    summary = Summary.of([result])
    assert (summary.checks, summary.checks_run, summary.checks_not_run) == (3, 2, 1)
    capsys.readouterr()
    assert main(["conformance", str(tmp_path), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["failed"] == 1 and report["checks_run"] == 2
    assert report["checks_not_run"] == 1
    assert main(["conformance", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "0/1 entries passed; 2 of 3 checks ran" in " ".join(out.split())
    assert "NOT RUN" in out
