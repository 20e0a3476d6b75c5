"""FBA face-object syntax shared by the encoder and the decoder: start codes, the
``fba_object_plane`` header, the intra face-data header, the new min/max tables, the range
rules of the predictive coder, and the registry of face-data coders by ``coding_type``.

Facts: ``mpeg4-fba-facts.md`` §1 (start codes, layout), §2 (plane header), §3.2–§3.4 (intra
data, mask types, min/max tables), §4.7 (range initialisation), §3.8 (viseme/expression
ranges). Every ``read_*`` has a ``write_*`` twin producing the same bits.

Face-data coders. The plane header and the common intra header (``fap_quant``, masks,
``suggested_gender``, ``coding_type``) are parsed here; what follows ``coding_type`` in an
intra frame, and the whole data of the P frames after it, belongs to the coder registered
for that ``coding_type`` (0 = predictive, :mod:`mpeg4fa.fap.fba.predictive`). A coder for
another type (the DCT mode, ``coding_type = 1``) registers itself with
:func:`register_face_coder` and is found by :func:`face_coder`; see ``docs/formats/fba.md``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Protocol

import numpy as np

from mpeg4fa.errors import BitReadError, FbaStreamError, FbaTruncatedError, ParameterError
from mpeg4fa.fap.bitio import BitReader, BitWriter
from mpeg4fa.fap.tables import GROUP_BOUNDS, I_DEFAULT_MAX, NUM_FAPS, NUM_GROUPS, P_DEFAULT_MAX
from mpeg4fa.probe import FBA, FBA_OLD, signature

__all__ = ["BAP_PARAMSET", "DCT_CODING", "DEFAULT_FRAME_RATE", "END_CODES", "FACE_CODER_MODULES",
           "FAP_PARAMSET", "FBA_OBJECT_END_CODE", "FBA_OBJECT_PLANE_START_CODE",
           "FBA_OBJECT_PLANE_START_CODE_OLD", "FBA_OBJECT_START_CODE", "FBA_OBJECT_START_CODE_OLD",
           "MAX_RANGE_CODE", "MINMAX_TABLES", "OBJECT_START_CODES", "PLANE_START_CODES",
           "PREDICTIVE_CODING", "RANGE_DELTA", "VE_I_MAX", "VE_SCALED", "FaceCoder", "FaceDecoder",
           "FaceEncoder", "FaceFrame", "FbaStreamError", "FbaTruncatedError", "FrameRun",
           "IntraHeader", "PlaneHeader", "Ranges", "RunStop", "cdiv", "face_coder",
           "frame_rate_value", "mask_types_for", "read_intra_header", "read_minmax",
           "read_plane_header", "read_skip_frames", "register_face_coder", "ve_scaled_max",
           "write_intra_header", "write_minmax", "write_plane_header", "write_skip_frames"]

#: ``fba_object_start_code`` and its old value: the FBA signatures of :mod:`mpeg4fa.probe`.
FBA_OBJECT_START_CODE = int.from_bytes(signature(FBA), "big")
FBA_OBJECT_START_CODE_OLD = int.from_bytes(signature(FBA_OLD), "big")
FBA_OBJECT_PLANE_START_CODE = 0x000001BB
FBA_OBJECT_PLANE_START_CODE_OLD = 0x00000103
#: visual_object_sequence_end_code, which Visage writes at the end of a face stream.
FBA_OBJECT_END_CODE = 0x000001B1
OBJECT_START_CODES = (FBA_OBJECT_START_CODE, FBA_OBJECT_START_CODE_OLD)
PLANE_START_CODES = (FBA_OBJECT_PLANE_START_CODE, FBA_OBJECT_PLANE_START_CODE_OLD)
END_CODES = (FBA_OBJECT_END_CODE,)

FAP_PARAMSET = 1  # bit of weight 1 of the 2-bit paramset mask: face data present
BAP_PARAMSET = 2  # bit of weight 2: body data present
PREDICTIVE_CODING = 0
DCT_CODING = 1
RANGE_DELTA = 60  # min/max codes are in steps of 60 quantised units (§3.4)
MAX_RANGE_CODE = 31  # 5-bit codes
#: Default rate when a stream never sends one (V-COM ``DEF_FRAME_RATE``).
DEFAULT_FRAME_RATE = 30.0

#: Index (0-based FAP) where each mask group starts, for the min/max marker counter (§3.4).
_GROUP_STARTS = frozenset(GROUP_BOUNDS[1:-1])
#: The four min/max tables, in bitstream order.
MINMAX_TABLES = ("i_max", "i_min", "p_max", "p_min")


# -- C arithmetic ---------------------------------------------------------------------------

def cdiv(a: int, b: int) -> int:
    """Integer division truncating toward zero, as C does (§4.10)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


