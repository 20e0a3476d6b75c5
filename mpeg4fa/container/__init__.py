"""Containers for a talking head: the paper's VRT stream (§5, Fig. 7) and real ASF files
(§5.1) carrying speech frames, FAP access units and the head model, plus their readers.

The container-neutral record is :class:`mpeg4fa.container.talk.Talk`; ``vrt`` and ``asf``
mux it to bytes and demux it back.
"""

__all__: list[str] = []
