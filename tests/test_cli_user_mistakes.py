"""Every user mistake is one clear line (issue #15, item 2).

Each mistake a new user makes on the command line ends as exactly one line on stderr,
``mpeg4fa CMD: error: ...`` naming what is wrong, and exit code 2 — driven in-process through
``mpeg4fa.cli.main`` and, for a few, through the installed console script to show that no
traceback reaches the terminal.
"""

from __future__ import annotations

import json
import os
import pty
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mpeg4fa.capture.c3d_io import read_c3d
from mpeg4fa.capture.markerset import DEFAULTS
from mpeg4fa.cli import command_names, main
from mpeg4fa.conformance import DEFAULT_DIR
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.pipeline import demo_speech

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = Path(sys.executable).with_name("mpeg4fa")
SPEECH = str(demo_speech()[0])


def one_line_error(capsys, argv: list[str]) -> str:
    """Run ``mpeg4fa argv`` in-process; it must exit 2 with one ``error:`` line on stderr
    and nothing on stdout. Returns that line."""
    rc = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert rc == 2, err
    assert out == "" and len(lines) == 1, (out, err)
    command = " ".join(a for a in argv[:2] if a in command_names() or a in (
        "compensate", "to-fap", "build", "show", "default", "generic"))
    assert lines[0].startswith(f"mpeg4fa {command}: error: "), lines[0]
    return lines[0].split(": error: ", 1)[1]


def run_script(*argv: str, **kwargs) -> subprocess.CompletedProcess:
    """The installed console script, as a user runs it (stdout and stderr piped)."""
    return subprocess.run([str(SCRIPT), *argv], capture_output=True, text=True, timeout=120,
                          **kwargs)


@pytest.fixture(scope="module")
def joy_fap(shared_data) -> Path:
    """A third-party .fap (VRENG) animating low-level FAPs 31-38 and 51-60."""
    return shared_data / "fap" / "vreng" / "joy.fap"


# -- talk and lipsync: one --emotion parser, --fps ---------------------------------------

@pytest.mark.parametrize("spec, why", [
    ("grumpy:30", "unknown expression 'grumpy' (known: joy, sadness, anger, fear, disgust, "
                  "surprise)"),
    ("joy:99", "intensity 99 outside 0..63"),
    ("joy:30@5-2", "time range '5-2' ends before it starts"),
    ("joy:loud", "intensity 'loud' is not a whole number 0..63"),
    ("joy:30@a-b", "time range 'a-b' is not START-END (seconds)"),
])
def test_bad_emotion_is_the_same_line_for_talk_and_lipsync(capsys, tmp_path, spec, why):
    talk = one_line_error(capsys, ["talk", SPEECH, "--emotion", spec,
                                   "-o", str(tmp_path / "a.vrt")])
    lipsync = one_line_error(capsys, ["lipsync", SPEECH, "--emotion", spec,
                                      "-o", str(tmp_path / "a.fap")])
    assert talk == lipsync == f"bad emotion {spec!r}: {why}"
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fps", ["0", "-5", "1e9", "nan"])
def test_bad_fps(capsys, tmp_path, fps):
    talk = one_line_error(capsys, ["talk", SPEECH, "--fps", fps, "-o", str(tmp_path / "a.vrt")])
    lipsync = one_line_error(capsys, ["lipsync", SPEECH, "--fps", fps,
                                      "-o", str(tmp_path / "a.fap")])
    assert talk == lipsync
    assert talk.startswith(f"--fps {float(fps):g}: frames per second must lie in (0, 1000]")


def test_talk_fps_beyond_what_the_fba_header_codes_names_the_option(capsys, tmp_path):
    # lip sync itself goes to 1000 fps, but the FBA header's frame_rate is 8 bits (§2)
    line = one_line_error(capsys, ["talk", SPEECH, "--fps", "300", "-o", str(tmp_path / "a.vrt")])
    assert line == "--fps 300 outside what the FBA header codes (0 < fps < 256)"
    assert not (tmp_path / "a.vrt").exists()


def test_talk_error_through_the_console_script_has_no_blank_line_or_traceback(tmp_path):
    r = run_script("talk", SPEECH, "--emotion", "grumpy:30", "-o", str(tmp_path / "a.mp4"))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == ("mpeg4fa talk: error: bad emotion 'grumpy:30': unknown expression "
                        "'grumpy' (known: joy, sadness, anger, fear, disgust, surprise)\n")


