"""The one format detector (issue #20 item 2): every file kind mpeg4fa reads is told from
its bytes by ``mpeg4fa.probe.sniff``, and no other module compares a file's leading bytes
or writes a file signature or a codec name of its own."""

from __future__ import annotations

import ast
from pathlib import Path

import av
import numpy as np
import pytest

import mpeg4fa
from mpeg4fa.capture.c3d_io import C3DData
from mpeg4fa.cli import main
from mpeg4fa.container.asf import write_asf
from mpeg4fa.container.mp4.file import Mp4File
from mpeg4fa.container.payloads import fap_track
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt import write_vrt
from mpeg4fa.fap.codecs import fap_codec, fap_codecs
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.fap.synthetic import talking_head
from mpeg4fa.fdp.generic_head import generic_head
from mpeg4fa.probe import (
    FILE_KINDS,
    HEAD_BYTES,
    SIGNATURES,
    describe,
    detect,
    signature,
    sniff,
)

PACKAGE = Path(mpeg4fa.__file__).resolve().parent


def _audio(path: Path, fmt: str, codec: str, rate: int = 16000) -> None:
    """One second of a 440 Hz tone written by FFmpeg (a writer that is not ours)."""
    t = np.arange(rate) / rate
    pcm = (0.3 * np.sin(2 * np.pi * 440 * t) * 32767).astype(np.int16).reshape(1, -1)
    with av.open(str(path), "w", format=fmt) as out:
        stream = out.add_stream(codec, rate=rate, layout="mono")
        frame = av.AudioFrame.from_ndarray(pcm, format="s16", layout="mono")
        frame.sample_rate = rate
        resampler = av.AudioResampler(format=stream.format.name, layout="mono", rate=rate)
        for f in resampler.resample(frame) + resampler.resample(None):
            for packet in stream.encode(f):
                out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)


@pytest.fixture(scope="module")
def samples(tmp_path_factory, shared_data) -> dict[str, Path]:
    """One file of every kind, each under a name that says nothing (``.bin``); third-party
    files and FFmpeg's writers where there are such, ours for our own formats."""
    tmp = tmp_path_factory.mktemp("kinds")
    seq = talking_head(20, 25.0, seed=1)
    out = {}

    def put(kind: str, data: bytes) -> None:
        out[kind] = tmp / f"{kind}.bin"
        out[kind].write_bytes(data)

    put("fap", (shared_data / "fap" / "xface" / "joy.fap").read_bytes())
    put("arith", (shared_data / "fba" / "visage-ref" / "xface_anger.q8.fba").read_bytes())
    put("dct", fap_codec("dct").encode(seq))
    put("raw", fap_codec("raw").encode(seq))
    put("c3d", (shared_data / "c3d" / "sample16_basketball.c3d").read_bytes())
    put("head", generic_head().to_bytes())
    talk = Talk(faps=fap_track(seq), title="t")
    write_vrt(talk, tmp / "vrt.bin")
    write_asf(talk, tmp / "asf.bin")
    out["vrt"], out["asf"] = tmp / "vrt.bin", tmp / "asf.bin"
    for kind, fmt, codec in (("mp4", "mp4", "aac"), ("wav", "wav", "pcm_s16le"),
                             ("flac", "flac", "flac"), ("ogg", "ogg", "libopus"),
                             ("aiff", "aiff", "pcm_s16be"), ("mp3", "mp3", "libmp3lame")):
        out[kind] = tmp / f"{kind}.bin"
        _audio(out[kind], fmt, codec, 48000 if codec == "libopus" else 16000)
    return out


def test_the_table_covers_every_kind_the_detector_returns(samples):
    assert set(samples) == set(FILE_KINDS) | set(fap_codecs())


