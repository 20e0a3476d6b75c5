"""VRT stream: round trip, progressive reading, damaged packets, truncation, fuzzing."""

from __future__ import annotations

import contextlib
import io
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa.container.talk import FapTrack, HeadAssets, Talk
from mpeg4fa.container.vrt import (
    DropEvent,
    HeaderEvent,
    PacketEvent,
    VrtStreamReader,
    iter_vrt,
    mux_vrt,
    read_vrt,
)
from mpeg4fa.container.vrt.packets import (
    FILE_HEADER_SIZE,
    PACKET_OVERHEAD,
    EndPacket,
    FileHeader,
    MediaPacket,
    StreamInfo,
    _Cursor,
    frame_packet,
    parse_packet,
    read_rice_lengths,
    rice_lengths,
)
from mpeg4fa.errors import SpeechCodecError, VrtError
from mpeg4fa.packet import Packet
from mpeg4fa.speech.track import SpeechTrack


def synthetic_talk(seconds: int = 6, codec: str = "g723_1", seed: int = 0) -> Talk:
    """Synthetic payloads with the real shapes: G.723.1 frames of 24/4 bytes (with gaps),
    or Opus frames of 5..30 bytes; FAP units of 2..40 bytes at 25 fps."""
    rng = np.random.default_rng(seed)
    frames = []
    if codec == "g723_1":
        slots = seconds * 1000 // 30
        for k in range(slots):
            if k % 40 < 30:
                frames.append(Packet(k, bytes([0]) + rng.bytes(23)))
            elif k % 40 == 30:
                frames.append(Packet(k, bytes([2]) + rng.bytes(3)))
        speech = SpeechTrack("g723_1", 8000, 30, seconds * 8000, 6300, frames)
    else:
        slots = seconds * 1000 // 20
        frames = [Packet(k, rng.bytes(int(rng.integers(5, 30))))
                  for k in range(slots) if k % 10 != 9]
        speech = SpeechTrack("opus", 8000, 20, seconds * 8000, 6000, frames,
                             b"OpusHead" + bytes(11))
    units = [Packet(i, rng.bytes(int(rng.integers(2, 40)))) for i in range(seconds * 25)
             if i % 17 != 5]
    faps = FapTrack("arith", 25.0, units, b"\x01\x02config")
    head = HeadAssets(rng.bytes(3000), b"\xff\xd8" + rng.bytes(2000), b"",
                      b"\x89PNG" + rng.bytes(300))
    return Talk(speech, faps, head, "synthetic talk")


def assert_same(a: Talk, b: Talk) -> None:
    assert b.title == a.title and b.head == a.head
    assert b.speech.frames == a.speech.frames
    for name in ("codec", "sample_rate", "frame_ms", "num_samples", "bitrate", "config"):
        assert getattr(b.speech, name) == getattr(a.speech, name)
    assert b.faps.units == a.faps.units and b.faps.config == a.faps.config
    assert b.faps.codec == a.faps.codec and b.faps.frame_rate == a.faps.frame_rate


@pytest.mark.parametrize("codec", ["g723_1", "opus"])
def test_round_trip_bit_exact(codec):
    talk = synthetic_talk(codec=codec)
    data = mux_vrt(talk)
    vrt = read_vrt(data)
    assert not vrt.drops and vrt.size == len(data)
    assert_same(talk, vrt.talk)
    # File header, stream info, then model, texture and alpha packets (no background).
    info_size = vrt.packets[0].size
    assert vrt.header_bytes == FILE_HEADER_SIZE + info_size + 3 * PACKET_OVERHEAD + \
        len(talk.head.model) + len(talk.head.texture) + len(talk.head.alpha)


def test_g723_frame_whose_size_disagrees_with_its_type_bits_is_refused():
    # a 20-byte frame whose type bits say 6.3 kbit/s (24 bytes) would shift every later
    # frame of the packet on reading: refuse it when writing
    talk = synthetic_talk(codec="g723_1")
    talk.speech.frames[7] = Packet(7, bytes([0]) + bytes(19))
    with pytest.raises(SpeechCodecError, match="G.723.1 frame 7: 20 bytes, its type bits say 24"):
        mux_vrt(talk)


def test_layout_matches_the_spec_page():
    talk = synthetic_talk(seconds=1)
    data = mux_vrt(talk)
    assert data[:4] == b"VRTS" and data[4] == 3 and data[5] == 0
    assert struct.unpack_from("<H", data, 6)[0] == 4  # info, model, texture, alpha
    assert struct.unpack_from("<I", data, 8)[0] == zlib.crc32(data[:8])
    assert data[12:14] == b"VP" and data[14] == 0x01
    length = int.from_bytes(data[15:18], "little")
    end = 12 + 10 + length
    assert struct.unpack_from("<I", data, end)[0] == zlib.crc32(data[14:end])
    # The last packet is End: pts = duration, payload = packets before it.
    end_packet = parse_packet(data[-18:])
    assert isinstance(end_packet, EndPacket) and end_packet.pts_ms == talk.duration_ms