def test_talk_rejects_bad_combinations_before_work(capsys, tmp_path):
    out = str(tmp_path / "a.vrt")
    assert one_line_error(capsys, ["talk", SPEECH, "--text", "hi", "--text-file", out,
                                   "-o", out]) == "give either --text or --text-file, not both"
    assert "mode 'raw' carries only FAPs 1, 2, 19-22 and 48-50" in one_line_error(
        capsys, ["talk", SPEECH, "--mode", "raw", "--faps", "all", "-o", out])
    assert one_line_error(capsys, ["talk", SPEECH, "--size", "8", "-o",
                                   str(tmp_path / "a.mp4")]) == \
        "--size must lie in 16..4096 px, got 8"
    assert one_line_error(capsys, ["talk", SPEECH, "--portrait", SPEECH, "-o", out]) == \
        "a portrait needs its feature-point file (--points)"


def test_lipsync_reports_what_it_wrote(capsys, tmp_path):
    out = tmp_path / "demo.fap"
    assert main(["lipsync", SPEECH, "-o", str(out)]) == 0
    seq = read_fap(out)
    assert capsys.readouterr().out == (
        f"{out}: {len(seq)} frames at 30 fps, {len(seq.faps_used())} FAPs, "
        f"{out.stat().st_size} bytes\n")


def test_lipsync_language_error_is_not_quoted(capsys, tmp_path):
    assert one_line_error(capsys, ["lipsync", SPEECH, "--language", "xx",
                                   "-o", str(tmp_path / "a.fap")]) == \
        "language 'xx': transcripts can be in de, en, es, fr"


# -- speech that is not audio -------------------------------------------------------------

def test_non_audio_speech_names_the_file(capsys, tmp_path, shared_data):
    c3d = str(shared_data / "c3d" / "Facial-Sing.c3d")
    text = str(shared_data / "c3d" / "readme_sample01.txt")
    for argv in (["talk", c3d, "-o", str(tmp_path / "a.vrt")],
                 ["lipsync", c3d, "-o", str(tmp_path / "a.fap")]):
        line = one_line_error(capsys, argv)
        assert line == (f"{c3d}: not an audio file (FFmpeg recognises no audio or video "
                        f"format in it)")
        assert "Errno" not in line
    line = one_line_error(capsys, ["lipsync", text, "-o", str(tmp_path / "a.fap")])
    assert line.startswith(f"{text}: not an audio file: it holds no audio stream")


# -- outputs and backgrounds -------------------------------------------------------------

def test_output_in_a_missing_directory_is_named(capsys, tmp_path, joy_fap):
    missing = tmp_path / "nonexist"
    for argv, out in (
            (["render", str(joy_fap), "-o"], missing / "j.mp4"),
            (["render", "--still", "viseme=3", "-o"], missing / "j.png"),
            (["talk", SPEECH, "-o"], missing / "a.mp4"),
            (["lipsync", SPEECH, "-o"], missing / "a.fap"),
            (["capture", "compensate", str(joy_fap), "-o"], missing / "a.c3d")):
        assert one_line_error(capsys, [*argv, str(out)]) == \
            f"output {out}: directory {missing} does not exist"
    assert not missing.exists()


def test_missing_file_fallback_never_says_none(capsys, tmp_path):
    line = one_line_error(capsys, ["inspect", str(tmp_path / "nosuch.fba")])
    assert line == f"No such file or directory: {tmp_path / 'nosuch.fba'}"


def test_one_background_rule_for_talk_and_render(capsys, tmp_path, joy_fap):
    expected = ("--background 'notacolour' is neither an image file nor a colour (a name "
                "like white, #rrggbb or r,g,b)")
    assert one_line_error(capsys, ["talk", SPEECH, "--background", "notacolour",
                                   "-o", str(tmp_path / "a.mp4")]) == expected
    assert one_line_error(capsys, ["render", str(joy_fap), "--background", "notacolour",
                                   "-o", str(tmp_path / "a.mp4")]) == expected
    assert not list(tmp_path.iterdir())


