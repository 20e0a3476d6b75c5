"""The VRT stream of the paper's §5 (Fig. 7), defined in ``docs/formats/vrt.md``."""

from mpeg4fa.container.vrt.reader import (
    AssetEvent,
    DropEvent,
    HeaderEvent,
    PacketEvent,
    VrtFile,
    VrtStreamReader,
    iter_vrt,
    read_vrt,
)
from mpeg4fa.container.vrt.writer import mux_vrt, write_vrt
from mpeg4fa.errors import VrtError

__all__ = ["AssetEvent", "DropEvent", "HeaderEvent", "PacketEvent", "VrtError", "VrtFile",
           "VrtStreamReader", "iter_vrt", "mux_vrt", "read_vrt", "write_vrt"]
