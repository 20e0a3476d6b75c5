"""The ASF file of the paper's §5 (Windows Media streaming), defined in
``docs/formats/asf.md``: one class per ASF object (:mod:`~mpeg4fa.container.asf.objects`),
data packets, the muxer and the demuxer."""

from mpeg4fa.container.asf.demux import AsfFile, MediaObject, PacketRecord, iter_asf, read_asf
from mpeg4fa.container.asf.mux import mux_asf, write_asf
from mpeg4fa.container.asf.objects import AsfError

__all__ = ["AsfError", "AsfFile", "MediaObject", "PacketRecord", "iter_asf", "mux_asf",
           "read_asf", "write_asf"]
