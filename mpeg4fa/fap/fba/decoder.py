"""FBA face bitstream → :class:`~mpeg4fa.fap.sequence.FapSequence`, with per-frame header
information and bit counts; whole streams (:func:`decode_fba`) or incrementally
(:class:`FbaStreamDecoder`: bytes as they arrive, or one packet per frame).

Facts: ``mpeg4-fba-facts.md`` §1.2 (layout, optional plane start codes, end detection),
§2 (header, PTS), §3–§4 (face data, via the coder registered for the intra frame's
``coding_type``). Decisions where the standard text was not available are in
``docs/formats/fba.md`` and ``docs/conformance.md``.
"""

from __future__ import annotations

import dataclasses
import importlib
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mpeg4fa.errors import (
    BitReadError,
    FapCodecError,
    FbaStreamError,
    FbaTruncatedError,
    ParameterError,
)
from mpeg4fa.fap.bitio import BitReader
from mpeg4fa.fap.codecs import ARITH, FapCodec
from mpeg4fa.fap.fba.syntax import (
    DEFAULT_FRAME_RATE,
    END_CODES,
    FBA_OBJECT_END_CODE,
    FBA_OBJECT_PLANE_START_CODE,
    OBJECT_START_CODES,
    PLANE_START_CODES,
    PREDICTIVE_CODING,
    FaceDecoder,
    FaceFrame,
    FrameRun,
    IntraHeader,
    PlaneHeader,
    RunStop,
    face_coder,
    frame_rate_value,
    read_intra_header,
    read_plane_header,
)
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.tables import NUM_FAPS
from mpeg4fa.packet import Packet
from mpeg4fa.probe import Prober

if TYPE_CHECKING:
    from mpeg4fa.fap.fba.rate_control import RateControlOptions

__all__ = ["CODEC", "ERROR_MODES", "PROBER", "FbaDecodeResult", "FbaFrameInfo",
           "FbaStreamDecoder", "LostRegion", "decode_fba", "describe_fba", "fba_codec"]

ERROR_MODES = ("strict", "resync")


@dataclass(frozen=True)
class FbaFrameInfo:
    """What the plane header and the governing intra frame say about one frame.

    ``bits`` counts the frame's bits (its plane start code and the stuffing before it
    included); ``pts`` is in seconds; ``mask`` lists the coded FAP numbers.
    """

    index: int
    is_intra: bool
    paramset: int
    quant: int
    coding_type: int
    mask: tuple[int, ...]
    bits: int
    bit_offset: int
    pts: float
    skip: int
    start_code: bool
    frame_rate: float
    time_code: tuple[int, int, int, int] | None = None

    @property
    def type(self) -> str:
        return "I" if self.is_intra else "P"


@dataclass(frozen=True)
class LostRegion:
    """Stream bits skipped by ``errors="resync"``: from ``bit_offset`` (where frame
    ``frame`` began) up to ``resume_bit`` (a plane start code, or the end), and why."""

    frame: int
    bit_offset: int
    resume_bit: int | None
    reason: str


@dataclass
class FbaDecodeResult:
    """A decoded stream: the sequence plus per-frame arrays (index = frame)."""

    sequence: FapSequence
    is_intra: np.ndarray
    bit_offset: np.ndarray
    bits: np.ndarray
    skip: np.ndarray
    start_code: np.ndarray
    pts: np.ndarray
    intra_index: np.ndarray
    intra_headers: list[IntraHeader]
    time_codes: dict[int, tuple[int, int, int, int]]
    frame_rates: np.ndarray
    total_bits: int
    lost: list[LostRegion] = field(default_factory=list)
    #: per intra frame (same order as ``intra_headers``): which of the four min/max tables
    #: (I max, I min, P max, P min) it sent; empty for coders without tables
    minmax_sent: list[tuple[bool, ...]] = field(default_factory=list)
    #: The face decoders used, by coding_type (for coder-specific inspection details).
    face_decoders: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sequence)

    def frame_info(self, i: int) -> FbaFrameInfo:
        intra = self.intra_headers[int(self.intra_index[i])]
        return FbaFrameInfo(
            i, bool(self.is_intra[i]), 1, intra.quant, intra.coding_type,
            tuple(int(k) + 1 for k in np.flatnonzero(intra.mask)), int(self.bits[i]),
            int(self.bit_offset[i]), float(self.pts[i]), int(self.skip[i]),
            bool(self.start_code[i]), float(self.frame_rates[i]), self.time_codes.get(i))

    @property
    def frames(self) -> list[FbaFrameInfo]:
        return [self.frame_info(i) for i in range(len(self))]

    @property
    def frame_rate(self) -> float:
        return self.sequence.frame_rate

    @property
    def duration(self) -> float:
        """Seconds covered: last PTS plus that frame's duration (skips included)."""
        if not len(self):
            return 0.0
        rate = self.frame_rates[-1]
        return float((round(self.pts[-1] * rate) + self.skip[-1] + 1) / rate)

    @property
    def bitrate(self) -> float:
        """Average bit rate in kbit/s over :attr:`duration`."""
        return self.total_bits / self.duration / 1000.0 if self.duration else 0.0