def test_talk_takes_a_colour_background(capsys, tmp_path):
    out = tmp_path / "a.mp4"
    assert main(["talk", SPEECH, "--background", "#00ff00", "--size", "32",
                 "-o", str(out)]) == 0
    report = capsys.readouterr().out
    assert not report.startswith("\n") and "talk:" in report.splitlines()[0]
    import av

    with av.open(str(out)) as f:
        frame = next(f.decode(video=0)).to_ndarray(format="rgb24")
    corner = frame[0, 0].astype(int)          # the background, far from the head
    assert corner[1] > 200 and corner[0] < 60 and corner[2] < 60


# -- serve -------------------------------------------------------------------------------

def test_serve_port_out_of_range(capsys, tmp_path):
    assert one_line_error(capsys, ["serve", str(tmp_path), "--port", "99999"]) == \
        "port 99999: TCP ports lie in 0..65535 (0 = any free port)"


def test_serve_port_in_use(capsys, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        line = one_line_error(capsys, ["serve", str(tmp_path), "--port", str(port),
                                       "--quiet"])
    assert line == (f"cannot listen on 127.0.0.1:{port}: address already in use (another "
                    f"server? try --port 0 for any free port)")


# -- capture -----------------------------------------------------------------------------

def test_unknown_marker_set_lists_the_built_in_ones(capsys, tmp_path, shared_data):
    line = one_line_error(capsys, ["capture", "compensate",
                                   str(shared_data / "c3d" / "Facial-Sing.c3d"),
                                   "--markers", "nosuch", "-o", str(tmp_path / "o.c3d")])
    assert line == "nosuch: no such file, nor a built-in marker set (paper23, facial-sing)"
    assert DEFAULTS == ("paper23", "facial-sing")


def test_facial_sing_is_recognised_without_markers_or_report(capsys, tmp_path, shared_data):
    src = shared_data / "c3d" / "Facial-Sing.c3d"
    out = tmp_path / "o.c3d"
    assert main(["capture", "compensate", str(src), "-o", str(out)]) == 0
    stdout, err = capsys.readouterr()
    assert err == f"{src}: the marker labels match the built-in set 'facial-sing'\n"
    assert stdout.startswith(f"{out}: 3000 frames compensated (svd")
    assert read_c3d(out).labels == read_c3d(src).labels
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.c3d"]   # no report by default


def test_capture_without_a_matching_set(capsys, tmp_path, shared_data):
    src = shared_data / "c3d" / "sample01_Eb015vr.c3d"
    line = one_line_error(capsys, ["capture", "to-fap", str(src), "-o", str(tmp_path / "o.fap")])
    assert line == (f"{src}: the marker labels match no built-in set (paper23, facial-sing); "
                    f"give --markers SET.json (feature-point mapping and regions)")


def test_capture_smoothing_window_out_of_range(capsys, tmp_path, shared_data):
    src = str(shared_data / "c3d" / "Facial-Sing.c3d")
    out = str(tmp_path / "o.c3d")
    assert one_line_error(capsys, ["capture", "compensate", src, "--markers", "facial-sing",
                                   "--smooth", "-1", "-o", out]) == \
        "smoothing window -1 s: must be >= 0 (0 = per frame)"
    assert one_line_error(capsys, ["capture", "compensate", src, "--markers", "facial-sing",
                                   "--smooth", "1000", "-o", out]) == \
        f"{src}: smoothing window 1000 s is 100001 frames at 100 Hz: it must span 5..3000 frames"


# -- encode, mux, decode -----------------------------------------------------------------

def test_raw_mode_names_the_drop_other_flag(capsys, tmp_path, joy_fap):
    expected = (f"{joy_fap}: frame 0, FAP 31: the raw stream carries only FAPs 1, 2, 19-22 "
                "and 48-50; --drop-other drops the others")
    assert one_line_error(capsys, ["encode", str(joy_fap), "--mode", "raw",
                                   "-o", str(tmp_path / "j.raw")]) == expected
    assert one_line_error(capsys, ["mux", "--faps", str(joy_fap), "--fap-codec", "raw",
                                   "-o", str(tmp_path / "j.vrt")]) == expected
    assert main(["mux", "--faps", str(joy_fap), "--fap-codec", "raw", "--drop-other",
                 "-o", str(tmp_path / "j.vrt")]) == 0


@pytest.mark.parametrize("argv, why", [
    (["--mode", "dct", "--quant", "99"], "fap_quant 99 outside 0..31"),
    (["--mode", "dct", "--intra", "-1"], "intra_period must be >= 0"),
    (["--quant", "99"], "fap_quant 99 outside 0..31"),
    (["--frame-rate", "0"], "--frame-rate 0: must be positive"),
    (["--epf", "x.epf", "--mode", "raw"], "--epf needs --mode arith"),
])
def test_encode_option_errors(capsys, tmp_path, joy_fap, argv, why):
    assert one_line_error(capsys, ["encode", str(joy_fap), *argv,
                                   "-o", str(tmp_path / "j.fba")]) == why


def test_decode_summary_grammar(capsys, tmp_path, joy_fap):
    fba, dct = tmp_path / "j.fba", tmp_path / "d.fba"
    assert main(["encode", str(joy_fap), "-o", str(fba)]) == 0
    assert main(["encode", str(joy_fap), "--mode", "dct", "-o", str(dct)]) == 0
    capsys.readouterr()
    out = tmp_path / "back.fap"
    assert main(["decode", str(fba), "-o", str(out)]) == 0
    assert main(["decode", str(dct), "-o", str(out)]) == 0
    assert main(["decode", str(joy_fap), "-o", str(out)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"{out}: 20 frames decoded from an FBA stream (arithmetic coding)",
        f"{out}: 20 frames decoded from an FBA stream (DCT)",
        f"{out}: 20 frames decoded from an ASCII .fap file"]


def test_output_that_exists_as_a_file(capsys, tmp_path, joy_fap):
    vrt, taken = tmp_path / "j.vrt", tmp_path / "taken"
    taken.write_text("x")
    assert main(["mux", "--faps", str(joy_fap), "-o", str(vrt)]) == 0
    capsys.readouterr()
    assert one_line_error(capsys, ["demux", str(vrt), "-o", str(taken)]) == \
        f"-o {taken}: a file is there; demux writes a directory of streams"
    assert taken.read_text() == "x"


def test_missing_head_mesh_is_no_such_file(capsys, tmp_path, joy_fap):
    missing = tmp_path / "nosuch.ply"
    assert one_line_error(capsys, ["head", "show", str(missing)]) == \
        f"No such file or directory: {missing}"
    assert one_line_error(capsys, ["render", str(joy_fap), "--head", str(missing),
                                   "--frames", "1", "-o", str(tmp_path / "out")]) == \
        f"No such file or directory: {missing}"


def test_opus_bit_rate_out_of_range(capsys, tmp_path, joy_fap):
    assert one_line_error(capsys, [
        "mux", "--faps", str(joy_fap), "--speech", SPEECH, "--speech-codec", "opus",
        "--speech-bitrate", "5", "-o", str(tmp_path / "j.vrt")]) == \
        "Opus bit rate 5 bit/s outside what libopus encodes (500..512000)"


# -- argument errors, --help --------------------------------------------------------------

def test_argument_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["talk", SPEECH])
    assert exit_.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and err == ("mpeg4fa talk: error: the following arguments are required: "
                                 "-o/--output (see mpeg4fa talk --help)\n")


HELP_PAGES = [[c] for c in command_names()] + [
    ["head", a] for a in ("build", "default", "generic", "show")] + [
    ["capture", a] for a in ("compensate", "to-fap")]


@pytest.mark.parametrize("argv", HELP_PAGES, ids=" ".join)
def test_help_shows_no_rst_markup(capsys, argv):
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: mpeg4fa {' '.join(argv)}") and "``" not in text


def test_markers_and_report_help(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")       # argparse wraps at hyphens otherwise
    with pytest.raises(SystemExit):
        main(["capture", "compensate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "[--report OUT.json]" in text and "paper23, facial-sing" in text


# -- inspect -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def talk_files(tmp_path_factory, joy_fap) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inspect")
    files = {"fba": d / "j.fba", "vrt": d / "j.vrt", "asf": d / "j.asf"}
    assert main(["encode", str(joy_fap), "-o", str(files["fba"])]) == 0
    for kind in ("vrt", "asf"):
        assert main(["mux", "--faps", str(joy_fap), "--speech", SPEECH,
                     "-o", str(files[kind])]) == 0
    return files


def test_inspect_text_has_units_and_rounding(capsys, monkeypatch, talk_files):
    monkeypatch.setenv("COLUMNS", "80")
    capsys.readouterr()
    assert main(["inspect", str(talk_files["fba"]), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["bitrate"] == 8 * info["bytes"] / info["duration"]      # bit/s, full precision
    assert main(["inspect", str(talk_files["fba"])]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert f"bitrate: {info['bitrate'] / 1000:.2f} kbit/s" in lines
    assert "frame_rate: 10 fps" in lines and "duration: 2.000 s" in lines
    for kind in ("vrt", "asf"):
        assert main(["inspect", str(talk_files[kind])]) == 0
        text = capsys.readouterr().out
        assert re.search(r"^bitrate: \d+\.\d\d kbit/s$", text, re.M)
        assert re.search(r"^size: \d+ bytes$", text, re.M)
        assert not re.search(r"\d\.\d{5,}", text), text      # no long floats in text
        assert "sample_rate=8000 Hz" in text


def test_inspect_stream_tables_stay_readable_when_piped(talk_files):
    for kind in ("vrt", "asf"):
        r = run_script("inspect", str(talk_files[kind]), env={**os.environ, "COLUMNS": "80"})
        assert r.returncode == 0 and r.stderr == ""
        lines = r.stdout.splitlines()
        assert all(len(line) <= 80 for line in lines)
        assert "…" not in r.stdout                              # no truncated cells
        assert "streams:" in lines and any("codec=g723_1" in line for line in lines)


def test_inspect_into_a_closed_pipe_is_quiet(shared_data):
    big = shared_data / "c3d" / "Facial-Sing.c3d"
    proc = subprocess.Popen([str(SCRIPT), "inspect", str(big), "--show-frames", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"{"
    proc.stdout.close()                      # like `| head -1`
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=120) == 0 and err == ""


# -- progress ----------------------------------------------------------------------------

def _with_tty_stderr(argv: list[str]) -> tuple[int, str, str]:
    """Run the console script with stderr on a pseudo-terminal (as in an interactive
    shell) and stdout piped; returns the exit code, stdout and what the terminal showed."""
    master, slave = pty.openpty()
    env = {**os.environ, "COLUMNS": "100", "TERM": "xterm"}
    proc = subprocess.Popen([str(SCRIPT), *argv], stdout=subprocess.PIPE, stderr=slave,
                            env=env)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:                      # EIO: the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    out = proc.stdout.read().decode()
    proc.stdout.close()
    return proc.wait(timeout=120), out, shown.decode(errors="replace")


def test_capture_shows_progress_on_a_terminal_only(tmp_path, shared_data):
    src = str(shared_data / "c3d" / "Facial-Sing.c3d")
    rc, out, shown = _with_tty_stderr(["capture", "compensate", src,
                                       "-o", str(tmp_path / "o.c3d")])
    assert rc == 0 and out.startswith(f"{tmp_path / 'o.c3d'}: 3000 frames")
    assert "fitting the head motion" in shown and "━" in shown
    piped = run_script("capture", "compensate", src, "-o", str(tmp_path / "p.c3d"))
    assert piped.returncode == 0
    assert piped.stderr == f"{src}: the marker labels match the built-in set 'facial-sing'\n"


def test_conformance_shows_progress_per_entry(tmp_path):
    manifest = json.loads((DEFAULT_DIR / "manifest.json").read_text())
    entries = [e for e in manifest["entries"] if e.get("kind") == "fba-golden"][:2]
    for e in entries:                        # absolute paths: the copy lives elsewhere
        for key in ("source", "stream", "expected"):
            e[key] = str(DEFAULT_DIR / e[key])
    (tmp_path / "manifest.json").write_text(json.dumps({**manifest, "entries": entries}))
    rc, out, shown = _with_tty_stderr(["conformance", str(tmp_path)])
    assert rc == 0 and "2/2 entries passed" in out
    assert all(e["name"] in shown for e in entries) and "━" in shown
    quiet = run_script("conformance", str(tmp_path))
    assert quiet.returncode == 0 and quiet.stderr == ""