def test_media_packets_interleave_by_time():
    vrt = read_vrt(mux_vrt(synthetic_talk()))
    media = [e.packet for e in vrt.packets if isinstance(e.packet, MediaPacket)]
    starts = [p.pts_ms for p in media]
    assert starts[:4] == [0, 250, 750, 1750] and starts == sorted(starts)
    for p, nxt in zip(media, starts[1:] + [10 ** 9], strict=True):
        times = [f.index * 30 for f in p.speech] + [round(u.index * 40) for u in p.faps]
        assert min(times) >= p.pts_ms and max(times) < nxt


def test_streaming_reader_yields_header_and_packets_before_the_end():
    data = mux_vrt(synthetic_talk())
    reader = VrtStreamReader(capacity=8192)
    seen: list = []
    header_at = first_media_at = None
    for i in range(0, len(data), 97):
        for event in reader.feed(data[i:i + 97]):
            seen.append(event)
            if isinstance(event, HeaderEvent) and header_at is None:
                header_at = i + 97
            if isinstance(event, PacketEvent) and isinstance(event.packet, MediaPacket) \
                    and first_media_at is None:
                first_media_at = i + 97
    seen += reader.close()
    assert reader.error is None and reader.ended
    assert header_at is not None and header_at < len(data) // 2
    assert first_media_at is not None and first_media_at < len(data) // 2
    header = next(e for e in seen if isinstance(e, HeaderEvent))
    assert header.info.title == "synthetic talk" and not header.missing
    assert header.head == synthetic_talk().head
    # The buffer never held more than its capacity.
    assert reader.ring.capacity == 8192


def test_bad_crc_packet_is_skipped_and_reported():
    talk = synthetic_talk()
    data = bytearray(mux_vrt(talk))
    good = read_vrt(bytes(data))
    victim = [e for e in good.packets if isinstance(e.packet, MediaPacket)][2]
    data[victim.offset + 20] ^= 0x5A
    vrt = read_vrt(bytes(data))
    assert len(vrt.drops) == 1
    drop = vrt.drops[0]
    assert drop.offset == victim.offset and drop.size == victim.size
    assert "CRC" in drop.reason
    lost = {f.index for f in victim.packet.speech}
    assert [f for f in vrt.talk.speech.frames] == [f for f in talk.speech.frames
                                                   if f.index not in lost]


def test_damaged_length_and_sync_resynchronise():
    data = bytearray(mux_vrt(synthetic_talk()))
    good = read_vrt(bytes(data))
    media = [e for e in good.packets if isinstance(e.packet, MediaPacket)]
    data[media[1].offset + 3:media[1].offset + 6] = b"\xff\xff\x0f"  # huge length
    data[media[3].offset] = 0  # broken sync
    vrt = read_vrt(bytes(data), capacity=65536)
    assert [d.offset for d in vrt.drops] == [media[1].offset, media[3].offset]
    assert len(vrt.packets) == len(good.packets) - 2


def test_truncated_stream_yields_complete_packets_then_errors():
    data = mux_vrt(synthetic_talk())
    good = read_vrt(data)
    cut = good.packets[8].offset + 5
    events = []
    with pytest.raises(VrtError, match=f"cut at byte {cut}") as info:
        for event in iter_vrt(io.BytesIO(data[:cut]), chunk_size=50):
            events.append(event)
    assert info.value.offset == good.packets[8].offset
    packets = [e for e in events if isinstance(e, PacketEvent)]
    assert [p.offset for p in packets] == [p.offset for p in good.packets[:8]]
    # Cut exactly between packets: still an error (no End packet).
    with pytest.raises(VrtError, match="without the End packet"):
        read_vrt(data[:good.packets[8].offset])


def test_not_a_vrt_stream():
    with pytest.raises(VrtError, match="magic"):
        read_vrt(b"RIFF" + bytes(40))
    with pytest.raises(VrtError, match="shorter"):
        read_vrt(b"VRTS")
    head = bytearray(FileHeader(1).render())
    head[6] = 9
    with pytest.raises(VrtError, match="CRC"):
        read_vrt(bytes(head))


