"""DCT-coded FAP tracks (the mpeg4fa DCT profile) travel through VRT and ASF bit-exactly."""

from __future__ import annotations

import pytest

from mpeg4fa.container.asf.demux import read_asf
from mpeg4fa.container.asf.mux import mux_asf
from mpeg4fa.container.payloads import fap_sequence, fap_track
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