@pytest.mark.parametrize("kind", sorted(set(FILE_KINDS) | {"arith", "dct", "raw"}))
def test_every_kind_is_told_from_its_bytes(kind, samples):
    path = samples[kind]
    head = path.read_bytes()[:HEAD_BYTES]
    assert sniff(head, str(path)) == kind
    assert sniff(head) == kind  # the name plays no part
    assert describe(kind)
    if FILE_KINDS.get(kind) is not None and FILE_KINDS[kind].prober is None:
        with pytest.raises(mpeg4fa.FileFormatError, match="not a file mpeg4fa reads"):
            detect(path)
        return
    record = mpeg4fa.open(path)
    expected = {"vrt": Talk, "asf": Talk, "c3d": C3DData, "mp4": Mp4File}.get(kind)
    if kind in FILE_KINDS and FILE_KINDS[kind].prober == "mpeg4fa.speech.audio":
        assert isinstance(record, np.ndarray) and record.dtype == np.float32
        assert abs(len(record) - 16000) < 1200  # one second at 16 kHz (codec padding aside)
    elif expected is not None:
        assert isinstance(record, expected)
    else:
        assert isinstance(record, FapSequence) and len(record) > 0


def test_inspect_describes_audio(samples, capsys):
    assert main(["inspect", "--json", str(samples["flac"])]) == 0
    info = capsys.readouterr().out
    assert '"codec": "flac"' in info and '"sample_rate": 16000' in info


def test_files_of_no_kind_are_not_claimed():
    for data in (b"", b"\x89PNG\r\n\x1a\n" + bytes(100), b"hello world\n", bytes(4096),
                 b"# only a comment\n", b"RIFF\0\0\0\0AVI LIST"):
        assert sniff(data) is None, data


def test_a_reader_names_what_it_was_given_instead(samples, capsys):
    """The CLI's readers ask the one detector and say what the file is."""
    assert main(["demux", str(samples["raw"]), "-o", str(samples["raw"].parent / "d")]) == 2
    assert "a raw FAP stream, not a container" in capsys.readouterr().err
    assert main(["decode", str(samples["wav"]), "-o", str(samples["wav"].parent / "x.fap")]) == 2
    assert "a WAV audio file: not a FAP stream" in capsys.readouterr().err


# -- one place for each signature and codec name ------------------------------------------
def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path.relative_to(PACKAGE.parent).as_posix(), ast.parse(path.read_text())


def _is_leading_slice(node: ast.AST) -> bool:
    """``x[:n]`` or ``x[0:n]``: a value's first bytes."""
    return (isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Slice)
            and (node.slice.lower is None
                 or isinstance(node.slice.lower, ast.Constant) and node.slice.lower.value == 0))


#: Leading-byte comparisons that are not file signatures: markers inside a stream.
IN_STREAM_MARKERS = {
    ("mpeg4fa/container/vrt/packets.py", "SYNC"),  # the sync word of every VRT packet
    ("mpeg4fa/speech/codecs.py", "b'OpusHead'"),  # an Opus codec configuration (RFC 7845)
}


def test_no_other_module_compares_leading_bytes():
    found = set()
    for name, tree in _modules():
        if name == "mpeg4fa/probe.py":
            continue
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            if any(map(_is_leading_slice, sides)):
                others = [s for s in sides if not _is_leading_slice(s)]
                found |= {(name, ast.unparse(o)) for o in others
                          if isinstance(o, ast.Constant) and isinstance(o.value, bytes)
                          or isinstance(o, (ast.Name, ast.Attribute))
                          and ast.unparse(o).split(".")[-1].isupper()}
    assert found == IN_STREAM_MARKERS


def test_each_signature_and_codec_name_is_written_once():
    magic = {m for parts in SIGNATURES.values() for _, m in parts}
    asf = signature("asf")
    guid_text = "75B22630-668E-11CF-A6D9-00AA0062CE6C"
    where: dict[object, set[str]] = {}
    for name, tree in _modules():
        for node in ast.walk(tree):
            if not isinstance(node, ast.Constant):
                continue
            v = node.value
            if isinstance(v, bytes) and (v in magic or asf in v):
                where.setdefault(v, set()).add(name)
            elif isinstance(v, str) and (v == "arith" or guid_text in v.upper()
                                         or asf.hex() in v.lower()):
                where.setdefault(guid_text if guid_text in v.upper() or asf.hex() in v.lower()
                                 else v, set()).add(name)
    assert where.pop("arith") == {"mpeg4fa/fap/codecs.py"}  # the codec names: fap.codecs
    assert where.pop(guid_text) == {"mpeg4fa/probe.py"}
    assert all(files == {"mpeg4fa/probe.py"} for files in where.values()), where
    assert set(where) == magic - {asf}