# -- plane header (§2) ------------------------------------------------------------------------

@dataclass
class PlaneHeader:
    """The header of one ``fba_object_plane``.

    ``frame_rate`` is ``(frame_rate, seconds, frequency_offset)`` and ``time_code`` is
    ``(hours, minutes, marker_bit, seconds)``, each None when its flag is 0 (both exist only
    in intra frames); ``skip`` is ``number_of_frames_to_skip`` or None when ``skip_frames``
    is 0; ``start_code`` says whether a plane start code preceded the header.
    """

    is_intra: bool
    paramset: int = FAP_PARAMSET
    frame_rate: tuple[int, int, int] | None = None
    time_code: tuple[int, int, int, int] | None = None
    skip: int | None = None
    start_code: bool = False

    @property
    def frames_skipped(self) -> int:
        return self.skip or 0


def frame_rate_value(fields: tuple[int, int, int]) -> float:
    """Frames per second from (frame_rate, seconds, frequency_offset) (§2, V-CP formula).

    Our choice: frequency_offset multiplies by 1000/1001 in floating point (V-DEC computes
    ``1000/1001`` in integers and gets 0; docs/conformance.md).
    """
    rate, sixteenths, offset = fields
    value = rate + sixteenths / 16.0
    return value * 1000.0 / 1001.0 if offset else value


def write_skip_frames(w: BitWriter, n: int) -> None:
    """4-bit nibbles summing to ``n``, continued while a nibble is 15 (§2)."""
    while True:
        nibble = min(n, 15)
        w.write(4, nibble)
        n -= nibble
        if nibble < 15:
            return


def read_skip_frames(r: BitReader) -> int:
    total = 0
    while True:
        nibble = r.read(4)
        total += nibble
        if nibble < 15:
            return total


def write_plane_header(w: BitWriter, h: PlaneHeader) -> None:
    """Write ``h`` (face paramset only; with ``start_code`` the stuffing and code first)."""
    if h.start_code:
        w.next_start_code()
        w.write(32, FBA_OBJECT_PLANE_START_CODE)
    w.write_flag(h.is_intra)
    w.write(2, h.paramset)
    if h.is_intra and h.paramset & FAP_PARAMSET:
        w.write_flag(h.frame_rate is not None)
        if h.frame_rate is not None:
            rate, sixteenths, offset = h.frame_rate
            w.write(8, rate)
            w.write(4, sixteenths)
            w.write(1, offset)
        w.write_flag(h.time_code is not None)
        if h.time_code is not None:
            hours, minutes, marker, seconds = h.time_code
            w.write(5, hours)
            w.write(6, minutes)
            w.write(1, marker)
            w.write(6, seconds)
    if h.paramset & FAP_PARAMSET:
        w.write_flag(h.skip is not None)
        if h.skip is not None:
            write_skip_frames(w, h.skip)


def read_plane_header(r: BitReader) -> PlaneHeader:
    """Read a plane header; a plane start code (after stuffing) is consumed first (§1.2)."""
    start_code = False
    if r.nextbits_bytealigned() in PLANE_START_CODES:
        r.next_start_code()
        r.read(32)
        start_code = True
    is_intra = r.read_flag()
    paramset = r.read(2)
    if paramset != FAP_PARAMSET:
        raise FbaStreamError(f"paramset {paramset:02b}: only face data (01) is supported "
                             "(body/BAP data is outside this codec)", bit_offset=r.pos - 2)
    h = PlaneHeader(is_intra, paramset, start_code=start_code)
    if is_intra:
        if r.read_flag():
            h.frame_rate = (r.read(8), r.read(4), r.read(1))
        if r.read_flag():
            h.time_code = (r.read(5), r.read(6), r.read(1), r.read(6))
    if r.read_flag():
        h.skip = read_skip_frames(r)
    return h


# -- intra face-data header (§3.2, §3.3) --------------------------------------------------------

