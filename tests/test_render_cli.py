"""`mpeg4fa render`: stills, PNG frames, MP4 with speech from a container, input errors."""

from __future__ import annotations

from fractions import Fraction

import av
import numpy as np
import pytest
from PIL import Image

from mpeg4fa.cli import main
from mpeg4fa.conformance import DEFAULT_DIR
from mpeg4fa.decoder.renderer import held_frames
from mpeg4fa.decoder.still import frame_from_assignments
from mpeg4fa.decoder.video import frame_rate_fraction
from mpeg4fa.errors import FapRangeError
from mpeg4fa.fap.codecs import decode_any

SHORT = "dct/dct_short.fba"  # 5 frames


def test_still_assignments():
    f = frame_from_assignments(["viseme=aa", "expression=joy:40,surprise:20", "3=200",
                                "raise_b_midlip=-50"])
    assert f.viseme.as_tuple() == (10, 10, 63, 0)
    assert f.expression.as_tuple()[:4] == (1, 40, 6, 20)
    assert f.values[2] == 200 and f.values[4] == -50
    assert list(np.flatnonzero(f.mask)) == [0, 1, 2, 4]
    assert frame_from_assignments(["viseme=10,2:20"]).viseme.as_tuple()[:3] == (10, 2, 20)


@pytest.mark.parametrize("item, message", [
    ("viseme=15", "viseme 15"), ("expression=rage:3", "rage"), ("expression=joy:64", "64"),
    ("99=1", "99"), ("3=abc", "number"), ("3", "NAME=VALUE"), ("viseme=1,2:70", "blend"),
])
def test_bad_still_assignments(item, message):
    with pytest.raises(FapRangeError, match=message):
        frame_from_assignments([item])


def test_held_frames_keep_the_last_transmitted_value(project_root):
    seq = decode_any((DEFAULT_DIR / "streams" / "mask_change.fba")
                     .read_bytes())
    held = list(held_frames(seq))
    last = np.zeros(68)
    for frame, out in zip(seq, held, strict=True):
        last = np.where(frame.mask, frame.values, last)
        assert np.array_equal(out.values, last)


def test_still_picture(tmp_path, capsys):
    neutral, face = tmp_path / "n.png", tmp_path / "face.png"
    assert main(["render", "--still", "viseme=0", "-o", str(neutral), "--size", "64",
                 "-q"]) == 0
    assert main(["render", "--still", "viseme=10", "expression=joy:40", "3=200", "-o",
                 str(face), "--size", "64", "--background", "white", "-q"]) == 0
    a, b = np.asarray(Image.open(neutral)), np.asarray(Image.open(face))
    assert a.shape == b.shape == (64, 64, 3)
    assert tuple(b[0, 0]) == (255, 255, 255) and tuple(a[0, 0]) == (128, 128, 128)
    assert np.abs(a.astype(int) - b).sum(axis=2)[20:60, 16:48].max() > 60  # mouth moved


def test_png_frames_of_a_stream(tmp_path, project_root):
    out = tmp_path / "frames"
    assert main(["render", str(DEFAULT_DIR / SHORT), "-o", str(out),
                 "--size", "32", "--camera", "orthographic", "-q"]) == 0
    files = sorted(out.glob("frame_*.png"))
    assert [f.name for f in files] == [f"frame_{i:06d}.png" for i in range(5)]
    assert np.asarray(Image.open(files[0])).shape == (32, 32, 3)


