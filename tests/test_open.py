"""One codec table and one format detector (issue #20 item 2): the FAP codec entries,
``mpeg4fa.open`` on every kind of file, told apart by bytes only."""

from __future__ import annotations

import pytest

import mpeg4fa
from mpeg4fa.capture.c3d_io import C3DData, read_c3d
from mpeg4fa.conformance import DEFAULT_DIR
from mpeg4fa.container.asf import read_asf, write_asf
from mpeg4fa.container.payloads import fap_track
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt import read_vrt, write_vrt
from mpeg4fa.fap.codecs import (
    FapCodecError,
    decode_any,
    detect_fap_stream,
    fap_codec,
    fap_codec_by_id,
    fap_codecs,
    fba_mode,
)
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.synthetic import talking_head
from mpeg4fa.probe import probe


@pytest.fixture(scope="module")
def crystal():
    """The paper's nine high-level FAPs (what every codec, raw included, carries)."""
    return talking_head(40, 25.0, seed=3)


def test_the_table_names_every_codec_once():
    codecs = fap_codecs()
    assert list(codecs) == ["arith", "dct", "raw"]
    assert sorted(c.id for c in codecs.values()) == [1, 2, 3]
    for codec in codecs.values():
        assert fap_codec_by_id(codec.id) is codec
    assert fap_codec_by_id(9) is None
    with pytest.raises(FapCodecError, match="unknown FAP codec 'zip'"):
        fap_codec("zip")


@pytest.mark.parametrize("name", ["arith", "dct", "raw"])
def test_each_entry_encodes_is_told_by_its_bytes_and_decodes(name, crystal):
    codec = fap_codec(name)
    data = codec.encode(crystal)
    assert detect_fap_stream(data) == name
    decoded = codec.decode(data, "strict")
    assert decoded.equals(decode_any(data))
    config, units = codec.encode_packets(crystal)
    # one unit per coded frame, or per plane (a DCT plane stands for its segment's frames)
    index = [u.index for u in units]
    assert index == sorted(set(index)) and index[0] == 0 and index[-1] < len(crystal)
    assert len(units) == (len(crystal) if name != "dct" else -(-len(crystal) // 16))
    assert codec.decode(codec.stream_bytes(config, units), "strict").equals(decoded,
                                                                             frame_numbers=False)


@pytest.mark.parametrize("name", ["arith", "dct"])
def test_the_fba_modes_are_told_apart_by_the_first_coding_type(name, crystal):
    data = fap_codec(name).encode(crystal)
    assert fap_codec(name).coding_type == {"arith": 0, "dct": 1}[name]
    assert fba_mode(data) == name
    # a stream whose first frame cannot be read: still FBA, taken to be the common mode
    assert fba_mode(data[:6]) == "arith" == detect_fap_stream(data[:6])


def test_an_entry_refuses_the_options_its_codec_does_not_have(crystal):
    from mpeg4fa.fap.fba.rate_control import RateControlOptions

    control = RateControlOptions(max_error=0.5)
    with pytest.raises(FapCodecError, match="^the raw FAP stream has no quantiser$"):
        fap_codec("raw").encode_packets(crystal, quant=4)
    with pytest.raises(FapCodecError, match="^the raw FAP stream has no rate control$"):
        fap_codec("raw").encode_packets(crystal, rate_control=control)
    with pytest.raises(FapCodecError, match="^the dct FAP codec has no rate control$"):
        fap_codec("dct").encode_packets(crystal, rate_control=control)
    # arith has it: frames the encoder skips have no unit, units are indexed by frame
    config, units = fap_codec("arith").encode_packets(crystal, rate_control=control)
    indices = [u.index for u in units]
    assert indices == sorted(set(indices)) and indices[0] == 0
    decoded = decode_any(fap_codec("arith").stream_bytes(config, units))
    assert len(decoded) == len(crystal) and set(indices) <= set(decoded.frame_numbers)


def test_open_reads_every_format_by_its_bytes(tmp_path, shared_data, crystal):
    fap = shared_data / "fap" / "crystal" / "basic_emotion.fap"
    assert mpeg4fa.open(fap).equals(read_fap(fap))
    fba = DEFAULT_DIR / "streams" / "crystal_emotion.fba"
    renamed = tmp_path / "stream.txt"  # the name says nothing
    renamed.write_bytes(fba.read_bytes())
    assert mpeg4fa.open(renamed).equals(decode_fba(fba.read_bytes()).sequence)
    raw = tmp_path / "x.bin"
    raw.write_bytes(fap_codec("raw").encode(crystal))
    assert mpeg4fa.open(raw).equals(decode_any(raw.read_bytes()))
    talk = Talk(faps=fap_track(crystal, "dct"), title="t")
    write_vrt(talk, tmp_path / "a.vrt")
    write_asf(talk, tmp_path / "a.asf")
    for path, reader in ((tmp_path / "a.vrt", read_vrt), (tmp_path / "a.asf", read_asf)):
        opened = mpeg4fa.open(path)
        assert isinstance(opened, Talk)
        assert opened.faps.codec == "dct"
        assert [u.data for u in opened.faps.units] == [u.data for u in reader(path).talk.faps.units]
    c3d = shared_data / "c3d" / "sample16_basketball.c3d"
    opened = mpeg4fa.open(c3d)
    assert isinstance(opened, C3DData)
    assert opened.labels == read_c3d(c3d).labels
    assert probe(c3d)["format"] == "c3d"


def test_open_names_the_file_it_cannot_read(tmp_path):
    junk = tmp_path / "junk.fba"
    junk.write_bytes(b"GIF89a" + bytes(100))
    with pytest.raises(mpeg4fa.FileFormatError, match="unrecognised file format") as info:
        mpeg4fa.open(junk)
    assert str(junk) in str(info.value)


def test_one_packet_record_with_exact_time_bases(tmp_path):
    """Speech frames and FAP access units are the same :class:`Packet`; each track has an
    exact ``time_base`` and a packet's time is ``index * time_base`` seconds."""
    from fractions import Fraction

    from mpeg4fa.packet import Packet
    from mpeg4fa.speech.track import SpeechTrack

    faps = fap_track(talking_head(30, 30000 / 1001), "raw")  # the NTSC rate, stored exactly
    speech = SpeechTrack("g723_1", 8000, 30, 8000, 6300,
                         [Packet(0, bytes(24)), Packet(7, b"\x02" + bytes(3))])  # active, SID
    assert faps.time_base == Fraction(1001, 30000) and speech.time_base == Fraction(3, 100)
    assert faps.time(faps.units[10]) == Fraction(10 * 1001, 30000)
    assert speech.time(speech.frames[1]) == Fraction(21, 100)
    write_vrt(Talk(speech, faps), tmp_path / "t.vrt")
    back = mpeg4fa.open(tmp_path / "t.vrt")
    assert type(back.speech.frames[0]) is type(back.faps.units[0]) is Packet
    assert back.speech.frames == speech.frames
    assert [back.faps.time(u) for u in back.faps.units] == [faps.time(u) for u in faps.units]
