"""The FBA elementary stream as an MP4 track (docs/formats/mp4.md).

A ``.fba`` stream is cut at its byte-aligned plane start codes: what comes before the first
cut (the fba_object start code and its stuffing) is the decoder configuration, each piece
from one cut to the next is one sample, and the end code stays at the end of the last
sample. So the stream comes back byte for byte as configuration + samples (the writer leaves
out each sample's plane start code when every sample has one; the reader puts them back).
A stream coded
one access unit per frame (our encoder's packetised layout: a plane start code before every
plane) gives one sample per frame; a stream whose planes are bit-concatenated (the Visage
reference encoder) can only be cut where it has start codes, and a sample then holds
several frames (its duration covers them all).

The track: the ``mp4s`` sample entry (14496-14 §6.7.2, MpegSampleEntry) with an ``esds``
whose ES_Descriptor carries streamType 4 (visual) and objectTypeIndication 0x20 (ISO/IEC
14496-2), and a DecoderSpecificInfo of a visual_object_sequence header
(profile_and_level_indication Simple Face Animation) and a visual_object header of type
FBA, followed by the stream's configuration bytes; handler ``gesm`` (MP4RA: general MPEG-4
systems stream without a specific handler) with ``nmhd``. Our choice (docs/formats/mp4.md):
the ``vide``/``mp4v`` pair makes FFmpeg take the track for MPEG-4 video and fail to decode
it whenever it opens the file; the reader accepts both.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from fractions import Fraction

from mpeg4fa.container.mp4 import boxes as b
from mpeg4fa.container.mp4 import descriptors as d
from mpeg4fa.container.mp4.file import MOVIE_TIMESCALE
from mpeg4fa.container.mp4.tracks import Mp4Track, Sample
from mpeg4fa.errors import Mp4Error
from mpeg4fa.fap.fba.syntax import (
    FBA_OBJECT_END_CODE,
    FBA_OBJECT_PLANE_START_CODE,
    FBA_OBJECT_PLANE_START_CODE_OLD,
    OBJECT_START_CODES,
)

__all__ = ["END_CODE", "FBA_HANDLER", "HANDLER_NAME", "SIMPLE_FACE_ANIMATION_L1",
           "VISUAL_OBJECT_HEADER", "VISUAL_OBJECT_SEQUENCE_START_CODE", "VISUAL_OBJECT_START_CODE",
           "VISUAL_OBJECT_TYPE_FBA", "FbaCut", "cut_fba", "decoder_config",
           "decoder_specific_info", "fba_es_descriptor", "fba_stream", "fba_track",
           "profile_level", "stream_config"]

VISUAL_OBJECT_SEQUENCE_START_CODE = 0x000001B0
VISUAL_OBJECT_START_CODE = 0x000001B5
#: profile_and_level_indication (14496-2:2001 Table G-1): Simple Face Animation
#: profile @ level 1 (0x62 is level 2; 0x63/0x64 Simple FBA). Our choice: level 1, one face.
SIMPLE_FACE_ANIMATION_L1 = 0x61
#: visual_object_type FBA (14496-2 §6.3.2: video 1, still texture 2, mesh 3, FBA 4).
VISUAL_OBJECT_TYPE_FBA = 4
#: The visual object header: start code, is_visual_object_identifier = 0, type (4 bits),
#: then next_start_code() stuffing ('0' and '1's to the byte boundary): 0 0100 0 11.
VISUAL_OBJECT_HEADER = struct.pack(">IB", VISUAL_OBJECT_START_CODE,
                                   (VISUAL_OBJECT_TYPE_FBA << 3) | 0b011)
#: Handler type of the FBA track (our choice, see the module docstring; MP4RA handlers).
FBA_HANDLER = b"gesm"
#: Handler name written into ``hdlr`` (free text; what MediaInfo shows as the title).
HANDLER_NAME = b"MPEG-4 FBA (face animation)\0"
_PLANE_CODES = tuple(struct.pack(">I", c) for c in (FBA_OBJECT_PLANE_START_CODE,
                                                   FBA_OBJECT_PLANE_START_CODE_OLD))
#: The FBA stream's end code (visual_object_sequence_end_code) as bytes.
END_CODE = struct.pack(">I", FBA_OBJECT_END_CODE)


def decoder_specific_info(config: bytes, profile: int = SIMPLE_FACE_ANIMATION_L1) -> bytes:
    """The DecoderSpecificInfo of an FBA track: visual object sequence and visual object
    headers (14496-2 §6.2.2), then the FBA stream's configuration bytes."""
    return struct.pack(">IB", VISUAL_OBJECT_SEQUENCE_START_CODE, profile) \
        + VISUAL_OBJECT_HEADER + config


