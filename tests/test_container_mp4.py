"""MP4 talks: the FBA stream as a track beside the speech (and video), checked by our own
reader and by real readers (ffprobe, ffmpeg, MediaInfo's box trace)."""

from __future__ import annotations

import contextlib
import json
import re
import shutil
import struct
import subprocess

import pytest

from mpeg4fa.cli import main
from mpeg4fa.container.mp4 import boxes as b
from mpeg4fa.container.mp4 import descriptors as d
from mpeg4fa.container.mp4.fba import cut_fba, fba_track
from mpeg4fa.container.mp4.file import parse_mp4, read_mp4, write_mp4
from mpeg4fa.container.mp4.talk import read_talk_mp4
from mpeg4fa.container.payloads import fap_stream_bytes, fap_track
from mpeg4fa.errors import Mp4Error
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.speech.audio import save_wav
from mpeg4fa.speech.silence import speech_like_signal

SPEECH_SECONDS = 4.0


def tool(name: str) -> str:
    path = shutil.which(name)
    assert path, f"{name} missing: run scripts/install-system-packages.sh"
    return path


def run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, shared_data):
    d = tmp_path_factory.mktemp("mp4")
    save_wav(d / "speech.wav", speech_like_signal(SPEECH_SECONDS, 16000, ((1.5, 2.5),)), 16000)
    visage = shared_data / "fba" / "visage-ref" / "vreng_joy.q31.fba"
    ours = d / "anger.fba"  # one access unit per frame (plane start code before each)
    anger = read_fap(shared_data / "fap" / "xface" / "anger.fap")
    ours.write_bytes(fap_stream_bytes(fap_track(anger, "arith")))
    dct = d / "anger-dct.fba"  # one access unit per DCT segment (up to 16 frames each)
    dct.write_bytes(fap_stream_bytes(fap_track(anger, "dct")))
    return {"dir": d, "wav": d / "speech.wav", "visage": visage, "ours": ours, "dct": dct}


#: The MP4s every real-reader test runs on: (FBA input, speech codec, rendered video).
WRITTEN = {"ours_opus": ("ours", "opus", False), "visage_aac": ("visage", "aac", False),
           "ours_video": ("ours", "opus", True), "dct_opus": ("dct", "opus", False)}


@pytest.fixture(scope="module")
def muxed(inputs):
    """MP4s written by ``mpeg4fa mux`` from both kinds of .fba, both speech codecs, with
    and without the rendered video."""
    out = {}
    for name, (fba, codec, video) in WRITTEN.items():
        path = inputs["dir"] / f"{name}.mp4"
        extra = ["--video", "--size", "64"] if video else []
        assert main(["mux", "--faps", str(inputs[fba]), "--speech", str(inputs["wav"]),
                     "--speech-codec", codec, *extra, "-o", str(path)]) == 0
        out[name] = (path, inputs[fba])
    return out


def fba_facts(fba_path) -> tuple[int, float]:
    """Samples and seconds the FBA track of ``fba_path`` must have (worked out from the
    decoded stream: one sample per run of planes between plane start codes)."""
    data = fba_path.read_bytes()
    result = decode_fba(data)
    samples = 1 + int(result.start_code[1:].sum())
    return samples, result.duration


@pytest.mark.parametrize("name", list(WRITTEN))
def test_demux_gives_fba_back_byte_for_byte(muxed, inputs, name, tmp_path):
    path, fba = muxed[name]
    assert main(["demux", str(path), "-o", str(tmp_path)]) == 0
    assert (tmp_path / "faps.fba").read_bytes() == fba.read_bytes()
    speech = read_mp4(tmp_path / "speech.mp4").tracks[0]
    assert speech.samples == read_talk_mp4(path).speech.samples
    assert (tmp_path / "speech.wav").stat().st_size > 16000