class _Collector:
    """Accumulates decoded frames as array chunks."""

    def __init__(self) -> None:
        self.values: list[np.ndarray] = []
        self.viseme: list[np.ndarray] = []
        self.expression: list[np.ndarray] = []
        self.skip: list[np.ndarray] = []
        self.start: list[np.ndarray] = []
        self.end: list[np.ndarray] = []
        self.intra: list[np.ndarray] = []
        self.start_code: list[np.ndarray] = []
        self.intra_index: list[np.ndarray] = []
        self.rate: list[np.ndarray] = []
        self.count = 0

    def add(self, values, viseme, expression, skip, start, end, intra, start_code, intra_index,
            rate) -> None:
        n = len(skip)
        self.values.append(values.reshape(n, NUM_FAPS))
        self.viseme.append(viseme.reshape(n, 4))
        self.expression.append(expression.reshape(n, 6))
        self.skip.append(np.asarray(skip, dtype=np.int64))
        self.start.append(np.asarray(start, dtype=np.int64))
        self.end.append(np.asarray(end, dtype=np.int64))
        self.intra.append(np.full(n, intra, dtype=bool))
        self.start_code.append(np.broadcast_to(np.asarray(start_code, dtype=bool), (n,)))
        self.intra_index.append(np.full(n, intra_index, dtype=np.int64))
        self.rate.append(np.full(n, rate, dtype=np.float64))
        self.count += n

    @staticmethod
    def _cat(chunks: list[np.ndarray], shape: tuple[int, ...], dtype) -> np.ndarray:
        return np.concatenate(chunks) if chunks else np.zeros(shape, dtype=dtype)


class _FaceStreamState:
    """Decoder state across frames: the coder of the current intra period and clocks."""

    def __init__(self) -> None:
        self.coders: dict[int, FaceDecoder] = {}
        self.coder: FaceDecoder | None = None
        self.intra_headers: list[IntraHeader] = []
        self.minmax_sent: list[tuple[bool, ...]] = []  # per intra frame: the four table flags
        self.rate = DEFAULT_FRAME_RATE
        self.time_codes: dict[int, tuple[int, int, int, int]] = {}

    def decode_frame(self, r: BitReader, index: int) -> tuple[PlaneHeader, FaceFrame, int]:
        """One frame through the Python path; returns (header, face, start bit).

        Errors get the frame index and the bit offset (truncation included)."""
        try:
            return self._decode_frame(r, index)
        except BitReadError as exc:
            raise FbaTruncatedError(f"truncated stream: {exc.reason}", bit_offset=exc.bit_offset,
                                 frame=index) from None
        except FbaStreamError as exc:
            if exc.frame is not None:
                raise
            raise exc.located(frame=index) from None

    def _decode_frame(self, r: BitReader, index: int) -> tuple[PlaneHeader, FaceFrame, int]:
        start = r.pos
        h = read_plane_header(r)
        if h.is_intra:
            intra = read_intra_header(r)
            coder = face_coder(intra.coding_type)
            if intra.coding_type not in self.coders:
                self.coders[intra.coding_type] = coder.decoder()
            self.coder = self.coders[intra.coding_type]
            face = self.coder.decode_intra(r, intra, index)
            self.intra_headers.append(intra)
            minmax = getattr(self.coder, "last_minmax", None)
            self.minmax_sent.append(tuple(minmax[0]) if minmax else ())
            if h.frame_rate is not None and frame_rate_value(h.frame_rate) > 0:
                self.rate = frame_rate_value(h.frame_rate)
            if h.time_code is not None:
                self.time_codes[index] = h.time_code
        else:
            if self.coder is None:
                raise FbaStreamError("P frame before the first intra frame", bit_offset=start,
                                     frame=index)
            face = self.coder.decode_predictive(r, index)
        return h, face, start

    def plane_frames(self, h: PlaneHeader, face: FaceFrame) -> list[tuple[FaceFrame, int]]:
        """The frames the plane just decoded stands for, each with the slots skipped after
        it: the plane's own frame, then those its coder fills in the slots the plane skips
        (``fill_skipped``: a DCT segment's values); the rest of the skip follows the last."""
        skip = h.frames_skipped
        fill = getattr(self.coder, "fill_skipped", None)
        faces = [face, *(fill(skip) if fill is not None and skip else [])]
        return [(f, 0) for f in faces[:-1]] + [(faces[-1], skip - len(faces) + 1)]


