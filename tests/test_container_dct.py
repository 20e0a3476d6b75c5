"""DCT-coded FAP tracks (the mpeg4fa DCT profile) travel through VRT and ASF bit-exactly."""

from __future__ import annotations

import pytest

from mpeg4fa.container.asf.demux import read_asf
from mpeg4fa.container.asf.mux import mux_asf
from mpeg4fa.container.payloads import fap_sequence, fap_stream_bytes, fap_track
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt.reader import read_vrt
from mpeg4fa.container.vrt.writer import mux_vrt
from mpeg4fa.fap.codecs import decode_any
from mpeg4fa.fap.dct.coder import encode_dct_fba
from mpeg4fa.fap.fapfile import read_fap


@pytest.mark.parametrize("mux,read", [(mux_vrt, read_vrt), (mux_asf, read_asf)])
def test_dct_track_round_trips(shared_data, mux, read):
    seq = read_fap(shared_data / "fap/xface/joy.fap")
    track = fap_track(seq, "dct")
    back = read(mux(Talk(None, track, None, "dct"))).talk.faps
    assert back.codec == "dct"
    assert [u.data for u in back.units] == [u.data for u in track.units]
    # The packetised track decodes to what the stand-alone DCT stream decodes to.
    assert fap_sequence(back).equals(decode_any(encode_dct_fba(seq)), frame_numbers=False)


def test_a_dct_stream_carried_as_given_keeps_one_unit_per_segment(shared_data, tmp_path):
    """``mux --faps X.fba`` carries the stream's bytes: a segment's plane (16 frames here)
    is one unit at the segment's first frame, and the frames count as decoded."""
    from mpeg4fa.cli import main
    from mpeg4fa.container.files import read_talk
    from mpeg4fa.container.payloads import fap_frame_count, stream_track

    seq = read_fap(shared_data / "fap/xface/joy.fap")
    packetised = fap_track(seq, "dct")
    data = fap_stream_bytes(packetised)
    track = stream_track(data)
    assert track.framing == "plane"  # the last unit keeps the end code
    assert [u.data for u in track.units][:-1] == [u.data for u in packetised.units][:-1]
    assert [u.index for u in track.units][:4] == [0, 16, 32, 48]
    assert fap_frame_count(track) == len(seq)
    # without P plane start codes the cuts fall after each plane's last byte
    plain = stream_track(encode_dct_fba(seq))
    assert plain.framing == "stream" and [u.index for u in plain.units] == [
        u.index for u in track.units]
    (tmp_path / "joy.fba").write_bytes(data)
    out = tmp_path / "joy.vrt"
    assert main(["mux", "--faps", str(tmp_path / "joy.fba"), "-o", str(out)]) == 0
    back = read_talk(out).faps
    assert back.codec == "dct" and [u.data for u in back.units] == [u.data for u in track.units]
    assert fap_sequence(back).equals(decode_any(data))