@dataclass
class IntraHeader:
    """The part of intra face data common to all coding types.

    ``mask_types[g]`` is ``fap_mask_type`` of group g+1 (0 none, 1/2 explicit bits, 3 all);
    ``mask`` (68 bools) is the resulting set of coded FAPs.
    """

    quant: int
    mask_types: tuple[int, ...]
    mask: np.ndarray
    suggested_gender: int = 0
    coding_type: int = PREDICTIVE_CODING


def mask_types_for(mask: np.ndarray, explicit_type: int | tuple[int, ...] = 1
                   ) -> tuple[int, ...]:
    """The cheapest mask type per group for ``mask``: 0 none, 3 all, else ``explicit_type``
    (1 or 2; one value for every group or a tuple of 10, one per group)."""
    explicit = (explicit_type,) * NUM_GROUPS if isinstance(explicit_type, int) \
        else tuple(explicit_type)
    types = []
    for g in range(NUM_GROUPS):
        part = mask[GROUP_BOUNDS[g]:GROUP_BOUNDS[g + 1]]
        types.append(0 if not part.any() else 3 if part.all() else explicit[g])
    return tuple(types)


def write_intra_header(w: BitWriter, h: IntraHeader) -> None:
    w.write(5, h.quant)
    for g in range(NUM_GROUPS):
        w.write_flag(1)  # marker bit
        w.write(2, h.mask_types[g])
        if h.mask_types[g] in (1, 2):
            for i in range(GROUP_BOUNDS[g], GROUP_BOUNDS[g + 1]):
                w.write_flag(h.mask[i])
    w.write(1, h.suggested_gender)
    w.write(1, h.coding_type)


def read_intra_header(r: BitReader) -> IntraHeader:
    quant = r.read(5)
    mask = np.zeros(NUM_FAPS, dtype=bool)
    types = []
    for g in range(NUM_GROUPS):
        if not r.read_flag():
            raise FbaStreamError(f"marker bit before the mask type of group {g + 1} is 0",
                                 bit_offset=r.pos - 1)
        t = r.read(2)
        types.append(t)
        lo, hi = GROUP_BOUNDS[g], GROUP_BOUNDS[g + 1]
        if t in (1, 2):
            for i in range(lo, hi):
                mask[i] = r.read_flag()
        elif t == 3:
            mask[lo:hi] = True
    gender = r.read(1)
    coding_type = r.read(1)
    return IntraHeader(quant, tuple(types), mask, gender, coding_type)


# -- new min/max tables (§3.4) -----------------------------------------------------------------