def _mask_face(face: FaceFrame, mask: np.ndarray) -> np.ndarray:
    return np.where(mask, face.values, 0)


def _truncated(exc: Exception) -> bool:
    return isinstance(exc, (BitReadError, FbaTruncatedError))


def decode_fba(data: bytes, errors: str = "strict") -> FbaDecodeResult:
    """Decode a whole FBA face stream (object start code … end code).

    ``errors="strict"`` raises :class:`FbaStreamError` naming the bit offset and frame;
    ``"resync"`` drops the damaged frame, skips to the next plane start code that begins
    an intra frame and records a :class:`LostRegion`.
    """
    if errors not in ERROR_MODES:
        raise ParameterError(f"errors must be one of {ERROR_MODES}")
    r = BitReader(data)
    if r.nbits < 32 or r.peek(32) not in OBJECT_START_CODES:
        raise FbaStreamError("not an FBA stream: no fba_object_start_code", bit_offset=0)
    r.pos = 32
    state = _FaceStreamState()
    out = _Collector()
    lost: list[LostRegion] = []
    while True:
        peek = r.nextbits_bytealigned()
        if peek in END_CODES:
            break
        if peek is None and r.remaining < 8:
            exc: Exception = FbaTruncatedError("stream ends without the end code",
                                            bit_offset=r.pos, frame=out.count)
            if errors == "strict":
                raise exc
            lost.append(LostRegion(out.count, r.pos, None, str(exc)))
            break
        frame_start = r.pos
        try:
            _decode_some(r, state, out)
        except (FbaStreamError, BitReadError) as exc:
            if errors == "strict":
                if isinstance(exc, BitReadError):
                    raise FbaTruncatedError(f"truncated stream: {exc.reason}",
                                         bit_offset=exc.bit_offset, frame=out.count) from None
                raise
            failed_at = max(frame_start, int(out.end[-1][-1]) if out.end else 0)
            resume = _resync(r, state, max(failed_at, getattr(exc, "bit_offset", 0) or 0))
            lost.append(LostRegion(out.count, failed_at, resume, str(exc)))
            if resume is None:
                break
    return _result(out, state, r.nbits, lost)


def _resync(r: BitReader, state: _FaceStreamState, after: int) -> int | None:
    """Move ``r`` before the next plane start code followed by an intra frame."""
    search = after + 1
    while True:
        at = r.find_start_code(PLANE_START_CODES, search)
        if at is None:
            return None
        if at + 33 <= r.nbits and r.peek(1, at + 32):
            r.pos = at - 8  # read_plane_header finds the code after a (virtual) stuffing byte
            state.coder = None
            return at
        search = at + 8


