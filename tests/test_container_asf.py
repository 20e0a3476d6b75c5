"""ASF: our files open in FFmpeg (speech decoded to the right duration, FAP data stream
byte-exact), our demuxer returns everything bit-exact and reads FFmpeg's own ASF output;
truncation and fuzzing."""

from __future__ import annotations

import contextlib
import io
import struct
from fractions import Fraction

import av
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa.container.asf import guids
from mpeg4fa.container.asf.demux import iter_asf, read_asf
from mpeg4fa.container.asf.mux import mux_asf
from mpeg4fa.container.asf.objects import (
    FileProperties,
    HeaderObject,
    StreamProperties,
    TalkObject,
)
from mpeg4fa.container.asf.packets import DataPacket
from mpeg4fa.container.talk import FapTrack, HeadAssets, Talk
from mpeg4fa.container.vrt.packets import FAP_FLAG_NO_START_CODE, FBA_PLANE_START_CODE
from mpeg4fa.container.vrt.reader import parse_header_packets
from mpeg4fa.errors import AsfError
from mpeg4fa.packet import Packet
from mpeg4fa.speech.codecs import decode_speech, encode_speech
from mpeg4fa.speech.silence import speech_like_signal


def speech_signal(seconds: float, rate: int = 16000, pause=(0.8, 1.4)) -> np.ndarray:
    return speech_like_signal(seconds, rate, (pause,))


@pytest.fixture(scope="module")
def talk() -> Talk:
    speech = encode_speech(speech_signal(seconds=4.0, pause=(1.5, 2.6)), 16000, "g723_1")
    rng = np.random.default_rng(3)
    units = [Packet(i, rng.bytes(int(rng.integers(2, 60)))) for i in range(100)
             if i % 9 != 4]
    units[10] = Packet(units[10].index, rng.bytes(2500))  # fragmented across packets
    faps = FapTrack("arith", 25.0, units, b"\x00\x00\x01\xba\x00")
    head = HeadAssets(rng.bytes(4000), b"\xff\xd8" + rng.bytes(1500), b"", b"\x89PNG")
    return Talk(speech, faps, head, "ASF talk")


@pytest.fixture(scope="module")
def asf_bytes(talk) -> bytes:
    # A fixed small packet size: several packets, a fragmented object, a 1 s index.
    return mux_asf(talk, packet_size=2048)


@pytest.fixture(scope="module")
def fba_talk(talk) -> Talk:
    """The talk with FBA-like units (each begins with the plane start code), some of
    them shorter than the 6 bytes FFmpeg needs at a packet's end once stripped."""
    rng = np.random.default_rng(5)
    units = [Packet(i, FBA_PLANE_START_CODE + rng.bytes(int(rng.integers(1, 9))))
             for i in range(0, 450)]
    speech = encode_speech(speech_signal(seconds=18.0, pause=(6.0, 7.5)), 16000, "g723_1")
    return Talk(speech, FapTrack("arith", 25.0, units, talk.faps.config), talk.head)


def test_ffmpeg_opens_our_asf(tmp_path, talk, asf_bytes):
    path = tmp_path / "talk.asf"
    path.write_bytes(asf_bytes)
    with av.open(str(path)) as c:
        assert c.format.name == "asf" and c.metadata.get("title") == "ASF talk"
        audio, data = c.streams.audio[0], c.streams.data[0]
        assert audio.codec_context.name == "g723_1" and audio.sample_rate == 8000
        fap = [(p.pts, bytes(p)) for p in c.demux(data) if p.size]
    assert [d for _, d in fap] == [u.data for u in talk.faps.units]
    assert [t for t, _ in fap] == [talk.faps.pts_ms(u) for u in talk.faps.units]
    with av.open(str(path)) as c:
        assert c.duration == 4_000_000  # µs, from the File Properties
        samples = sum(f.samples for f in c.decode(c.streams.audio[0]))
    # Every 30 ms slot decodes, the untransmitted ones as comfort noise: 4 s rounded up to
    # whole G.723.1 frames.
    assert samples == talk.speech.num_slots * 240 == 134 * 240


