"""Coded speech as a container carries it, without the codecs (no PyAV, no scipy): a
:class:`SpeechTrack` of :class:`Packet` on a fixed slot grid (30 ms for G.723.1,
``frame_ms`` for Opus) and the G.723.1 frame-size rule the containers split frames by.

Frame ``k`` of the grid starts at ``k * frame_ms`` milliseconds; a slot with no
:class:`Packet` was not transmitted (see :mod:`mpeg4fa.speech.codecs` for how each
codec and container treats such slots). The codecs themselves are in
:mod:`mpeg4fa.speech.codecs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from mpeg4fa.errors import SpeechCodecError
from mpeg4fa.packet import Packet

__all__ = ["G723_FRAME", "G723_RATE", "G723_SIZES", "G723_UNTRANSMITTED", "SPEECH_CODECS",
           "SpeechCodecError", "SpeechTrack", "g723_frame_size",
           "g723_slot_stream", "split_g723"]

SPEECH_CODECS: tuple[str, ...] = ("g723_1", "opus")

#: G.723.1: 8 kHz, 240 samples = 30 ms per frame; bytes per frame by the 2 type bits (§5).
G723_RATE = 8000
G723_FRAME = 240
G723_SIZES = (24, 20, 4, 1)
G723_UNTRANSMITTED = b"\x03"


@dataclass
class SpeechTrack:
    """A coded talk: codec name, slot grid, transmitted frames in increasing slot order.

    ``sample_rate`` (Hz) is the rate the audio was coded at and is decoded back to;
    ``num_samples`` the exact length of the original audio at that rate; ``config`` the
    codec's extra data (Opus: the 19-byte ``OpusHead``); ``bitrate`` the nominal rate
    (bit/s) given to the encoder.
    """

    codec: str
    sample_rate: int
    frame_ms: int
    num_samples: int
    bitrate: int
    frames: list[Packet] = field(default_factory=list)
    config: bytes = b""

    @property
    def duration(self) -> float:
        """Duration in seconds."""
        return self.num_samples / self.sample_rate

    @property
    def num_slots(self) -> int:
        """Number of frame slots covering the duration."""
        per = self.sample_rate * self.frame_ms // 1000
        return -(-self.num_samples // per)

    @property
    def payload_bytes(self) -> int:
        return sum(len(f.data) for f in self.frames)

    def payload_bitrate(self) -> float:
        """Bits per second of transmitted frame bytes over the duration."""
        return 8.0 * self.payload_bytes / self.duration if self.num_samples else 0.0

    def pts_ms(self, frame: Packet) -> int:
        """Presentation time of ``frame`` in milliseconds."""
        return frame.index * self.frame_ms

    @property
    def time_base(self) -> Fraction:
        """Seconds per slot, exactly (``frame_ms`` / 1000); frame ``index`` is at
        ``index * time_base``."""
        return Fraction(self.frame_ms, 1000)

    def time(self, frame: Packet) -> Fraction:
        """Presentation time of ``frame`` in seconds, exactly."""
        return frame.index * self.time_base


def g723_frame_size(first_byte: int) -> int:
    """Length in bytes of the G.723.1 frame that starts with ``first_byte`` (§5)."""
    return G723_SIZES[first_byte & 3]


def split_g723(data: bytes) -> list[bytes]:
    """Split back-to-back G.723.1 frames using only their type bits (raw ``.tco`` layout)."""
    frames, pos = [], 0
    while pos < len(data):
        size = g723_frame_size(data[pos])
        if pos + size > len(data):
            raise SpeechCodecError(f"G.723.1 frame at byte {pos} needs {size} bytes, "
                                   f"{len(data) - pos} left")
        frames.append(bytes(data[pos:pos + size]))
        pos += size
    return frames


def g723_slot_stream(track: SpeechTrack) -> list[bytes]:
    """One frame per slot: the transmitted frames, ``0x03`` for every untransmitted slot."""
    slots = [G723_UNTRANSMITTED] * track.num_slots
    for frame in track.frames:
        if frame.index >= len(slots):
            raise SpeechCodecError(f"G.723.1 frame at slot {frame.index} beyond the "
                                   f"{len(slots)} slots of the track")
        slots[frame.index] = frame.data
    return slots
