"""The container-neutral record of a talk: speech track, FAP track and head assets.

Both containers (VRT, ASF) mux a :class:`Talk` and demux it back bit-exactly: the same
speech frames on the same slots, the same FAP access units on the same frame numbers, the
same head-asset bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from mpeg4fa.packet import Packet
from mpeg4fa.speech.track import SpeechTrack

__all__ = ["FAP_FRAMINGS", "FapTrack", "HeadAssets", "Talk"]

#: What a FAP unit holds (FapTrack.framing).
FAP_FRAMINGS: tuple[str, ...] = ("plane", "stream")


@dataclass
class FapTrack:
    """Time-stamped FAP access units of one codec at ``frame_rate`` frames per second.

    ``config`` is what the FAP decoder needs before the first unit (the codec's stream
    header); ``units`` are in increasing frame order. ``framing`` says what a unit is:
    ``"plane"`` — one coded frame a decoder can take on its own (one FBA plane with its
    start code, or one raw frame); ``"stream"`` — consecutive byte ranges of one FBA
    stream carried as it was given, cut after the byte where frame ``index`` ends (its
    frames are not byte aligned, docs/formats/vrt.md): feed them to a stream decoder.
    Either way ``config`` + the units (+ the end code if they lack it) is the stream.
    """

    codec: str
    frame_rate: float
    units: list[Packet] = field(default_factory=list)
    config: bytes = b""
    framing: str = "plane"

    def pts_ms(self, unit: Packet) -> int:
        """Presentation time of ``unit`` in whole milliseconds."""
        return round(unit.index * 1000 / self.frame_rate)

    @property
    def time_base(self) -> Fraction:
        """Seconds per frame, exactly: one over the frame rate the containers store
        (:attr:`rate_fraction`); access unit ``index`` is at ``index * time_base``."""
        return 1 / self.rate_fraction

    def time(self, unit: Packet) -> Fraction:
        """Presentation time of ``unit`` in seconds, exactly."""
        return unit.index * self.time_base

    @property
    def rate_fraction(self) -> Fraction:
        """The frame rate as a fraction with a denominator ≤ 1001 (stored in containers)."""
        return Fraction(self.frame_rate).limit_denominator(1001)

    @property
    def payload_bytes(self) -> int:
        return sum(len(u.data) for u in self.units)

    @property
    def duration_ms(self) -> int:
        """End of the last frame in milliseconds (0 without units)."""
        if not self.units:
            return 0
        return round((self.units[-1].index + 1) * 1000 / self.frame_rate)


@dataclass
class HeadAssets:
    """The head as carried in a container header (§5, Fig. 7): the serialised head model,
    the texture JPEG, an optional background JPEG and the alpha-blending table as a
    greyscale PNG in texture space. ``previews`` names the images that are only the small
    preview of a progressive VRT header, their full version lost to damage."""

    model: bytes
    texture: bytes = b""
    background: bytes = b""
    alpha: bytes = b""
    previews: tuple[str, ...] = ()

    @property
    def total_bytes(self) -> int:
        return len(self.model) + len(self.texture) + len(self.background) + len(self.alpha)


@dataclass
class Talk:
    """What a container carries; any part may be absent."""

    speech: SpeechTrack | None = None
    faps: FapTrack | None = None
    head: HeadAssets | None = None
    title: str = ""

    @property
    def duration_ms(self) -> int:
        """The longer of the speech and FAP durations, in milliseconds."""
        speech = round(self.speech.duration * 1000) if self.speech else 0
        return max(speech, self.faps.duration_ms if self.faps else 0)