def test_our_demuxer_is_bit_exact(talk, asf_bytes):
    asf = read_asf(asf_bytes)
    assert asf.talk.speech.frames == talk.speech.frames
    assert asf.talk.speech.num_samples == talk.speech.num_samples
    assert asf.talk.faps.units == talk.faps.units
    assert asf.talk.faps.config == talk.faps.config and asf.talk.faps.codec == "arith"
    assert asf.talk.head == talk.head and asf.talk.title == "ASF talk"
    assert asf.size == len(asf_bytes)
    assert asf.index is not None and asf.index.interval == 10_000_000
    assert len(asf.index.entries) == 5


def test_layout_follows_the_spec(asf_bytes):
    assert asf_bytes[:16] == guids.HEADER
    asf = read_asf(asf_bytes)
    fp = asf.file_properties
    assert fp.min_packet_size == fp.max_packet_size == 2048
    assert fp.packet_count == len(asf.packets)
    assert fp.file_size == len(asf_bytes) and fp.play_duration == 4_000 * 10_000
    data_at = asf.header_bytes
    assert asf_bytes[data_at:data_at + 16] == guids.DATA
    size, = struct.unpack_from("<Q", asf_bytes, data_at + 16)
    assert size == 50 + len(asf.packets) * 2048
    first = asf.packets[0].offset
    assert asf_bytes[first:first + 5] == b"\x82\x00\x00\x11\x5d"
    streams = asf.streams
    assert streams[1].stream_type == guids.AUDIO_MEDIA
    assert streams[1].type_specific.hex() == \
        "42000100401f000020030000180000000a000200ce9a32f7a2aedeac"
    assert streams[2].stream_type == guids.COMMAND_MEDIA
    assert asf.header.find(TalkObject)


def test_objects_render_what_they_parse(asf_bytes):
    asf = read_asf(asf_bytes)
    assert asf.header.render() == asf_bytes[:asf.header_bytes]
    for record in asf.packets[:3]:
        raw = asf_bytes[record.offset:record.offset + 2048]
        assert record.packet.render(2048) == raw
        assert DataPacket.parse(raw).payloads == record.packet.payloads


def test_computed_layout_strips_start_codes_and_ffmpeg_reads_every_object(tmp_path,
                                                                         fba_talk):
    data = mux_asf(fba_talk)
    asf = read_asf(data)
    # Our demuxer puts the plane start codes back: bit-exact.
    assert asf.talk.faps.units == fba_talk.faps.units
    assert asf.talk.speech.frames == fba_talk.speech.frames
    assert asf.talk.speech.num_samples == fba_talk.speech.num_samples
    info = parse_header_packets(asf.header.find(TalkObject)[0].packets).info
    assert info.fap_flags & FAP_FLAG_NO_START_CODE
    # 18 s: one packet per 8 s of talk, the size computed so that little is left as padding.
    fp = asf.file_properties
    assert fp.packet_count == len(asf.packets) == 3
    assert sum(fp.max_packet_size - r.packet.used() for r in asf.packets) < 200
    speech = [o for o in asf.objects if o.stream == 1]
    assert len(speech[0].data) == 8 * 24 and speech[1].pts_ms == 240  # 8 slots per object
    path = tmp_path / "fba.asf"
    path.write_bytes(data)
    with av.open(str(path)) as c:
        fap = [(p.pts, bytes(p)) for p in c.demux(c.streams.data[0]) if p.size]
    # FFmpeg sees every stored unit (short ones are never the last bytes of a packet).
    assert fap == [(fba_talk.faps.pts_ms(u), u.data[4:]) for u in fba_talk.faps.units]
    with av.open(str(path)) as c:
        pcm = np.concatenate([f.to_ndarray().reshape(-1) for f in c.decode(c.streams.audio[0])])
    assert len(pcm) == fba_talk.speech.num_slots * 240
    ref = decode_speech(fba_talk.speech)
    assert np.array_equal(pcm / 32768, ref)  # the same frames as our slot-by-slot decoding


