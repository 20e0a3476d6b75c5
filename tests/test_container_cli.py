"""``mpeg4fa mux`` / ``demux`` / ``inspect`` on .vrt and .asf, with a real FAP file, real
speech encoding and the default head."""

from __future__ import annotations

import json

import av
import pytest

from mpeg4fa.animation.individualise import default_head
from mpeg4fa.cli import main
from mpeg4fa.container.files import read_talk
from mpeg4fa.container.payloads import fap_sequence, fap_stream_bytes, fap_track, head_assets
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.speech.audio import save_wav
from mpeg4fa.speech.silence import speech_like_signal


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, shared_data):
    d = tmp_path_factory.mktemp("mux")
    save_wav(d / "speech.wav", speech_like_signal(4.0, 16000, ((1.5, 2.5),)), 16000)
    return shared_data / "fap" / "xface" / "anger.fap", d / "speech.wav", d


@pytest.mark.parametrize("suffix", [".vrt", ".asf"])
def test_mux_demux_inspect(inputs, suffix, capsys):
    fap, wav, d = inputs
    out = d / f"talk{suffix}"
    assert main(["mux", "--faps", str(fap), "--speech", str(wav), "-o", str(out)]) == 0
    talk = read_talk(out)
    expected = fap_track(read_fap(fap), "arith")
    assert talk.faps.units == expected.units and talk.faps.config == expected.config
    assert len(fap_sequence(talk.faps)) == len(read_fap(fap))
    assert talk.head is not None and len(talk.head.texture) > 1000
    # the full texture the muxer was given, also behind a VRT's progressive header
    texture = head_assets(default_head()).texture
    assert talk.head.texture == texture and not talk.head.previews
    assert main(["demux", str(out), "-o", str(d / f"demux{suffix}")]) == 0
    fba = (d / f"demux{suffix}" / "faps.fba").read_bytes()
    assert fba == fap_stream_bytes(expected)
    for name in ("speech.wav", "speech.tco", "head.ply", "texture.jpg", "alpha.png"):
        assert (d / f"demux{suffix}" / name).is_file()
    with av.open(str(d / f"demux{suffix}" / "speech.wav")) as c:
        assert abs(float(c.duration) / 1e6 - 4.0) < 0.05
    capsys.readouterr()
    assert main(["inspect", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == suffix[1:] and abs(info["duration"] - 4.32) < 0.5
    kinds = {s["type"]: s for s in info["streams"]}
    assert kinds["audio"]["codec"] == "g723_1" and kinds["data"]["codec"] == "arith"
    assert all(s["bitrate"] > 0 for s in info["streams"])
    assert texture == (d / f"demux{suffix}" / "texture.jpg").read_bytes()
    if suffix == ".vrt":
        # the progressive header (VRT 3): the head model and 48-px previews, the full
        # texture and alpha table among the media
        head = info["head"]
        previews = head["preview_bytes"]
        assert set(previews) == {"texture", "alpha"} and previews["texture"] < 2000
        assert head["texture_bytes"] == len(texture) and not head["incomplete"]
        assert info["header_bytes"] < head["model_bytes"] + sum(previews.values()) + 200
    else:
        assert info["header_bytes"] > len(texture) + 6000


def test_mux_opus_vrt_and_errors(inputs, capsys):
    fap, wav, d = inputs
    out = d / "opus.vrt"
    assert main(["mux", "--faps", str(fap), "--speech", str(wav), "--speech-codec", "opus",
                 "-o", str(out)]) == 0
    assert read_talk(out).speech.codec == "opus"
    assert main(["mux", "--faps", str(fap), "--speech", str(wav), "--speech-codec", "opus",
                 "-o", str(d / "opus.asf")]) == 2
    assert main(["mux", "--faps", str(fap), "--fap-codec", "raw", "-o", str(d / "talk.mp4")]) == 2
    assert main(["mux", "--faps", str(fap), "--video", "-o", str(d / "talk.asf")]) == 2
    bad = d / "bad.vrt"
    bad.write_bytes(out.read_bytes()[:500])
    assert main(["demux", str(bad), "-o", str(d / "bad")]) == 2
    assert "cut at byte 500" in capsys.readouterr().err


def test_mux_with_head_file_and_show_frames(inputs, capsys):
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.payloads import head_from_assets, scaled_head
    from mpeg4fa.fdp.head_model import save_head

    fap, wav, d = inputs
    head = scaled_head(default_head(), 128)
    save_head(head, d / "small.ply")
    out = d / "small.vrt"
    assert main(["mux", "--faps", str(fap), "--head", str(d / "small.ply"), "-o",
                 str(out)]) == 0
    talk = read_talk(out)
    assert talk.speech is None and talk.faps.codec == "arith"
    carried = head_from_assets(talk.head)
    assert carried.texture.shape == head.texture.shape and len(carried.vertices) == \
        len(head.vertices)
    capsys.readouterr()
    assert main(["inspect", str(out), "--json", "--show-frames"]) == 0
    info = json.loads(capsys.readouterr().out)
    kinds = [p["type"] for p in info["packet_list"]]
    assert kinds[:4] == ["StreamInfo", "HeadModelPacket", "TexturePacket", "AlphaPacket"]
    assert kinds[-1] == "EndPacket" and "MediaPacket" in kinds
    offsets = [p["offset"] for p in info["packet_list"]]
    assert offsets[0] == 12 and offsets == sorted(offsets)