def profile_level(info: bytes) -> int | None:
    """The profile_and_level_indication of a DecoderSpecificInfo that starts with a visual
    object sequence header, else None."""
    if len(info) > 4 and int.from_bytes(info[:4], "big") == VISUAL_OBJECT_SEQUENCE_START_CODE:
        return info[4]
    return None


def stream_config(info: bytes, path: str | None = None) -> bytes:
    """The FBA stream's own configuration from a DecoderSpecificInfo: everything from the
    fba_object start code on (the visual object headers before it are the MP4's)."""
    for pos in range(0, max(0, len(info) - 3)):
        if int.from_bytes(info[pos:pos + 4], "big") in OBJECT_START_CODES:
            return info[pos:]
    raise Mp4Error("the FBA track's DecoderSpecificInfo has no fba_object start code",
                   path=path)


@dataclass(frozen=True)
class FbaCut:
    """One sample of the FBA track: bytes ``start:end`` of the stream, from frame ``frame``
    (0-based, skipped frames counted) for ``frames`` frame periods; ``intra`` when its
    first plane is an intra plane."""

    start: int
    end: int
    frame: int
    frames: int
    intra: bool


def cut_fba(data: bytes, path: str | None = None) -> tuple[bytes, list[FbaCut], float]:
    """Configuration, samples and frame rate of the ``.fba`` stream ``data``."""
    from mpeg4fa.errors import FbaStreamError
    from mpeg4fa.fap.fba.decoder import decode_fba

    try:
        result = decode_fba(data)
    except FbaStreamError as exc:
        raise type(exc)(exc.reason, bit_offset=exc.bit_offset, frame=exc.frame,
                        path=path) from None
    if not len(result):
        raise Mp4Error("the FBA stream has no frames", path=path)
    rate = float(result.frame_rates[0])
    # Frame numbers on the stream's clock (skipped frames included).
    numbers = [round(float(p) * rate) for p in result.pts]
    end_frame = round(result.duration * rate)
    starts: list[tuple[int, int]] = []  # (byte offset, frame)
    for i in range(len(result)):
        if i == 0 and not result.start_code[0]:
            starts.append((4, 0))  # planes follow the 32-bit object start code directly
        elif result.start_code[i]:
            pos = min((p for p in (data.find(c, int(result.bit_offset[i]) // 8)
                                   for c in _PLANE_CODES) if p >= 0), default=-1)
            if pos < 0:
                raise Mp4Error(f"frame {i}: plane start code not found", path=path)
            starts.append((pos, i))
    end = len(data)
    cuts = []
    for k, (pos, i) in enumerate(starts):
        stop, nxt = starts[k + 1] if k + 1 < len(starts) else (end, None)
        last = end_frame if nxt is None else numbers[nxt]
        cuts.append(FbaCut(pos, stop, numbers[i], last - numbers[i], bool(result.is_intra[i])))
    return data[:starts[0][0]], cuts, rate


def fba_track(data: bytes, path: str | None = None) -> Mp4Track:
    """The MP4 track of the ``.fba`` stream ``data`` (samples cut by :func:`cut_fba`;
    timescale and tick from the frame rate, so every timestamp is exact)."""
    config, cuts, rate = cut_fba(data, path)
    fraction = Fraction(rate).limit_denominator(1001)
    timescale, tick = fraction.numerator, fraction.denominator
    pieces = [data[c.start:c.end] for c in cuts]
    if _strippable(config, pieces):
        # The plane start code is optional in fba_object_plane() and the sample boundaries
        # say where each plane starts: it is left out, as VRT and ASF do (4 bytes a frame,
        # 0.96 kbit/s at 30 fps). fba_stream puts it back (see _strippable for why that is
        # unambiguous).
        pieces = [p[4:] for p in pieces]
    samples = [Sample(p, c.frame * tick, c.frames * tick, c.intra)
               for p, c in zip(pieces, cuts, strict=True)]
    entry = b.Mp4SystemsEntry()
    track = Mp4Track(FBA_HANDLER, timescale, entry, samples, b.NullMediaHeader(), HANDLER_NAME)
    # An explicit edit list (the whole media from time 0): without one FFmpeg reports the
    # track one frame longer when an audio track with an edit list is beside it.
    track.edits = b.Edits([b.EditList(entries=[(
        -(-track.duration * MOVIE_TIMESCALE // timescale), 0, 0x10000)])])
    entry.children = [b.ElementaryStreamDescriptor(
        descriptor=d.EsDescriptor(decoder_config(track, decoder_specific_info(config))).render())]
    return track


def decoder_config(track: Mp4Track, info: bytes) -> d.DecoderConfig:
    """DecoderConfigDescriptor for visual 14496-2 with the buffer size (largest sample) and
    the maximum (over any one second) and average bit rates of ``track``."""
    sizes = [len(s.data) for s in track.samples]
    seconds = max(track.seconds, 1e-9)
    avg = round(8 * sum(sizes) / seconds)
    peak, window, lo = 0, 0, 0
    for hi, s in enumerate(track.samples):
        window += sizes[hi]
        while s.dts - track.samples[lo].dts >= track.timescale:
            window -= sizes[lo]
            lo += 1
        peak = max(peak, window)
    return d.DecoderConfig(d.OTI_MPEG4_VISUAL, d.STREAM_TYPE_VISUAL, info,
                           max(sizes, default=0), 8 * peak, avg)


def fba_es_descriptor(track: Mp4Track, path: str | None = None) -> d.EsDescriptor | None:
    """The ES_Descriptor of an FBA track, None for any other track."""
    esds = track.esds()
    if esds is None:
        return None
    es = d.EsDescriptor.parse(b.Reader(esds.descriptor, path=path))
    if es.decoder.object_type != d.OTI_MPEG4_VISUAL:
        return None
    try:
        stream_config(es.decoder.specific_info)
    except Mp4Error:
        return None
    return es


def _strippable(config: bytes, pieces: list[bytes]) -> bool:
    """Whether the writer leaves the plane start codes out: when every sample starts with
    the current plane start code and the configuration ends in stuffing (frame 0 has a
    start code). A reader then sees a first sample that does not start with a start code
    after a stuffed configuration — which no stream has as written, because a plane that
    follows the object start code without a start code follows it directly (a 4-byte
    configuration)."""
    return len(config) > 4 and all(p.startswith(_PLANE_CODES[0]) for p in pieces)


def fba_stream(track: Mp4Track, path: str | None = None) -> bytes:
    """The ``.fba`` stream of an FBA track: configuration + every sample (each after its
    plane start code when the writer left those out), byte for byte as muxed."""
    es = fba_es_descriptor(track, path)
    if es is None:
        raise Mp4Error(f"track {track.track_id} is not an FBA track", path=path)
    config = stream_config(es.decoder.specific_info, path)
    samples = [s.data for s in track.samples]
    if len(config) > 4 and samples and not samples[0].startswith(_PLANE_CODES):
        samples = [_PLANE_CODES[0] + s for s in samples]
    return config + b"".join(samples)
