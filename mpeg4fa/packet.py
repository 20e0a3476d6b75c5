"""The one packet record of every coded track: a speech frame, a FAP access unit.

As in PyAV, a track (:class:`~mpeg4fa.speech.track.SpeechTrack`,
:class:`~mpeg4fa.container.talk.FapTrack`) has an exact ``time_base`` (a
:class:`~fractions.Fraction` of a second); a packet's ``index`` is its presentation time in
those units, so its time is ``index * time_base`` seconds exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Packet"]


@dataclass(frozen=True)
class Packet:
    """One coded unit: ``index`` its slot/frame on the track's grid (pts in ``time_base``
    units), ``data`` its bytes."""

    index: int
    data: bytes