@pytest.mark.parametrize("container", ["vrt", "asf"])
def test_mp4_with_the_speech_of_a_container(tmp_path, container):
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.asf.mux import write_asf
    from mpeg4fa.container.payloads import fap_track, head_assets
    from mpeg4fa.container.talk import Talk
    from mpeg4fa.container.vrt import write_vrt
    from mpeg4fa.fap.sequence import FapSequence
    from mpeg4fa.speech.codecs import encode_speech

    seq = FapSequence.empty(25, 25.0)
    seq.mask[:, 2] = True
    seq.values[:, 2] = np.arange(25) * 10
    t = np.arange(8000) / 8000
    speech = encode_speech((0.4 * np.sin(2 * np.pi * 300 * t)).astype(np.float32), 8000)
    path = tmp_path / f"talk.{container}"
    write = write_vrt if container == "vrt" else write_asf
    # the VRT also carries the head (texture scaled to 256 px), which the renderer then uses
    head = head_assets(default_head()) if container == "vrt" else None
    write(Talk(speech=speech, faps=fap_track(seq, "arith"), head=head, title="test"), path)
    out = tmp_path / "talk.mp4"
    assert main(["render", str(path), "-o", str(out), "--size", "48", "-q"]) == 0
    with av.open(str(out)) as c:
        kinds = sorted(s.type for s in c.streams)
        assert kinds == ["audio", "video"]
        assert c.streams.video[0].codec_context.name == "h264"
        assert sum(1 for _ in c.decode(video=0)) == 25
    with av.open(str(out)) as c:
        audio = np.concatenate([f.to_ndarray().ravel() for f in c.decode(audio=0)])
        rate = c.streams.audio[0].rate
    assert rate == 8000 and abs(len(audio) / rate - 1.0) < 0.2  # the 1 s of speech
    assert np.sqrt(np.mean(audio[1000:7000] ** 2)) > 0.05  # and not silence
    assert frame_rate_fraction(30000 / 1001) == Fraction(30000, 1001)
    assert frame_rate_fraction(25.0) == 25


@pytest.mark.parametrize("args, message", [
    (["render", "-o", "x.mp4"], "input file"),
    (["render", "{missing}", "-o", "x.mp4"], "No such file"),
    (["render", "{junk}", "-o", "x.mp4"], "not a FAP stream"),
    (["render", "{short}", "-o", "x.avi"], ".mp4 file or a directory"),
    (["render", "{short}", "-o", "x.mp4", "--size", "33"], "even frame size"),
    (["render", "{short}", "-o", "x.mp4", "--size", "8"], "16.."),
    (["render", "--still", "viseme=1", "-o", "x.jpg"], ".png"),
    (["render", "--still", "viseme=1", "-o", "x.png", "--background", "nope"], "neither"),
])
def test_bad_invocations_exit_2(tmp_path, project_root, capsys, args, message):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00\x01garbage" * 10)
    subst = {"{missing}": str(tmp_path / "missing.fap"), "{junk}": str(junk),
             "{short}": str(DEFAULT_DIR / SHORT)}
    args = [subst.get(a, a) for a in args]
    args = [str(tmp_path / a) if a.startswith("x.") else a for a in args]
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_still_with_a_head_file(tmp_path):
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.fdp.head_model import save_head

    save_head(default_head(), tmp_path / "head.ply")
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", "--still", "viseme=aa", "-o", str(a), "--size", "48", "-q"]) == 0
    assert main(["render", "--still", "viseme=aa", "-o", str(b), "--size", "48", "-q",
                 "--head", str(tmp_path / "head.ply")]) == 0
    assert np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b)))


def test_mp4_keeps_skipped_frames_in_time(tmp_path, project_root):
    stream = DEFAULT_DIR / "streams" / "skip_frames.fba"
    seq = decode_any(stream.read_bytes())
    out = tmp_path / "skips.mp4"
    assert main(["render", str(stream), "-o", str(out), "--size", "32", "-q"]) == 0
    with av.open(str(out)) as c:
        v = c.streams.video[0]
        pts = [f.pts for f in c.decode(video=0)]
        tb = v.time_base
    rate = frame_rate_fraction(seq.frame_rate)
    want = [int((n - seq.frame_numbers[0]) / rate / tb) for n in seq.frame_numbers]
    assert pts == want and pts[-1] > len(seq)  # the gaps are kept, not squeezed out