def _decode_some(r: BitReader, state: _FaceStreamState, out: _Collector) -> None:
    """Decode one frame in Python, then as many following P frames as the fast path takes."""
    index = out.count
    h, face, start = state.decode_frame(r, index)
    intra_idx = len(state.intra_headers) - 1
    mask = state.intra_headers[intra_idx].mask
    frames = state.plane_frames(h, face)
    out.add(_mask_face(face, mask)[None], face.viseme[None], face.expression[None],
            [frames[0][1]], [start], [r.pos], h.is_intra, h.start_code, intra_idx,
            state.rate)
    if len(frames) > 1:  # slots the plane fills: 0 bits each, at the plane's end
        filled = frames[1:]
        n = len(filled)
        out.add(np.stack([_mask_face(f, mask) for f, _ in filled]),
                np.stack([f.viseme for f, _ in filled]),
                np.stack([f.expression for f, _ in filled]), [s for _, s in filled],
                [r.pos] * n, [r.pos] * n, False, False, intra_idx, state.rate)
    run = getattr(state.coder, "decode_run", None)
    if run is None:
        return
    while True:
        res: FrameRun = run(r, 1 << 30, out.count)
        n = len(res.skip)
        if n:
            out.add(res.values, res.viseme, res.expression, np.maximum(res.skip, 0),
                    res.start, res.end, False, np.zeros(n, dtype=bool), intra_idx,
                    state.rate)
        if res.error is not None:
            raise res.error
        if res.stop == RunStop.LIMIT:
            continue
        if res.stop == RunStop.PARAMSET:
            read_plane_header(r)  # raises the paramset error at the right offset
        if res.stop == RunStop.DATA and r.nextbits_bytealigned() not in END_CODES:
            raise FbaTruncatedError("truncated stream: data ends inside a frame",
                                 bit_offset=r.pos, frame=out.count)
        return


def _result(out: _Collector, state: _FaceStreamState, nbits: int,
            lost: list[LostRegion]) -> FbaDecodeResult:
    n = out.count
    cat = _Collector._cat
    values = cat(out.values, (0, NUM_FAPS), np.int64)
    skip = cat(out.skip, (0,), np.int64)
    intra_index = cat(out.intra_index, (0,), np.int64)
    rates = cat(out.rate, (0,), np.float64)
    masks = np.array([h.mask for h in state.intra_headers], dtype=bool).reshape(-1, NUM_FAPS)
    mask = masks[intra_index] if n else np.zeros((0, NUM_FAPS), dtype=bool)
    frame_numbers = np.concatenate([[0], np.cumsum(skip + 1)[:-1]]) if n else np.zeros(0)
    if n and np.all(rates == rates[0]):
        pts = frame_numbers / rates[0]  # exact multiples of the frame period
    else:
        pts = np.cumsum(np.concatenate([[0.0], ((skip + 1) / rates)[:-1]]) if n else [])
    first_rate = float(rates[0]) if n else DEFAULT_FRAME_RATE
    seq = FapSequence(values.astype(np.int32), mask, cat(out.viseme, (0, 4), np.int64),
                      cat(out.expression, (0, 6), np.int64), first_rate, frame_numbers)
    seq.viseme[~mask[:, 0]] = 0
    seq.expression[~mask[:, 1]] = 0
    start = cat(out.start, (0,), np.int64)
    end = cat(out.end, (0,), np.int64)
    return FbaDecodeResult(seq, cat(out.intra, (0,), bool), start, end - start, skip,
                           cat(out.start_code, (0,), bool), pts, intra_index,
                           state.intra_headers, state.time_codes, rates, nbits, lost,
                           minmax_sent=state.minmax_sent, face_decoders=state.coders)