def test_malformed_content_with_good_crc_is_dropped():
    info = StreamInfo(duration_ms=100).render()
    bogus = frame_packet(MediaPacket.TYPE, 0, b"\x00\x05\xff\xff\x03")  # count > bytes left
    data = FileHeader(1).render() + info + bogus + EndPacket(2, 100).render()
    vrt = read_vrt(data)
    assert len(vrt.drops) == 1 and "run count" in vrt.drops[0].reason


def test_reader_bounds_its_buffer():
    with pytest.raises(ValueError):
        VrtStreamReader(capacity=10)
    data = mux_vrt(synthetic_talk())
    # A 4 KiB reader cannot hold the 3 KB head model plus framing for long but must not fail
    # on the stream: packets longer than its capacity are reported as drops.
    vrt = read_vrt(data, capacity=2048)
    assert any("capacity" in d.reason for d in vrt.drops)
    assert vrt.talk.head is None


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_fuzz_vrt_reader(data):
    stream = bytearray(mux_vrt(synthetic_talk(seconds=2, seed=1)))
    for _ in range(data.draw(st.integers(0, 6))):
        pos = data.draw(st.integers(0, len(stream) - 1))
        stream[pos] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(stream)))
    chunk = data.draw(st.integers(1, 700))
    try:
        for event in iter_vrt(io.BytesIO(bytes(stream[:cut])), chunk_size=chunk,
                              capacity=16384):
            assert isinstance(event, PacketEvent | HeaderEvent | DropEvent)
    except VrtError:
        pass


@given(st.binary(max_size=600))
@settings(max_examples=300, deadline=None)
def test_fuzz_vrt_reader_random_bytes(blob):
    with contextlib.suppress(VrtError):
        read_vrt(FileHeader(2).render() + blob, capacity=4096)


def test_fba_plane_start_codes_are_not_stored():
    talk = synthetic_talk(seconds=2)
    plain = mux_vrt(talk)
    code = b"\x00\x00\x01\xbb"
    talk.faps.units = [Packet(u.index, code + u.data) for u in talk.faps.units]
    stripped = mux_vrt(talk)
    assert len(stripped) == len(plain)  # the 4 bytes per unit are not stored
    vrt = read_vrt(stripped)
    assert vrt.info.fap_flags == 1 and vrt.talk.faps.units == talk.faps.units
    talk.faps.codec = "raw"  # only FBA streams have plane start codes
    assert read_vrt(mux_vrt(talk)).info.fap_flags == 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 70_000), min_size=1, max_size=60))
def test_rice_length_tables_round_trip(lengths):
    table = rice_lengths(lengths)
    payload = table + bytes(sum(lengths))
    cursor = _Cursor(payload, 0, "t.vrt")
    assert read_rice_lengths(cursor, len(lengths)) == lengths
    assert cursor.pos == len(table)


def test_rice_length_tables_are_short_and_bounded():
    # Lengths a few bytes apart: 2-4 bits each instead of a LEB128 byte.
    lengths = [31, 33, 30, 35, 32, 29, 34, 31] * 6
    assert len(rice_lengths(lengths)) <= 2 + len(lengths) * 4 // 8
    table = rice_lengths([5, 9, 300])
    with pytest.raises(VrtError, match="exceed"):  # units longer than the payload
        read_rice_lengths(_Cursor(table + bytes(100), 0, "t.vrt"), 3)
    with pytest.raises(VrtError, match="past the payload"):  # more units than the table
        read_rice_lengths(_Cursor(b"\x00\x00\xff", 0, "t.vrt"), 9)
    with pytest.raises(VrtError, match="Rice parameter"):
        read_rice_lengths(_Cursor(b"\x00\x19\x00", 0, "t.vrt"), 1)


def _real_head_talk(seconds: int = 12) -> tuple[Talk, bytes]:
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.payloads import head_assets

    talk = synthetic_talk(seconds, codec="g723_1")
    talk.head = head_assets(default_head())
    return talk, mux_vrt(talk)