def test_fba_track_samples_and_sync(muxed, inputs):
    talk = read_talk_mp4(muxed["ours_opus"][0])
    data = inputs["ours"].read_bytes()
    result = decode_fba(data)
    assert len(talk.fba.samples) == len(result)  # one sample per frame
    # each sample is its frame's access unit without the plane start code
    starts = [data.index(b"\0\0\x01\xbb", int(o) // 8) for o in result.bit_offset]
    ends = starts[1:] + [len(data)]
    assert [s.data for s in talk.fba.samples] == [data[a + 4:e] for a, e in
                                                  zip(starts, ends, strict=True)]
    assert [s.sync for s in talk.fba.samples] == list(result.is_intra)
    rate = result.frame_rates[0]
    assert talk.fba.timescale / talk.fba.samples[0].duration == rate
    assert [s.dts for s in talk.fba.samples] == [round(p * rate) for p in result.pts]
    es = d.EsDescriptor.parse(b.Reader(talk.fba.esds().descriptor))
    assert (es.decoder.stream_type, es.decoder.object_type) == (4, 0x20)
    info = es.decoder.specific_info
    assert info[:4] == b"\0\0\x01\xb0" and info[4] == 0x61  # Simple Face Animation @ L1
    assert info[5:10] == b"\0\0\x01\xb5\x23"  # visual object, type 4 (FBA)
    assert info[10:14] == b"\0\0\x01\xba"
    visage = read_talk_mp4(muxed["visage_aac"][0])
    samples, seconds = fba_facts(inputs["visage"])
    assert len(visage.fba.samples) == samples and abs(visage.fba.seconds - seconds) < 1e-9


@pytest.mark.parametrize("name", list(WRITTEN))
def test_ffprobe_and_ffmpeg(muxed, name):
    path, fba = muxed[name]
    _, codec, video = WRITTEN[name]
    samples, seconds = fba_facts(fba)
    probe = run(tool("ffprobe"), "-v", "error", "-show_streams", "-of", "json", str(path))
    assert probe.returncode == 0 and probe.stderr == ""
    streams = json.loads(probe.stdout)["streams"]
    by_type = {t: [s for s in streams if s["codec_type"] == t] for t in ("audio", "data",
                                                                         "video")}
    audio, data = by_type["audio"], by_type["data"]
    assert len(audio) == 1 and audio[0]["codec_name"] == codec
    assert len(data) == 1 and int(data[0]["nb_frames"]) == samples
    assert abs(float(data[0]["duration"]) - seconds) < 1e-3
    assert abs(float(audio[0]["duration"]) - SPEECH_SECONDS) < 0.15
    assert [s["codec_name"] for s in by_type["video"]] == (["h264"] if video else [])
    if video:
        assert int(by_type["video"][0]["nb_frames"]) == len(decode_fba(fba.read_bytes()))
    maps = ["-map", "0:a", *(["-map", "0:v"] if video else [])]
    decode = run(tool("ffmpeg"), "-v", "error", "-i", str(path), *maps, "-f", "null", "-")
    assert decode.returncode == 0 and decode.stderr == ""


def test_ffprobe_times_dct_samples_by_their_segments(muxed, inputs):
    """A DCT segment's plane stands for up to 16 frames: its sample starts at the
    segment's first frame and lasts until the next segment (ffprobe's packet times)."""
    path, fba = muxed["dct_opus"]
    result = decode_fba(fba.read_bytes())
    planes = [i for i in range(len(result)) if result.bits[i]]
    assert len(planes) < len(result) / 10  # 25 fps, intra every 48 frames: 16-frame segments
    probe = run(tool("ffprobe"), "-v", "error", "-select_streams", "d", "-show_packets",
                "-of", "json", str(path))
    assert probe.returncode == 0 and probe.stderr == ""
    packets = json.loads(probe.stdout)["packets"]
    rate = float(result.frame_rates[0])
    frames = [round(float(result.pts[i]) * rate) for i in planes]
    assert [round(float(p["pts_time"]) * rate) for p in packets] == frames
    ends = frames[1:] + [round(result.duration * rate)]
    assert [round(float(p["duration_time"]) * rate) for p in packets] == [
        e - f for f, e in zip(frames, ends, strict=True)]
    lasts = [e - f for f, e in zip(frames, ends, strict=True)]
    assert max(lasts) == 16 and sum(lasts) == len(result)


@pytest.mark.parametrize("name", list(WRITTEN))
def test_mediainfo(muxed, name):
    path, fba = muxed[name]
    _, codec, video = WRITTEN[name]
    samples, seconds = fba_facts(fba)
    out = run(tool("mediainfo"), "--Output=JSON", str(path))
    tracks = json.loads(out.stdout)["media"]["track"]
    other = [t for t in tracks if t["@type"] == "Other"]
    audio = [t for t in tracks if t["@type"] == "Audio"]
    assert len(other) == 1 and other[0]["Format"] == "mp4s-20"
    assert int(other[0]["FrameCount"]) == samples
    assert abs(float(other[0]["Duration"]) - seconds) < 1e-3
    assert audio[0]["Format"] == {"opus": "Opus", "aac": "AAC"}[codec]
    assert [t["Format"] for t in tracks if t["@type"] == "Video"] == (["AVC"] if video else [])


def _our_boxes(data: bytes) -> list[tuple[int, bytes]]:
    """(offset, type) of every box, by our parser, walking the tree."""
    out = []

    def walk(r: b.Reader, container: bool) -> None:
        while r.left >= 8:
            start = r.base + r.pos
            size, kind = struct.unpack(">I4s", r.data[r.pos:r.pos + 8])
            out.append((start, kind))
            body = r.sub(size)
            body.pos = 8
            if kind in (b"moov", b"trak", b"mdia", b"minf", b"dinf", b"stbl", b"edts"):
                walk(b.Reader(body.data[8:], body.base + 8), True)
            elif kind == b"stsd":
                walk(b.Reader(body.data[16:], body.base + 16), True)

    walk(b.Reader(data), True)
    return out


@pytest.mark.parametrize("name", list(WRITTEN))
def test_mediainfo_box_trace_matches_our_layout(muxed, name):
    """MediaInfo's own parser finds every box we wrote at the offset we wrote it."""
    path, _ = muxed[name]
    trace = run(tool("mediainfo"), "--Details=1", str(path)).stdout
    # MediaInfo pads offsets to the width of the file size (3 hex digits below 4 KiB)
    found = {(int(m.group(1), 16) - 4, m.group(2).encode())
             for m in re.finditer(r"^([0-9A-F]{3,})\s+Name:\s+(\S{4})\s*$", trace, re.M)}
    ours = _our_boxes(path.read_bytes())
    # the sample entries' names are not printed as "Name:" lines; all other boxes are
    expected = {(o, k) for o, k in ours if k not in (b"mp4s", b"mp4a", b"Opus", b"avc1")}
    assert len(expected) > 30 and expected <= found
    assert "fba_object_start" in trace and "visual_object_type:         4" in trace
    assert "Simple Face Animation@L1" in trace


def test_inspect_json(muxed, capsys):
    path, fba = muxed["ours_opus"]
    capsys.readouterr()
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "mp4" and info["fba_track"] is not None
    fba_info = next(t for t in info["tracks"] if t["type"] == "fba")
    result = decode_fba(fba.read_bytes())
    assert fba_info["samples"] == len(result)
    assert fba_info["sync_samples"] == int(result.is_intra.sum())
    # the 5 configuration bytes are in the esds, the plane start codes are left out
    assert fba_info["bytes"] + 5 + 4 * len(result) == len(fba.read_bytes())
    assert fba_info["object_type"] == 0x20 and fba_info["profile_level"] == 0x61
    assert info["visual_profile_level"] == 0x61
    assert info["payload_bytes"] + info["overhead_bytes"] == path.stat().st_size


def test_decode_and_render_accept_mp4(muxed, tmp_path):
    path, fba = muxed["ours_opus"]
    assert main(["decode", str(path), "-o", str(tmp_path / "x.fap")]) == 0
    expected = decode_fba(fba.read_bytes()).sequence
    got = read_fap(tmp_path / "x.fap")
    assert len(got) == len(expected)
    assert (got.mask == expected.mask).all()
    assert main(["render", str(path), "--size", "64", "-o", str(tmp_path / "r.mp4")]) == 0
    video = read_mp4(tmp_path / "r.mp4")
    kinds = sorted(t.handler for t in video.tracks)
    assert kinds == [b"soun", b"vide"]  # the MP4's speech goes with the picture
    assert len(next(t for t in video.tracks if t.handler == b"vide").samples) == len(expected)


def test_foreign_and_damaged_mp4(muxed, tmp_path, capsys):
    foreign = tmp_path / "h264.mp4"
    made = run(tool("ffmpeg"), "-v", "error", "-f", "lavfi", "-i",
               "testsrc=size=64x64:rate=10:duration=1", "-c:v", "libx264", "-pix_fmt",
               "yuv420p", str(foreign))
    assert made.returncode == 0, made.stderr
    f = read_mp4(foreign)
    assert [t.codec for t in f.tracks] == ["avc1"] and len(f.tracks[0].samples) == 10
    capsys.readouterr()
    assert main(["inspect", str(foreign), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fba_track"] is None
    for cmd in (["demux", str(foreign), "-o", str(tmp_path / "x")],
                ["decode", str(foreign), "-o", str(tmp_path / "x.fap")]):
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no FBA track" in err[0]
    data = muxed["ours_opus"][0].read_bytes()
    for cut in (7, 100, len(data) // 2, len(data) - 3):
        bad = tmp_path / f"cut{cut}.mp4"
        bad.write_bytes(data[:cut])
        with pytest.raises(Mp4Error):
            read_mp4(bad)
        assert main(["inspect", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(bad) in err[0] and "error" in err[0]
    moov = data.index(b"moov") - 4
    damaged = bytearray(data)
    damaged[moov:moov + 4] = struct.pack(">I", 0xFFFFFF00)  # moov size beyond the file
    with pytest.raises(Mp4Error, match=f"at byte {moov}"):
        parse_mp4(bytes(damaged))
    stsz = data.index(b"stz2")
    damaged = bytearray(data)
    damaged[stsz + 8:stsz + 12] = struct.pack(">I", 0x7FFFFFFF)  # sample count
    with pytest.raises(Mp4Error):
        parse_mp4(bytes(damaged))


def test_boxes_render_back_what_ffmpeg_wrote(tmp_path):
    """Symmetric parse/render: an MP4 FFmpeg wrote comes back byte for byte."""
    path = tmp_path / "av.mp4"
    made = run(tool("ffmpeg"), "-v", "error", "-f", "lavfi", "-i",
               "testsrc=size=64x64:rate=10:duration=1", "-f", "lavfi", "-i",
               "sine=frequency=300:sample_rate=16000:duration=1", "-c:v", "libx264",
               "-c:a", "aac", "-shortest", str(path))
    assert made.returncode == 0, made.stderr
    data = path.read_bytes()
    assert b.render_boxes(b.parse_file(data)) == data
    f = parse_mp4(data)
    again = parse_mp4(write_mp4(f.tracks))
    for old, new in zip(f.tracks, again.tracks, strict=True):
        assert old.samples == new.samples and old.entry == new.entry
    # a QuickTime movie (its hdlr fields and sound description are not MP4's) reads too
    mov = tmp_path / "pcm.mov"
    made = run(tool("ffmpeg"), "-v", "error", "-f", "lavfi", "-i",
               "sine=frequency=300:sample_rate=16000:duration=1", "-c:a", "pcm_s16le", str(mov))
    assert made.returncode == 0, made.stderr
    data = mov.read_bytes()
    assert b.render_boxes(b.parse_file(data)) == data
    assert sum(len(s.data) for s in parse_mp4(data).tracks[0].samples) == 32000


def test_fba_cut_without_start_codes(shared_data):
    """A bit-concatenated stream (no plane start codes) is one sample covering all frames,
    still byte for byte."""
    data = (shared_data / "fba" / "visage-ref" / "synth_talk.q8.fba").read_bytes()
    result = decode_fba(data)
    config, cuts, rate = cut_fba(data)
    assert config + b"".join(data[c.start:c.end] for c in cuts) == data
    assert sum(c.frames for c in cuts) == round(result.duration * rate)
    track = fba_track(data)
    assert len(track.samples) == len(cuts) == 1 + int(result.start_code[1:].sum())


def test_video_track_is_the_rendered_face(muxed, inputs):
    talk = read_talk_mp4(muxed["ours_video"][0])
    data = inputs["ours"].read_bytes()
    assert talk.fba_bytes() == data
    assert talk.video.codec == "avc1" and len(talk.video.samples) == len(decode_fba(data))
    assert talk.file.iod.visual_profile == 0xFE  # H.264 beside the FBA stream


def test_serve_plays_an_mp4_talk(muxed, tmp_path):
    """``mpeg4fa serve`` lists an MP4 talk, sends it as stored (the browser player demuxes
    it: tests/test_web_mp4.py) and gives the head it is played with (the default head, an
    MP4 carrying none) and that head's rig."""
    import asyncio

    from aiohttp.test_utils import TestClient, TestServer

    from mpeg4fa.container.vrt import read_vrt
    from mpeg4fa.web.server import make_app

    path, _ = muxed["ours_opus"]
    root = tmp_path / "talks"
    root.mkdir()
    (root / "t.mp4").write_bytes(path.read_bytes())

    async def go():
        async with TestClient(TestServer(make_app(root))) as client:
            index = await (await client.get("/api/talks")).json()
            assert [t["name"] for t in index["talks"]] == ["t.mp4"]
            assert {s["type"] for s in index["talks"][0]["streams"]} == {"audio", "fba"}
            r = await client.get("/talks/t.mp4")
            assert r.status == 200 and r.content_type == "video/mp4"
            assert await r.read() == path.read_bytes()
            rig = await client.get("/api/rig/t.mp4")
            assert rig.status == 200 and len((await rig.json())["eyes"]) == 2
            return await (await client.get("/api/head/t.mp4")).read()

    head = read_vrt(asyncio.run(go())).talk
    assert head.head is not None and head.head.texture and head.faps is None


def _mutations(data: bytes, seed: int, count: int):
    """Seeded damaged copies of ``data``: cuts, random bytes, and 32-bit sizes/counts
    overwritten at box headers and table entries (where a parser trusts numbers)."""
    import random

    rng = random.Random(seed)
    fields = [o for o, _ in _our_boxes(data)]
    fields += [o + 12 for o, k in _our_boxes(data) if k in (b"stts", b"stsc", b"stco", b"stss",
                                                            b"stsd", b"dref", b"elst")]
    fields += [o + 16 for o, k in _our_boxes(data) if k in (b"stsz", b"stz2")]
    values = (0, 1, 7, 8, 0xFF, 0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF)
    for _ in range(count):
        bad = bytearray(data)
        kind = rng.randrange(3)
        if kind == 0:
            bad = bad[:rng.randrange(len(bad))]
        elif kind == 1:
            for _ in range(rng.randrange(1, 8)):
                bad[rng.randrange(len(bad))] = rng.randrange(256)
        else:
            pos = rng.choice(fields)
            bad[pos:pos + 4] = struct.pack(">I", rng.choice(values))
        yield bytes(bad)


def test_damaged_mp4s_give_one_line_errors(muxed, tmp_path, capsys):
    """No damaged MP4 makes a command raise, hang or print more than one error line."""
    path, _ = muxed["ours_opus"]
    bad = tmp_path / "bad.mp4"
    outcomes = {0: 0, 2: 0}
    for i, data in enumerate(_mutations(path.read_bytes(), 18, 300)):
        bad.write_bytes(data)
        with contextlib.suppress(Mp4Error):
            parse_mp4(data)
        cmds = [["inspect", str(bad), "--json"], ["decode", str(bad), "-o", str(tmp_path / "x")]]
        if i % 10 == 0:
            cmds.append(["demux", str(bad), "-o", str(tmp_path / "d")])
        for cmd in cmds:
            code = main(cmd)
            err = capsys.readouterr().err.strip().splitlines()
            assert code in (0, 2), (i, cmd)
            outcomes[code] += 1
            if code == 2:
                assert len(err) == 1 and err[0].startswith(f"mpeg4fa {cmd[0]}: error: "), err
    assert outcomes[2] > 100  # most damage is found, not silently read