class FbaStreamDecoder:
    """Frame-at-a-time decoding for players and containers.

    Two ways to feed it: :meth:`feed` with consecutive pieces of a ``.fba`` byte stream
    (frames come out as soon as they are complete), or :meth:`decode_packet` with one
    access unit per call as :func:`mpeg4fa.fap.fba.encoder.encode_fba_packets` makes them
    (see ``docs/formats/fba.md``). Frames are :class:`~mpeg4fa.fap.sequence.FapFrame`
    with ``frame_number`` counting decoded frames plus skips.
    """

    def __init__(self) -> None:
        self._state = _FaceStreamState()
        self._buffer = b""
        self._pos = 0  # bit position in _buffer
        self._started = False
        self.finished = False
        self.frames_decoded = 0
        self._next_number = 0

    @property
    def frame_rate(self) -> float:
        return self._state.rate

    def _frames(self, h: PlaneHeader, face: FaceFrame) -> list[FapFrame]:
        """The frames of the plane just decoded (its own and those it fills)."""
        mask = self._state.intra_headers[-1].mask
        frames = []
        for f, skip in self._state.plane_frames(h, face):
            frames.append(FapFrame(
                _mask_face(f, mask).astype(np.int32), mask.copy(),
                VisemeParams(*map(int, f.viseme)) if mask[0] else None,
                ExpressionParams(*map(int, f.expression)) if mask[1] else None,
                self._next_number))
            self._next_number += skip + 1
            self.frames_decoded += 1
        return frames

    def feed(self, data: bytes, final: bool = False) -> list[FapFrame]:
        """Add bytes; return the frames completed by them (``final`` at end of input)."""
        keep = self._pos >> 3
        self._buffer = self._buffer[keep:] + bytes(data)
        self._pos -= 8 * keep
        r = BitReader(self._buffer, self._pos)
        frames: list[FapFrame] = []
        if not self._started:
            if r.nbits < 32:
                return frames
            if r.peek(32) not in OBJECT_START_CODES:
                raise FbaStreamError("not an FBA stream: no fba_object_start_code",
                                     bit_offset=0)
            r.pos = 32
            self._started = True
        while not self.finished:
            need = r.aligned_position() + 32
            if need > r.nbits and not final:
                break
            if r.nextbits_bytealigned() in END_CODES:
                self.finished = True
                break
            # a plane (a DCT segment may hold 16 frames of 68 FAPs) can be longer than what
            # has arrived: decode from a snapshot and wait for more when the data runs out
            saved = None if final else self._snapshot()
            start = r.pos
            try:
                h, face, _ = self._state.decode_frame(r, self.frames_decoded)
            except (FbaStreamError, BitReadError) as exc:
                if saved is not None and _truncated(exc):
                    self._restore(saved)
                    r.pos = start
                    break
                raise
            frames += self._frames(h, face)
        self._pos = r.pos
        return frames

    def decode_packet_frames(self, packet: bytes) -> list[FapFrame]:
        """Decode one access unit (plane start code, one plane, stuffing): the frames of
        its plane — one, or more when the plane's data covers the slots it skips (a DCT
        segment's plane, docs/formats/fap-dct.md §2). A packet holding only the
        fba_object_start_code (the decoder configuration) returns no frame."""
        r = BitReader(packet)
        if r.nbits >= 32 and r.peek(32) in OBJECT_START_CODES:
            if r.nbits <= 40:
                return []
            r.pos = 32
        if r.nbits >= 32 and r.peek(32) in PLANE_START_CODES:
            r.pos = 32
        h, face, _ = self._state.decode_frame(r, self.frames_decoded)
        return self._frames(h, face)

    def decode_packet(self, packet: bytes) -> FapFrame | None:
        """:meth:`decode_packet_frames` for a unit of at most one frame (None: the decoder
        configuration); a unit of several frames is a :class:`ParameterError` (use
        :meth:`decode_packet_frames`), never a frame lost."""
        frames = self.decode_packet_frames(packet)
        if len(frames) > 1:
            raise ParameterError(f"this unit holds {len(frames)} frames (a DCT segment's "
                                 "plane): use decode_packet_frames")
        return frames[0] if frames else None

    def _snapshot(self):
        s = self._state
        coder = s.coder
        inner = getattr(coder, "state", None)
        return (coder, None if inner is None else inner.copy(), len(s.intra_headers), s.rate,
                dict(s.time_codes), dict(s.coders))

    def _restore(self, saved) -> None:
        coder, inner, n_intra, rate, time_codes, coders = saved
        s = self._state
        s.coder, s.rate, s.time_codes, s.coders = coder, rate, time_codes, coders
        del s.intra_headers[n_intra:]
        if inner is not None:
            coder.state = inner