@pytest.mark.parametrize("packet_size", [None, 100, 150])
def test_ffmpeg_reads_short_last_units_of_a_fap_only_asf(tmp_path, fba_talk, packet_size):
    talk = Talk(None, fba_talk.faps, fba_talk.head)
    data = mux_asf(talk, packet_size=packet_size)
    assert read_asf(data).talk.faps.units == talk.faps.units
    path = tmp_path / "faps.asf"
    path.write_bytes(data)
    with av.open(str(path)) as c:
        fap = [bytes(p) for p in c.demux(c.streams.data[0]) if p.size]
    assert fap == [u.data[4:] for u in talk.faps.units]


def test_our_demuxer_reads_ffmpeg_asf(tmp_path):
    path = tmp_path / "ffmpeg.asf"
    pcm = np.round(speech_signal(seconds=2.0, rate=8000) * 32767).astype(np.int16)
    with av.open(str(path), "w", format="asf") as out:
        stream = out.add_stream("g723_1", rate=8000, layout="mono")
        stream.bit_rate = 6300
        for start in range(0, len(pcm), 240):
            frame = av.AudioFrame.from_ndarray(pcm[start:start + 240].reshape(1, -1),
                                               format="s16", layout="mono")
            frame.sample_rate, frame.pts, frame.time_base = 8000, start, Fraction(1, 8000)
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)
    with av.open(str(path)) as c:
        reference = [(p.pts, bytes(p)) for p in c.demux(c.streams.audio[0]) if p.size]
    asf = read_asf(path)
    assert asf.file_properties.preroll == 3100
    assert asf.talk.faps is None and asf.talk.head is None
    speech = asf.talk.speech
    assert [(f.index * 30, f.data) for f in speech.frames] == reference
    assert speech.num_samples == len(reference) * 240 and speech.bitrate == 6300
    # The first packet uses normal (uncompressed) payloads with 8 bytes of replicated data.
    assert not asf.packets[0].packet.payloads[0].compressed


def test_opus_is_refused_for_asf(talk):
    opus = encode_speech(speech_signal(seconds=1.0), 16000, "opus")
    with pytest.raises(AsfError, match="opus"):
        mux_asf(Talk(opus, talk.faps))


def test_truncated_asf_yields_complete_packets_then_errors(asf_bytes):
    good = read_asf(asf_bytes)
    cut = good.packets[2].offset + 100
    events = []
    with pytest.raises(AsfError, match="file cut") as info:
        for event in iter_asf(io.BytesIO(asf_bytes[:cut])):
            events.append(event)
    assert info.value.offset == good.packets[2].offset
    assert isinstance(events[0], HeaderObject)
    assert [e.offset for e in events[1:]] == [p.offset for p in good.packets[:2]]


def test_bad_sizes_are_rejected_before_allocation(asf_bytes):
    data = bytearray(asf_bytes)
    data[16:24] = struct.pack("<Q", 1 << 40)  # Header Object claims a terabyte
    with pytest.raises(AsfError, match="exceeds"):
        read_asf(bytes(data))
    with pytest.raises(AsfError, match="not an ASF"):
        read_asf(b"RIFF" + bytes(60))
    header = HeaderObject([FileProperties(min_packet_size=512, max_packet_size=1024),
                           StreamProperties()]).render()
    with pytest.raises(AsfError, match="packet sizes"):
        read_asf(header + bytes(50))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzz_asf_reader(asf_bytes, data):
    blob = bytearray(asf_bytes)
    for _ in range(data.draw(st.integers(1, 8))):
        pos = data.draw(st.integers(0, len(blob) - 1))
        blob[pos] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(blob)))
    with contextlib.suppress(AsfError):
        read_asf(bytes(blob[:cut]))