def test_progressive_header_previews_then_the_full_images_among_the_media():
    """Version 3: the header carries 48-px previews of the texture and alpha table; the
    full images follow in AssetParts after Media packets, within 1500 bytes per second of
    talk up to each window's end, texture first; the reader gives the full images back
    (the talk round-trips bit-exactly) and re-muxing gives the same bytes."""
    from PIL import Image

    from mpeg4fa.container.vrt.packets import AssetPartPacket, TexturePacket
    from mpeg4fa.container.vrt.writer import REFINE_BYTES_PER_S, _window_starts

    talk, data = _real_head_talk()
    vrt = read_vrt(data)
    assert data[4] == 3 and not vrt.drops and not vrt.incomplete
    assert_same(talk, vrt.talk)
    assert mux_vrt(vrt.talk) == data
    assert set(vrt.previews) == {"texture", "alpha"}
    for name, mode in (("texture", "RGB"), ("alpha", "L")):
        with Image.open(io.BytesIO(vrt.previews[name])) as im:
            assert max(im.size) == 48 and im.mode == mode
        assert len(vrt.previews[name]) < len(getattr(talk.head, name)) / 4
    header = [e for e in vrt.packets if e.offset < vrt.header_bytes]
    texture = next(e.packet for e in header if isinstance(e.packet, TexturePacket))
    assert texture.data == vrt.previews["texture"]
    parts = [e for e in vrt.packets if isinstance(e.packet, AssetPartPacket)]
    assert [p.packet.asset for p in parts] == sorted(p.packet.asset for p in parts)  # 3, 5
    starts = _window_starts(talk.duration_ms)
    last_media = max(e.offset for e in vrt.packets if isinstance(e.packet, MediaPacket))
    sent, end, among = 0, 0, 0
    for e in vrt.packets:
        if e.offset < vrt.header_bytes or isinstance(e.packet, EndPacket):
            continue
        sent += e.size
        if isinstance(e.packet, MediaPacket):
            end = next((t for t in starts if t > e.packet.pts_ms), talk.duration_ms)
        elif e.offset < last_media:  # a part among the media: within the budget
            among += 1
            assert sent <= REFINE_BYTES_PER_S * end // 1000, (e.offset, sent, end)
    assert among >= 2
    media_first = min(e.offset for e in vrt.packets if isinstance(e.packet, MediaPacket))
    assert media_first == vrt.header_bytes  # the first Media packet right after the header


def test_a_lost_asset_part_keeps_the_preview_and_the_head_still_decodes(tmp_path, capsys):
    """A damaged AssetPart: the texture stays the header's preview (reported as incomplete)
    and the decoder scales it to the head model's texture size; demux writes what arrived."""
    from mpeg4fa.cli import main
    from mpeg4fa.container.payloads import head_from_assets
    from mpeg4fa.container.vrt.packets import AssetPartPacket

    talk, data = _real_head_talk()
    vrt = read_vrt(data)
    part = next(e for e in vrt.packets if isinstance(e.packet, AssetPartPacket))
    damaged = bytearray(data)
    damaged[part.offset + 20] ^= 0xFF
    got = read_vrt(bytes(damaged))
    assert [d.offset for d in got.drops] == [part.offset]
    assert got.incomplete == ("texture",) and got.talk.head.previews == ("texture",)
    assert got.talk.head.texture == vrt.previews["texture"]
    assert got.talk.head.alpha == talk.head.alpha  # its parts all arrived
    head = head_from_assets(got.talk.head)
    assert head.texture.shape == head_from_assets(talk.head).texture.shape
    path = tmp_path / "damaged.vrt"
    path.write_bytes(bytes(damaged))
    assert main(["demux", str(path), "-o", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "texture.jpg").read_bytes() == vrt.previews["texture"]
    capsys.readouterr()


def test_a_version_2_file_written_by_the_old_writer_still_reads(project_root, tmp_path):
    """tests/data/vrt-v2/talk-v2.vrt (SOURCE.md there): header with the full images, no
    AssetParts; read, decoded and demuxed by the command as before."""
    from mpeg4fa.cli import main
    from mpeg4fa.container.payloads import fap_sequence, head_from_assets

    path = project_root / "tests" / "data" / "vrt-v2" / "talk-v2.vrt"
    data = path.read_bytes()
    assert data[4] == 2 and zlib.crc32(data) == 0x5357758F
    vrt = read_vrt(path)
    assert not vrt.drops and not vrt.previews and vrt.header_bytes == 10637
    talk = vrt.talk
    assert talk.title == "version 2 talk" and talk.duration_ms == 2000
    assert len(talk.speech.frames) == 51 and talk.speech.codec == "opus"
    seq = fap_sequence(talk.faps)
    assert len(seq) == 50
    n = np.arange(50)
    # the values the old writer was given, within one quantiser step (QP, fap_quant 1)
    from mpeg4fa.fap.tables import QP

    for k, want in ((2, 400 * np.abs(np.sin(n / 4))), (47, 8000 * np.sin(n / 10)),
                    (48, 15000 * np.sin(n / 12))):
        assert np.abs(seq.values[:, k] - want.astype(int)).max() <= QP[k], k
    assert (seq.viseme[:, 0] == (n // 3) % 15).all()
    head = head_from_assets(talk.head)
    assert head.texture.shape[0] == 96 and talk.head.model[4] == 1
    assert main(["demux", str(path), "-o", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "texture.jpg").read_bytes() == talk.head.texture