def _minmax_layout(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Bit layout of one min/max table for ``mask`` (§3.4): positions of the marker bits,
    start positions of the 5-bit codes (one per masked FAP 3..68, ascending) and the
    table's length in bits. A marker precedes every 4th FAP position of a group."""
    markers, codes = [], []
    pos = j = 0
    for i in range(2, NUM_FAPS):
        if i in _GROUP_STARTS:
            j = 0
        if j % 4 == 0:
            markers.append(pos)
            pos += 1
        if mask[i]:
            codes.append(pos)
            pos += 5
        j += 1
    return np.array(markers, dtype=np.int64), np.array(codes, dtype=np.int64), pos


_WEIGHTS = np.array([16, 8, 4, 2, 1], dtype=np.int64)


def write_minmax(w: BitWriter, flags: tuple[bool, bool, bool, bool], codes: np.ndarray,
                 mask: np.ndarray) -> None:
    """Write the flagged tables of ``codes`` ((4, 68) 5-bit codes, order of
    :data:`MINMAX_TABLES`) for the masked FAPs, with their marker bits."""
    markers, starts, length = _minmax_layout(mask)
    low = np.flatnonzero(mask[2:]) + 2
    for t in range(4):
        if not flags[t]:
            continue
        values = np.asarray(codes[t], dtype=np.int64)[low]
        if np.any((values < 0) | (values > MAX_RANGE_CODE)):
            raise ParameterError(f"{MINMAX_TABLES[t]} codes must be 0..{MAX_RANGE_CODE}")
        bits = np.zeros(length, dtype=np.uint8)
        bits[markers] = 1
        bits[starts[:, None] + np.arange(5)] = (values[:, None] // _WEIGHTS) & 1
        w.write_bits(bits)


def read_minmax(r: BitReader, flags: tuple[bool, bool, bool, bool],
                mask: np.ndarray) -> np.ndarray:
    """The inverse of :func:`write_minmax`; entries not transmitted are -1."""
    codes = np.full((4, NUM_FAPS), -1, dtype=np.int64)
    markers, starts, length = _minmax_layout(mask)
    low = np.flatnonzero(mask[2:]) + 2
    for t in range(4):
        if not flags[t]:
            continue
        at = r.pos
        bits = r.read_bits(length).astype(np.int64)
        if not bits[markers].all():
            bad = int(markers[np.argmin(bits[markers])])
            raise FbaStreamError(f"marker bit in the {MINMAX_TABLES[t]} table is 0",
                                 bit_offset=at + bad)
        codes[t, low] = bits[starts[:, None] + np.arange(5)] @ _WEIGHTS
    return codes


# -- ranges of the predictive coder (§3.8, §4.7) ------------------------------------------------

VE_I_MAX = (14, 14, 63, 6, 63, 6, 63)
#: ve sub-fields scaled by fap_quant (viseme_blend, the two expression intensities).
VE_SCALED = (2, 4, 6)


def ve_scaled_max(quant: int) -> int:
    """Largest quantised blend/intensity: ``(63 + q/2) / q`` (V-DEC rule, §3.8)."""
    return (63 + quant // 2) // quant if quant else 63


@dataclass
class Ranges:
    """Symbol ranges of the predictive coder, in quantised units.

    Low-level arrays are indexed by FAP index (0..67; entries 0 and 1 unused); ``ve_*`` by
    the seven viseme/expression sub-fields (§3.8).
    """

    i_min: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FAPS, dtype=np.int64))
    i_max: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FAPS, dtype=np.int64))
    p_min: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FAPS, dtype=np.int64))
    p_max: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FAPS, dtype=np.int64))
    ve_i_min: np.ndarray = field(default_factory=lambda: np.zeros(7, dtype=np.int64))
    ve_i_max: np.ndarray = field(default_factory=lambda: np.array(VE_I_MAX, dtype=np.int64))
    ve_p_min: np.ndarray = field(default_factory=lambda: -np.array(VE_I_MAX, dtype=np.int64))
    ve_p_max: np.ndarray = field(default_factory=lambda: np.array(VE_I_MAX, dtype=np.int64))

    def copy(self) -> Ranges:
        return Ranges(*(getattr(self, n).copy() for n in self.__dataclass_fields__))

    def set_ve_scaled(self, quant: int) -> None:
        """Blend/intensity ranges for ``quant`` by the V-DEC rule (no change if 0)."""
        if quant:
            m = ve_scaled_max(quant)
            for k in VE_SCALED:
                self.ve_i_max[k] = m
                self.ve_p_max[k] = m
                self.ve_p_min[k] = -m

    def install_defaults_if_unset(self, quant: int) -> bool:
        """V-DEC's one-time default install (§4.7 step 1): only while FAP 4's I range is
        0/0. Returns True if it installed them."""
        if self.i_max[3] or self.i_min[3]:
            return False
        for name, table in (("i_max", I_DEFAULT_MAX), ("p_max", P_DEFAULT_MAX)):
            rounded = -(-table.astype(np.int64) // RANGE_DELTA) * RANGE_DELTA
            scaled = rounded // quant if quant else rounded
            getattr(self, name)[2:] = scaled[2:]
            getattr(self, name.replace("max", "min"))[2:] = -scaled[2:]
        self.set_ve_scaled(quant)
        return True

    def apply_codes(self, codes: np.ndarray, quant: int) -> None:
        """Overwrite ranges from transmitted 5-bit codes (-1 = not sent; §3.4)."""
        scaler = quant or 1
        for t, name in enumerate(MINMAX_TABLES):
            sent = codes[t] >= 0
            value = codes[t][sent] * RANGE_DELTA // scaler
            getattr(self, name)[sent] = -value if name.endswith("min") else value


# -- face-data coders by coding_type -----------------------------------------------------------

@dataclass
class FaceFrame:
    """Reconstructed face parameters of one frame: 68 values (FAPU; FAPs 1/2 unused), the
    four viseme and six expression fields (sequence order of :mod:`mpeg4fa.fap.sequence`)."""

    values: np.ndarray
    viseme: np.ndarray
    expression: np.ndarray


class RunStop(IntEnum):
    """Why a face decoder's fast run of P frames (its optional ``decode_run``) stopped, in
    terms of the stream rather than of one coder: ``LIMIT`` (the frame limit, call again),
    ``INTRA`` / ``PLANE`` (the next plane is an intra plane / has a header the driver reads),
    ``END`` (an end code), ``DATA`` (the data ran out), ``PARAMSET`` (a plane header names a
    parameter set the driver must reject)."""

    LIMIT = 0
    INTRA = 1
    PLANE = 2
    END = 3
    DATA = 4
    PARAMSET = 5


@dataclass
class FrameRun:
    """The P frames a face decoder's ``decode_run`` decoded at once: one row per frame
    (``values`` FAPU, the ``viseme``/``expression`` fields, ``skip`` frames skipped before
    it, its ``start``/``end`` bit), why the run stopped, and the error that stopped it
    (raised by the driver after it kept the frames decoded before it)."""

    values: np.ndarray
    viseme: np.ndarray
    expression: np.ndarray
    skip: np.ndarray
    start: np.ndarray
    end: np.ndarray
    stop: RunStop
    error: FbaStreamError | None


class FaceDecoder(Protocol):
    """Decodes face data of one ``coding_type`` (everything after the common intra header
    in intra frames, everything after the plane header in P frames). A decoder may also
    have ``decode_run(r, limit, first_frame) -> FrameRun`` decoding many P frames at
    once, and ``fill_skipped(count) -> list[FaceFrame]``: the frames of up to ``count``
    slots the plane just decoded skips (``number_of_frames_to_skip``) that its data
    covers — a DCT segment's values past its plane (docs/formats/fap-dct.md §2); the
    driver hands them out at their slots' presentation times."""

    def decode_intra(self, r: BitReader, header: IntraHeader, frame: int) -> FaceFrame: ...

    def decode_predictive(self, r: BitReader, frame: int) -> FaceFrame: ...


class FaceEncoder(Protocol):
    """Encodes face data of one ``coding_type``; the mirror image of :class:`FaceDecoder`.
    ``target`` holds the values to code; the return value is the decoder's reconstruction.
    ``encode_intra`` also takes the keyword arguments of its coding type (the predictive
    coder's min/max flags and ranges, the DCT coder's planned segments), which the
    coding type's driver passes through :class:`~mpeg4fa.fap.fba.encoder.FbaWriter`."""

    def encode_intra(self, w: BitWriter, header: IntraHeader, target: FaceFrame,
                     frame: int, *args: Any, **options: Any) -> FaceFrame: ...

    def encode_predictive(self, w: BitWriter, target: FaceFrame, frame: int) -> FaceFrame: ...


@dataclass(frozen=True)
class FaceCoder:
    """A registered coding type: factories of its decoder and encoder."""

    coding_type: int
    name: str
    decoder: Callable[[], FaceDecoder]
    encoder: Callable[..., FaceEncoder]


_FACE_CODERS: dict[int, FaceCoder] = {}
#: Modules imported on first lookup so that their coders register themselves.
FACE_CODER_MODULES: list[str] = ["mpeg4fa.fap.fba.predictive", "mpeg4fa.fap.dct.coder"]


def register_face_coder(coder: FaceCoder) -> None:
    """Make ``coder`` the handler of its ``coding_type`` bit value."""
    _FACE_CODERS[coder.coding_type] = coder


def face_coder(coding_type: int) -> FaceCoder:
    """The coder registered for ``coding_type`` (raises FbaStreamError if none)."""
    for module in FACE_CODER_MODULES:
        if coding_type in _FACE_CODERS:
            break
        importlib.import_module(module)
    try:
        return _FACE_CODERS[coding_type]
    except KeyError:
        raise FbaStreamError(f"coding_type {coding_type}: no face coder registered") from None


def first_coding_type(data: bytes) -> int:
    """The ``coding_type`` of the first intra frame of the FBA stream ``data`` (which starts
    with its ``fba_object_start_code``: :func:`mpeg4fa.probe.sniff` checked it);
    :data:`PREDICTIVE_CODING` when the first frame is not intra or cannot be read (still an
    FBA stream: assume the common mode)."""
    r = BitReader(data, 32)
    try:
        header = read_plane_header(r)
        if header.is_intra:
            return read_intra_header(r).coding_type
    except (FbaStreamError, BitReadError):
        pass
    return PREDICTIVE_CODING
