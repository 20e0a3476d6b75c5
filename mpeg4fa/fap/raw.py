"""The raw FAP stream: the paper's uncompressed FAP packets (about 8.6 kbit/s at 30 fps).

The 9 high-level FAPs the paper's head uses — viseme (FAP 1), expression (FAP 2), the four
eyelids (19–22) and head rotation (48–50) — as nine big-endian 32-bit words per frame:
9 × 32 bits × 30 fps = 8.64 kbit/s. Layout and decisions: ``docs/formats/raw-fap.md``.

Stream = 16-byte header + frames. Header: magic ``b"FAPR"``, version (u8 = 1), flags (u8;
bit 0: every frame carries its frame number), reserved u16 = 0, frame rate (u32, 1/1000
fps), frame count (u32). Frame: [u32 frame number if flag 0], then the words:

* word 0 (FAP 1): bits 31..23 the presence mask of the nine parameters (bit 31 = FAP 1 …
  bit 23 = FAP 50), bits 14..11 viseme_select1, 10..7 viseme_select2, 6..1 viseme_blend,
  0 viseme_def;
* word 1 (FAP 2): bits 19..17 expression_select1, 16..11 intensity1, 10..8 select2,
  7..2 intensity2, 1 init_face, 0 expression_def;
* words 2–8: FAPs 19, 20, 21, 22, 48, 49, 50 as signed 32-bit integers (FAPU).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpeg4fa.errors import FapRangeError, RawFapError, RawFapsError
from mpeg4fa.fap.codecs import RAW, FapCodec
from mpeg4fa.fap.sequence import EXPRESSION_FIELDS, VISEME_FIELDS, FapSequence
from mpeg4fa.fap.tables import MAX_BLEND, NUM_FAPS
from mpeg4fa.probe import Prober, matches, signature

__all__ = ["CODEC", "FLAG_FRAME_NUMBERS", "FRAME_BYTES", "HEADER", "LOW_LEVEL", "MAGIC", "PROBER",
           "RAW_FAPS", "VERSION", "WORDS", "RawFapError", "RawHeader", "decode_raw",
           "decode_raw_frames", "encode_raw", "encode_raw_frames", "is_raw"]

MAGIC = signature(RAW)
VERSION = 1
FLAG_FRAME_NUMBERS = 1
HEADER = struct.Struct(">4sBBHII")
#: The nine FAP numbers a raw frame carries, in word order.
RAW_FAPS = (1, 2, 19, 20, 21, 22, 48, 49, 50)
LOW_LEVEL = np.array(RAW_FAPS[2:], dtype=np.int64) - 1
WORDS = len(RAW_FAPS)
FRAME_BYTES = 4 * WORDS


@dataclass(frozen=True)
class RawHeader:
    frame_rate: float
    frame_count: int
    frame_numbers: bool = False

    def to_bytes(self) -> bytes:
        return HEADER.pack(MAGIC, VERSION, FLAG_FRAME_NUMBERS if self.frame_numbers else 0, 0,
                           int(round(self.frame_rate * 1000)), self.frame_count)

    @property
    def frame_bytes(self) -> int:
        return FRAME_BYTES + (4 if self.frame_numbers else 0)

    @classmethod
    def parse(cls, data: bytes) -> RawHeader:
        if len(data) < HEADER.size or not is_raw(data):
            raise RawFapError("not a raw FAP stream (no FAPR header)", offset=0)
        _, version, flags, _, rate, count = HEADER.unpack_from(data)
        if version != VERSION:
            raise RawFapError(f"unsupported raw FAP stream version {version}", offset=4)
        if rate == 0:
            raise RawFapError("frame rate 0", offset=8)
        return cls(rate / 1000.0, count, bool(flags & FLAG_FRAME_NUMBERS))


def _check_carried(seq: FapSequence, drop_other: bool) -> None:
    other = np.ones(NUM_FAPS, dtype=bool)
    other[np.array(RAW_FAPS) - 1] = False
    extra = seq.mask[:, other]
    if extra.any() and not drop_other:
        frame, k = map(int, np.argwhere(extra)[0])
        fap = int(np.flatnonzero(other)[k]) + 1
        raise RawFapsError(frame, fap)


def _check_widths(seq: FapSequence) -> None:
    """The raw words hold blend/intensities in 6 bits: 0..63, not the 64 or more an FBA
    decoder may output (sequence.VE_CODABLE_MAX)."""
    for col, data, fields in ((0, seq.viseme, (2,)), (1, seq.expression, (1, 3))):
        for k in fields:
            bad = seq.mask[:, col] & (data[:, k] > MAX_BLEND)
            if bad.any():
                frame = int(np.flatnonzero(bad)[0])
                name = (VISEME_FIELDS if col == 0 else EXPRESSION_FIELDS)[k]
                raise FapRangeError(f"value {int(data[frame, k])} outside 0..{MAX_BLEND} (6 bits "
                                    "in the raw stream)", frame=frame,
                                    fap=col + 1, field=name, value=float(data[frame, k]))


def _frame_words(seq: FapSequence) -> np.ndarray:
    """(n, 9) uint32 words of every frame."""
    n = len(seq)
    cols = np.array(RAW_FAPS) - 1
    present = seq.mask[:, cols].astype(np.uint32)
    maskbits = (present << np.arange(31, 22, -1, dtype=np.uint32)).sum(axis=1, dtype=np.uint32)
    v = seq.viseme.astype(np.uint32) * seq.mask[:, :1]
    e = seq.expression.astype(np.uint32) * seq.mask[:, 1:2]
    words = np.zeros((n, WORDS), dtype=np.uint32)
    words[:, 0] = maskbits | (v[:, 0] << 11) | (v[:, 1] << 7) | (v[:, 2] << 1) | v[:, 3]
    words[:, 1] = ((e[:, 0] << 17) | (e[:, 1] << 11) | (e[:, 2] << 8) | (e[:, 3] << 2)
                   | (e[:, 4] << 1) | e[:, 5])
    low = np.rint(seq.values[:, LOW_LEVEL]).astype(np.int64)
    low = np.where(seq.mask[:, LOW_LEVEL], low, 0)
    if np.any(np.abs(low) >= 1 << 31):
        frame, k = map(int, np.argwhere(np.abs(low) >= 1 << 31)[0])
        raise FapRangeError("value does not fit 32 bits", frame=frame, fap=RAW_FAPS[2 + k])
    words[:, 2:] = low.astype(np.int32).view(np.uint32)
    return words


def encode_raw_frames(seq: FapSequence, drop_other: bool = False) -> tuple[bytes, list[bytes]]:
    """``(header, packets)``: the 16-byte stream header and one 36-byte packet per frame
    (40 with frame numbers) — what a container carries per access unit."""
    seq.validate()
    _check_widths(seq)
    _check_carried(seq, drop_other)
    fn = seq.frame_numbers
    numbered = bool(len(seq)) and not np.array_equal(fn, np.arange(len(seq)))
    header = RawHeader(seq.frame_rate, len(seq), numbered)
    words = _frame_words(seq).astype(">u4")
    packets = []
    for i in range(len(seq)):
        body = words[i].tobytes()
        packets.append(struct.pack(">I", int(fn[i])) + body if numbered else body)
    return header.to_bytes(), packets


def encode_raw(seq: FapSequence, drop_other: bool = False) -> bytes:
    """The whole raw stream of ``seq`` (header + frames)."""
    header, packets = encode_raw_frames(seq, drop_other)
    return header + b"".join(packets)


def decode_raw_frames(header: RawHeader, body: bytes, offset: int = HEADER.size) -> FapSequence:
    """Decode ``body`` holding whole frames of a stream with ``header``."""
    size = header.frame_bytes
    if len(body) % size:
        raise RawFapError(f"{len(body)} bytes of frames is not a multiple of {size}",
                          offset=offset + len(body) // size * size)
    n = len(body) // size
    raw = np.frombuffer(body, dtype=">u4").reshape(n, size // 4).astype(np.uint32)
    if header.frame_numbers:
        numbers, words = raw[:, 0].astype(np.int64), raw[:, 1:]
    else:
        numbers, words = np.arange(n, dtype=np.int64), raw
    seq = FapSequence.empty(n, header.frame_rate)
    cols = np.array(RAW_FAPS) - 1
    w0, w1 = words[:, 0].astype(np.int64), words[:, 1].astype(np.int64)
    present = (w0[:, None] >> np.arange(31, 22, -1)) & 1
    seq.mask[:, cols] = present.astype(bool)
    seq.viseme[:] = np.stack([(w0 >> 11) & 15, (w0 >> 7) & 15, (w0 >> 1) & 63, w0 & 1], axis=1)
    seq.expression[:] = np.stack([(w1 >> 17) & 7, (w1 >> 11) & 63, (w1 >> 8) & 7,
                                  (w1 >> 2) & 63, (w1 >> 1) & 1, w1 & 1], axis=1)
    seq.viseme[~seq.mask[:, 0]] = 0
    seq.expression[~seq.mask[:, 1]] = 0
    seq.values[:, LOW_LEVEL] = np.where(seq.mask[:, LOW_LEVEL],
                                        words[:, 2:].view(np.int32), 0)
    seq.frame_numbers[:] = numbers
    if n > 1 and np.any(np.diff(numbers) <= 0):
        bad = int(np.flatnonzero(np.diff(numbers) <= 0)[0]) + 1
        raise RawFapError(f"frame numbers must increase (frame {bad})",
                          offset=offset + bad * size)
    try:
        seq.validate()
    except FapRangeError as exc:
        raise RawFapError(f"invalid value: {exc}",
                          offset=offset + (exc.frame or 0) * size) from None
    return seq


def decode_raw(data: bytes) -> FapSequence:
    """Decode a whole raw FAP stream; the frame count must match the header."""
    header = RawHeader.parse(data)
    seq = decode_raw_frames(header, data[HEADER.size:])
    if len(seq) != header.frame_count:
        raise RawFapError(f"header announces {header.frame_count} frames, stream holds "
                          f"{len(seq)}", offset=12)
    return seq


def is_raw(head: bytes) -> bool:
    """Does ``head`` start a raw FAP stream?"""
    return matches(head, RAW)


def _probe(path: str, show_frames: bool) -> dict:
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        seq = decode_raw(data)
    except RawFapError as exc:
        raise RawFapError(exc.reason, path=path, offset=exc.offset) from None
    duration = seq.duration
    info = {"format": "raw-fap", "filename": path, "frame_rate": seq.frame_rate,
            "frame_count": len(seq), "duration": duration,
            "bitrate": 8 * (len(data) - HEADER.size) / duration if duration else 0.0,  # bit/s
            "bytes": len(data), "faps": list(RAW_FAPS)}
    if show_frames:
        header = RawHeader.parse(data)
        info["frames"] = [
            {"index": i, "frame_number": int(seq.frame_numbers[i]),
             "mask": [int(k) + 1 for k in np.flatnonzero(seq.mask[i])],
             "bits": 8 * header.frame_bytes, "pts": float(seq.timestamps[i])}
            for i in range(len(seq))]
    return info


PROBER = Prober("raw-fap", _probe, lambda path: decode_raw(Path(path).read_bytes()))


def _decode(data: bytes, errors: str) -> FapSequence:
    return decode_raw(data)  # no resynchronisation: frames have no start codes


#: The raw FAP stream; container codec id 1.
CODEC = FapCodec(RAW, 1, ".rfap", "a raw FAP stream", __name__, False, is_raw, _decode,
                 encode_raw, encode_raw_frames)