def describe_fba(result: FbaDecodeResult, nbytes: int, show_frames: bool) -> dict:
    """The ffprobe-like summary of a decoded stream (what ``mpeg4fa inspect`` prints)."""
    coding = sorted({face_coder(h.coding_type).name for h in result.intra_headers})
    info = {"format": "fba", "coding": "+".join(coding), "frame_rate": result.frame_rate,
            "frame_count": len(result), "duration": result.duration,
            # bit/s, as every prober reports it (ffprobe's unit)
            "bitrate": result.total_bits / result.duration if result.duration else 0.0,
            "bytes": nbytes,
            "intra_frames": int(result.is_intra.sum()),
            # frames with bits of their own (a DCT segment's plane also stands for the
            # frames its data fills, which have none)
            "planes": int(np.count_nonzero(result.bits)),
            "plane_start_codes": int(result.start_code.sum()),
            "faps": result.sequence.faps_used()}
    if result.lost:
        info["lost"] = [vars(x) for x in result.lost]
    if show_frames:
        info["frames"] = [
            {"index": f.index, "type": f.type, "paramset": f.paramset, "quant": f.quant,
             "mask": list(f.mask), "bits": f.bits, "pts": f.pts, "skip": f.skip,
             "bit_offset": f.bit_offset, "start_code": f.start_code,
             **({"time_code": list(f.time_code)} if f.time_code else {})}
            for f in result.frames]
        for decoder in result.face_decoders.values():  # e.g. the DCT mode's segments
            info.update(getattr(decoder, "inspect_details", dict)())
    return info


def _probe(path: str, show_frames: bool) -> dict:
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        result = decode_fba(data)
    except FbaStreamError as exc:
        raise exc.located(path=path) from None
    return {"filename": path, **describe_fba(result, len(data), show_frames)}


PROBER = Prober("fba", _probe, lambda path: decode_fba(Path(path).read_bytes()).sequence)


# -- the codec entries of the FBA stream's modes ----------------------------------------
def fba_codec(name: str, codec_id: int, coding_type: int, description: str,
              encoder_module: str, encode: str, encode_packets: str, options: str,
              rate_controlled: bool = False) -> FapCodec:
    """The codec entry of the FBA stream in one ``coding_type``: told apart by the first
    intra frame's coding type, decoded by :func:`decode_fba` (both modes), encoded by
    ``encoder_module``'s ``encode(seq)`` and ``encode_packets(seq, options)`` (``options``:
    its options class, which takes ``quant``), imported when first called (a decoding
    command never loads an encoder). The FBA modes carry every FAP (``drop_other`` is
    moot); ``rate_controlled``: the mode codes within an error bound
    (:func:`mpeg4fa.fap.fba.rate_control.encode_rate_controlled`)."""
    def decode(data: bytes, errors: str) -> FapSequence:
        return decode_fba(data, errors).sequence

    def encoder(function: str) -> Callable:
        return getattr(importlib.import_module(encoder_module), function)

    def encode_stream(seq: FapSequence) -> bytes:
        return encoder(encode)(seq)

    def encode_units(seq: FapSequence, *, drop_other: bool = False, quant: int | None = None,
                     rate_control: RateControlOptions | None = None
                     ) -> tuple[bytes, list[Packet]]:
        if rate_control is not None:
            if not rate_controlled:
                raise FapCodecError(f"the {name} FAP codec has no rate control")
            from mpeg4fa.fap.fba.rate_control import encode_rate_controlled

            if quant is not None:
                rate_control = dataclasses.replace(rate_control, quants=(quant,))
            res = encode_rate_controlled(seq, rate_control, packetised=True)
            numbers = seq.frame_numbers[res.coded] - seq.frame_numbers[0]
            return res.data[:5], [Packet(int(i), p)
                                  for i, p in zip(numbers, res.packets, strict=True)]
        config, packets = encoder(encode_packets)(
            seq, None if quant is None else encoder(options)(quant=quant))
        return config, [Packet(i, p) for i, p in enumerate(packets)]

    return FapCodec(name, codec_id, ".fba", description, __name__, True, coding_type, decode,
                    encode_stream, encode_units,
                    struct.pack(">I", FBA_OBJECT_END_CODE),
                    struct.pack(">I", FBA_OBJECT_PLANE_START_CODE))


#: FBA stream, ``coding_type`` 0 (predictive, arithmetic coded); container codec id 2.
CODEC = fba_codec(ARITH, 2, PREDICTIVE_CODING, "an FBA stream (arithmetic coding)",
                  "mpeg4fa.fap.fba.encoder", "encode_fba", "encode_fba_packets",
                  "FbaEncoderOptions", rate_controlled=True)
