"""Predictive face coding (``coding_type = 0``): quantiser, closed-loop DPCM, the three
arithmetic-coded segments of a frame, and a kernel that decodes runs of P frames (plain
Python or numba, as :data:`mpeg4fa.fap.fba.arithmetic.SWITCH` decides).

Facts: ``mpeg4-fba-facts.md`` §3.5 (segments), §3.8 (viseme/expression fields), §4.5
(which models adapt), §4.6 (quantiser and prediction), §4.7 (ranges). Registered in
:mod:`mpeg4fa.fap.fba.syntax` as the coder of ``coding_type`` 0.

Model ids in the :class:`~mpeg4fa.fap.fba.arithmetic.ModelSet` of a :class:`PredictiveState`:
I models of the seven viseme/expression fields 0..6, of FAP index i ``7 + i``; P models
``75 + k`` and ``82 + i``.
"""

from __future__ import annotations

import numpy as np

from mpeg4fa._kernels import kernel
from mpeg4fa.errors import FapRangeError, FbaStreamError, FbaTruncatedError
from mpeg4fa.fap.bitio import BitReader, BitWriter
from mpeg4fa.fap.fba.arithmetic import (
    ERR_STUFFING,
    OK,
    SWITCH,
    ModelSet,
    decode_segment,
    encode_segment,
    segment_capacity,
)
from mpeg4fa.fap.fba.syntax import (
    END_CODES,
    PLANE_START_CODES,
    PREDICTIVE_CODING,
    FaceCoder,
    FaceFrame,
    IntraHeader,
    Ranges,
    RunStop,
    read_minmax,
    register_face_coder,
    write_minmax,
)
from mpeg4fa.fap.sequence import CODABLE_MAX
from mpeg4fa.fap.tables import (
    MAX_BLEND,
    MAX_INTENSITY,
    NUM_EXPRESSIONS,
    NUM_FAPS,
    NUM_VISEMES,
    QP,
)

__all__ = ["I_FAP", "I_VE", "NUM_MODELS", "P_FAP", "P_VE", "QP64", "RUN_CHUNK", "STOP_DATA",
           "STOP_END", "STOP_INTRA", "STOP_LIMIT", "STOP_PARAMSET", "STOP_PLANE", "VE_FIELDS",
           "VE_QUANTISED", "PredictiveDecoder", "PredictiveEncoder", "PredictiveState",
           "dequantize", "quantize"]

I_VE, I_FAP, P_VE, P_FAP = 0, 7, 75, 82
NUM_MODELS = 150
QP64 = QP.astype(np.int64)
#: The seven coded viseme/expression fields and their place in (viseme, expression).
VE_FIELDS = ("viseme_select1", "viseme_select2", "viseme_blend", "expression_select1",
             "expression_intensity1", "expression_select2", "expression_intensity2")
VE_QUANTISED = np.array([False, False, True, False, True, False, True])
_VE_MODELS = np.arange(P_VE, P_VE + 7, dtype=np.int64)
#: Largest valid value of each ve field (viseme 0..14, expression 0..6, blend/intensity 63).
_VE_MAX = np.array([NUM_VISEMES - 1, NUM_VISEMES - 1, MAX_BLEND, NUM_EXPRESSIONS - 1,
                    MAX_INTENSITY, NUM_EXPRESSIONS - 1, MAX_INTENSITY], dtype=np.int64)
_VIS_VE = (0, 1, 2)
_EXP_VE = (3, 4, 5, 6)
_EXP_COLUMNS = (0, 1, 2, 3)  # expression_select1, intensity1, select2, intensity2


def quantize(x: np.ndarray | int, step: np.ndarray | int) -> np.ndarray:
    """V-ENC ``quant``: 0 if ``|x| <= step/2`` else ``sign(x)·((|x| + step/2) / step)``;
    step 0 passes ``x`` through (§4.6). Integer inputs and outputs."""
    x = np.asarray(x, dtype=np.int64)
    step = np.asarray(step, dtype=np.int64)
    half = step // 2
    safe = np.where(step == 0, 1, step)
    level = np.where(np.abs(x) <= half, 0, (np.abs(x) + half) // safe)
    return np.where(step == 0, x, np.sign(x) * level)


def dequantize(q: np.ndarray | int, step: np.ndarray | int) -> np.ndarray:
    step = np.asarray(step, dtype=np.int64)
    return np.asarray(q, dtype=np.int64) * np.where(step == 0, 1, step)


class PredictiveState:
    """Everything both ends of the predictive coder track: ranges, fap_quant, the mask,
    the adaptive models and the last reconstruction (the predictor)."""

    def __init__(self) -> None:
        self.ranges = Ranges()
        self.quant = 1
        self.mask = np.zeros(NUM_FAPS, dtype=bool)
        self.low = np.zeros(0, dtype=np.int64)  # masked FAP indices 2..67
        self.models: ModelSet | None = None
        self.fap_prev = np.zeros(NUM_FAPS, dtype=np.int64)
        self.ve_prev = np.zeros(7, dtype=np.int64)
        self.flags = np.zeros(3, dtype=np.int64)  # viseme_def, init_face, expression_def

    def start_intra(self, quant: int, mask: np.ndarray) -> None:
        """Adopt the intra frame's quant and mask and rebuild all models uniform (§4.5)."""
        self.quant = quant
        self.mask = np.asarray(mask, dtype=bool).copy()
        self.low = np.flatnonzero(self.mask[2:]).astype(np.int64) + 2
        r = self.ranges
        sizes = np.zeros(NUM_MODELS, dtype=np.int64)
        for fap, fields in ((0, _VIS_VE), (1, _EXP_VE)):
            if self.mask[fap]:
                for k in fields:
                    sizes[I_VE + k] = r.ve_i_max[k] - r.ve_i_min[k] + 1
                    sizes[P_VE + k] = r.ve_p_max[k] - r.ve_p_min[k] + 1
        sizes[I_FAP + self.low] = r.i_max[self.low] - r.i_min[self.low] + 1
        sizes[P_FAP + self.low] = r.p_max[self.low] - r.p_min[self.low] + 1
        # every range holds 0 (min = -code·60/q <= 0 <= max), so no model is empty
        self.models = ModelSet(sizes)

    @property
    def steps(self) -> np.ndarray:
        """Quantiser step of every FAP: QP · fap_quant (0 = no quantisation)."""
        return QP64 * self.quant

    def frame(self) -> FaceFrame:
        """The current reconstruction as a :class:`FaceFrame`."""
        vp, fl = self.ve_prev, self.flags
        return FaceFrame(self.fap_prev.copy(),
                         np.array([vp[0], vp[1], vp[2], fl[0]], dtype=np.int64),
                         np.array([vp[3], vp[4], vp[5], vp[6], fl[1], fl[2]], dtype=np.int64))

    def copy(self) -> PredictiveState:
        other = PredictiveState()
        other.ranges = self.ranges.copy()
        other.quant, other.mask, other.low = self.quant, self.mask.copy(), self.low.copy()
        other.models = None if self.models is None else self.models.copy()
        other.fap_prev, other.ve_prev = self.fap_prev.copy(), self.ve_prev.copy()
        other.flags = self.flags.copy()
        return other


# -- decoding -------------------------------------------------------------------------------

# Why a P-frame run stopped (returned by _decode_p_run as the plain int numba needs).
STOP_LIMIT, STOP_INTRA, STOP_PLANE, STOP_END, STOP_DATA, STOP_PARAMSET = (
    int(s) for s in RunStop)
#: Most P frames one kernel call decodes (bounds the output arrays it allocates).
RUN_CHUNK = 4096


@kernel
def _bits(buf: np.ndarray, nbits: int, pos: int, n: int) -> int:
    v = 0
    for k in range(n):
        p = pos + k
        b = 0
        if p < nbits:
            b = (int(buf[p >> 3]) >> (7 - (p & 7))) & 1
        v = (v << 1) | b
    return v


@kernel
def _decode_p_data(buf, nbits, pos, cum, off, nsym, low, steps, p_min, ve_p_min, quant,
                   has_vis, has_exp, fap_prev, ve_prev, flags, sym):
    """Face data of one P frame from bit ``pos``; returns (end position, status).

    ``sym`` is scratch space for at least ``max(7, len(low))`` symbols.
    """
    for fap in range(2):
        if (has_vis if fap == 0 else has_exp):
            first = 0 if fap == 0 else 3
            count = 3 if fap == 0 else 4
            pos, status = decode_segment(buf, nbits, pos, cum, off, nsym,
                                         _VE_MODELS[first:first + count], True, sym)
            if status != OK:
                return pos, status
            for j in range(count):
                k = first + j
                d = sym[j] + ve_p_min[k]
                if (k == 2 or k == 4 or k == 6) and quant:
                    d *= quant
                ve_prev[k] += d
            for j in range(fap + 1):
                flags[fap + j] = _bits(buf, nbits, pos + j, 1)
            pos += fap + 1
    pos, status = decode_segment(buf, nbits, pos, cum, off, nsym, P_FAP + low, True, sym)
    if status != OK:
        return pos, status
    for j in range(low.shape[0]):
        i = low[j]
        q = sym[j] + p_min[i]
        step = steps[i]
        fap_prev[i] += q * step if step else q
    return pos, OK


@kernel
def _decode_p_run(buf, nbits, pos, limit, cum, off, nsym, low, steps, p_min, ve_p_min, quant,
                  has_vis, has_exp, fap_prev, ve_prev, flags, end_codes, plane_codes,
                  out_values, out_vis, out_exp, out_skip, out_start, out_end):
    """Decode consecutive P frames (header + data) from bit ``pos``.

    Stops before an intra frame, a plane start code or an end code, at the end of the
    data, after ``limit`` frames, or on an error. Returns (frames, position, stop reason,
    status); every output row ``< frames`` is filled.
    """
    sym = np.zeros(max(7, low.shape[0]), dtype=np.int64)
    n = 0
    while True:
        if n == limit:
            return n, pos, STOP_LIMIT, OK
        at = (pos | 7) + 1
        if at + 32 <= nbits:
            sc = _bits(buf, nbits, at, 32)
            for c in end_codes:
                if sc == c:
                    return n, pos, STOP_END, OK
            for c in plane_codes:
                if sc == c:
                    return n, pos, STOP_PLANE, OK
        if pos + 4 > nbits:
            return n, pos, STOP_DATA, OK
        if _bits(buf, nbits, pos, 1):
            return n, pos, STOP_INTRA, OK
        if _bits(buf, nbits, pos + 1, 2) != 1:
            return n, pos, STOP_PARAMSET, OK
        start = pos
        p = pos + 3
        skip = -1
        if _bits(buf, nbits, p, 1):
            p += 1
            skip = 0
            while True:
                if p + 4 > nbits:
                    return n, start, STOP_DATA, OK
                nib = _bits(buf, nbits, p, 4)
                p += 4
                skip += nib
                if nib < 15:
                    break
        else:
            p += 1
        p, status = _decode_p_data(buf, nbits, p, cum, off, nsym, low, steps, p_min, ve_p_min,
                                   quant, has_vis, has_exp, fap_prev, ve_prev, flags, sym)
        if status != OK:
            return n, p, STOP_DATA, status
        if p > nbits:
            return n, start, STOP_DATA, OK
        pos = p
        for j in range(low.shape[0]):
            out_values[n, low[j]] = fap_prev[low[j]]
        out_vis[n, 0] = ve_prev[0]
        out_vis[n, 1] = ve_prev[1]
        out_vis[n, 2] = ve_prev[2]
        out_vis[n, 3] = flags[0]
        out_exp[n, 0] = ve_prev[3]
        out_exp[n, 1] = ve_prev[4]
        out_exp[n, 2] = ve_prev[5]
        out_exp[n, 3] = ve_prev[6]
        out_exp[n, 4] = flags[1]
        out_exp[n, 5] = flags[2]
        out_skip[n] = skip
        out_start[n] = start
        out_end[n] = pos
        n += 1


_END = np.array(END_CODES, dtype=np.int64)
_PLANE = np.array(PLANE_START_CODES, dtype=np.int64)


def _status_error(status: int, bit_offset: int, frame: int) -> FbaStreamError:
    what = ("marker-bit stuffing error (a 0 after 22 coded zeros)" if status == ERR_STUFFING
            else "corrupt arithmetic-coded data (code value outside the interval)")
    return FbaStreamError(what, bit_offset=bit_offset, frame=frame)


class PredictiveDecoder:
    """The :class:`~mpeg4fa.fap.fba.syntax.FaceDecoder` of ``coding_type`` 0."""

    def __init__(self) -> None:
        self.state = PredictiveState()
        self.last_minmax: tuple[tuple[bool, ...], np.ndarray] | None = None
        self._run: dict[str, np.ndarray] | None = None  # output buffers of decode_run

    def _segment(self, r: BitReader, models: np.ndarray, adapt: bool, frame: int) -> np.ndarray:
        m = self.state.models
        out = np.zeros(models.shape[0], dtype=np.int64)
        start = r.pos
        decode = SWITCH.pick(decode_segment, models.shape[0])
        pos, status = decode(r.buf, r.nbits, r.pos, m.cum, m.off, m.nsym, models, adapt, out)
        if status != OK:
            raise _status_error(status, pos, frame)
        if pos > r.nbits:
            raise FbaTruncatedError("data ends inside an arithmetic-coded segment",
                                 bit_offset=start, frame=frame)
        r.pos = pos
        return out

    def decode_intra(self, r: BitReader, header: IntraHeader, frame: int) -> FaceFrame:
        s = self.state
        flags = tuple(r.read_flag() for _ in range(4))
        s.ranges.install_defaults_if_unset(header.quant)
        codes = read_minmax(r, flags, header.mask)
        s.ranges.apply_codes(codes, header.quant)
        s.ranges.set_ve_scaled(header.quant)
        s.start_intra(header.quant, header.mask)
        self.last_minmax = (flags, codes)
        rg, q = s.ranges, s.quant
        for fap, fields, nflags in ((0, _VIS_VE, 1), (1, _EXP_VE, 2)):
            if not s.mask[fap]:
                continue
            ids = np.array(fields, dtype=np.int64)
            sym = self._segment(r, I_VE + ids, False, frame) + rg.ve_i_min[ids]
            s.ve_prev[ids] = np.where(VE_QUANTISED[ids], dequantize(sym, q), sym)
            for k in range(nflags):
                s.flags[fap + k] = r.read(1)
        sym = self._segment(r, I_FAP + s.low, False, frame)
        s.fap_prev[s.low] = dequantize(sym + rg.i_min[s.low], s.steps[s.low])
        return s.frame()

    def decode_run(self, r: BitReader, limit: int, first_frame: int) -> dict:
        """Decode up to ``limit`` P frames (headers included) from ``r.pos`` in one kernel
        call; returns the per-frame arrays, why it stopped (a :class:`RunStop`) and the error that
        stopped it (None, or an FbaStreamError for the caller to raise after keeping the
        frames decoded before it). Plain Python decodes no more frames than the switch's
        threshold has room for (then it stops at the limit and numba takes the rest)."""
        s = self.state
        m = s.models
        cap = max(0, min(limit, RUN_CHUNK, (r.nbits - r.pos) // 4 + 1))
        per_frame = s.low.shape[0] + 7  # most symbols one P frame codes
        left = SWITCH.left()
        if left:
            cap = min(cap, -(-left // per_frame))
        run = SWITCH.pick(_decode_p_run)
        if self._run is None:
            self._run = {
                "values": np.zeros((RUN_CHUNK, NUM_FAPS), dtype=np.int64),
                "viseme": np.zeros((RUN_CHUNK, 4), dtype=np.int64),
                "expression": np.zeros((RUN_CHUNK, 6), dtype=np.int64),
                "skip": np.zeros(RUN_CHUNK, dtype=np.int64),
                "start": np.zeros(RUN_CHUNK, dtype=np.int64),
                "end": np.zeros(RUN_CHUNK, dtype=np.int64),
            }
        out = self._run
        n, pos, stop, status = run(
            r.buf, r.nbits, r.pos, cap, m.cum, m.off, m.nsym, s.low, s.steps, s.ranges.p_min,
            s.ranges.ve_p_min, s.quant, bool(s.mask[0]), bool(s.mask[1]), s.fap_prev,
            s.ve_prev, s.flags, _END, _PLANE, out["values"], out["viseme"], out["expression"],
            out["skip"], out["start"], out["end"])
        if run is _decode_p_run:
            SWITCH.charge(n * per_frame)
        res = {key: value[:n].copy() for key, value in out.items()}
        res["values"][:, ~s.mask] = 0
        res["stop"] = RunStop(stop)
        res["error"] = None if status == OK else _status_error(status, pos, first_frame + n)
        r.pos = int(res["end"][-1]) if n and status != OK else pos
        return res

    def decode_predictive(self, r: BitReader, frame: int) -> FaceFrame:
        s = self.state
        m = s.models
        sym = np.zeros(max(7, s.low.shape[0]), dtype=np.int64)
        decode = SWITCH.pick(_decode_p_data, s.low.shape[0] + 7)
        pos, status = decode(r.buf, r.nbits, r.pos, m.cum, m.off, m.nsym, s.low, s.steps,
                             s.ranges.p_min, s.ranges.ve_p_min, s.quant, bool(s.mask[0]),
                             bool(s.mask[1]), s.fap_prev, s.ve_prev, s.flags, sym)
        if status != OK:
            raise _status_error(int(status), int(pos), frame)
        if pos > r.nbits:
            raise FbaTruncatedError("data ends inside a P frame", bit_offset=r.pos,
                                    frame=frame)
        r.pos = int(pos)
        return s.frame()


# -- encoding -------------------------------------------------------------------------------

def _ve_target(target: FaceFrame) -> np.ndarray:
    """The seven coded fields of ``target`` in ve order."""
    return np.concatenate([np.asarray(target.viseme[:3], dtype=np.int64),
                           np.asarray(target.expression[list(_EXP_COLUMNS)], dtype=np.int64)])


def _ve_hi(target: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Upper bound of a ve reconstruction: the field's valid maximum, or the target itself
    when it is larger (a decoded blend of 64 re-encodes as 64, not 56)."""
    return np.maximum(_VE_MAX[ids], target)


class PredictiveEncoder:
    """The :class:`~mpeg4fa.fap.fba.syntax.FaceEncoder` of ``coding_type`` 0.

    The caller sets ``state.ranges`` before each intra frame (the encoder drivers decide
    them: the EPF driver by the reference encoder's rules, ours by what the data needs);
    a symbol outside them raises :class:`~mpeg4fa.errors.FapRangeError`.
    """

    def __init__(self) -> None:
        self.state = PredictiveState()
        #: (frame, segment) -> (symbol index, level change): deliberate one-step changes a
        #: driver asks for to dodge the look-ahead hazard (docs/formats/fba.md).
        self.tweaks: dict[tuple[int, int], tuple[int, int]] = {}
        #: (frame, segment, first bit, end bit) of every segment written; segment 0 = FAP 1,
        #: 1 = FAP 2, 2 = low-level FAPs.
        self.segments: list[tuple[int, int, int, int]] = []
        #: Keep reconstructions valid (blend/intensity 0..63, or up to the target where a
        #: decoded file gives more, e.g. 64; |low-level| within the codable range) by
        #: rounding the other way at the edges. The reference encoder does not (a blend of
        #: 63 at fap_quant 8 reconstructs as 64); the EPF path leaves this off, our encoder
        #: turns it on.
        self.limit_reconstruction = False

    def _limit(self, level: np.ndarray, prev: np.ndarray, step: np.ndarray, lo: np.ndarray,
               hi: np.ndarray) -> np.ndarray:
        """``level`` moved toward zero where ``prev + level·step`` would leave [lo, hi]."""
        if not self.limit_reconstruction:
            return level
        step = np.where(step == 0, 1, step)
        recon = prev + level * step
        over = np.maximum(recon - hi, 0)
        under = np.maximum(lo - recon, 0)
        return level - (-(-over // step)) + (-(-under // step))

    def _tweak(self, frame: int, seg: int, level: np.ndarray) -> np.ndarray:
        change = self.tweaks.get((frame, seg))
        if change is None:
            return level
        level = level.copy()
        level[change[0]] += change[1]
        return level

    def _segment(self, w: BitWriter, models: np.ndarray, symbols: np.ndarray, adapt: bool,
                 frame: int, what: list[tuple[int, str | None]], intra: bool,
                 seg: int) -> None:
        m = self.state.models
        start = w.pos
        bits = w.reserve(segment_capacity(symbols.shape[0]))
        encode = SWITCH.pick(encode_segment, symbols.shape[0])
        pos = encode(bits, w.pos, m.cum, m.off, m.nsym, models, symbols.astype(np.int64),
                             adapt)
        if pos < 0:
            k = -1 - pos
            fap, name = what[k]
            n = int(m.nsym[models[k]])
            kind = "intra" if intra else "inter (frame-to-frame change)"
            raise FapRangeError(
                f"quantised {kind} value {int(symbols[k]) - self._offset(models[k])} outside "
                f"the coded range {-self._offset(models[k])}..{n - 1 - self._offset(models[k])}",
                frame=frame, fap=fap, field=name)
        w.pos = pos
        self.segments.append((frame, seg, start, pos))

    def _offset(self, model: int) -> int:
        """-min of the range a model codes (symbol = value - min)."""
        r = self.state.ranges
        if model >= P_FAP:
            return -int(r.p_min[model - P_FAP])
        if model >= P_VE:
            return -int(r.ve_p_min[model - P_VE])
        if model >= I_FAP:
            return -int(r.i_min[model - I_FAP])
        return -int(r.ve_i_min[model])

    def _low_what(self) -> list[tuple[int, str | None]]:
        return [(int(i) + 1, None) for i in self.state.low]

    @staticmethod
    def _ve_what(fields: tuple[int, ...]) -> list[tuple[int, str | None]]:
        return [(1 if k < 3 else 2, VE_FIELDS[k]) for k in fields]

    def encode_intra(self, w: BitWriter, header: IntraHeader, target: FaceFrame, frame: int,
                     *, flags: tuple[bool, bool, bool, bool], codes: np.ndarray) -> FaceFrame:
        """Write the rest of an intra frame: min/max flags and tables, the segments."""
        s = self.state
        for f in flags:
            w.write_flag(f)
        write_minmax(w, flags, codes, header.mask)
        s.start_intra(header.quant, header.mask)
        rg, q = s.ranges, s.quant
        ve = _ve_target(target)
        for fap, fields, raw in ((0, _VIS_VE, (target.viseme[3],)),
                                 (1, _EXP_VE, (target.expression[4], target.expression[5]))):
            if not s.mask[fap]:
                continue
            ids = np.array(fields, dtype=np.int64)
            level = np.where(VE_QUANTISED[ids], quantize(ve[ids], q), ve[ids])
            level = self._tweak(frame, fap, level)
            level = self._limit(level, 0, np.where(VE_QUANTISED[ids], q, 1), 0,
                                _ve_hi(ve[ids], ids))
            self._segment(w, I_VE + ids, level - rg.ve_i_min[ids], True, frame,
                          self._ve_what(fields), True, fap)
            s.ve_prev[ids] = np.where(VE_QUANTISED[ids], dequantize(level, q), level)
            for k, bit in enumerate(raw):
                s.flags[fap + k] = int(bit)
                w.write(1, int(bit))
        x = np.asarray(target.values, dtype=np.int64)[s.low]
        level = self._tweak(frame, 2, quantize(x, s.steps[s.low]))
        level = self._limit(level, 0, s.steps[s.low], -CODABLE_MAX[s.low], CODABLE_MAX[s.low])
        self._segment(w, I_FAP + s.low, level - rg.i_min[s.low], True, frame, self._low_what(),
                      True, 2)
        s.fap_prev[s.low] = dequantize(level, s.steps[s.low])
        return s.frame()

    def encode_predictive(self, w: BitWriter, target: FaceFrame, frame: int) -> FaceFrame:
        s = self.state
        rg, q = s.ranges, s.quant
        ve = _ve_target(target)
        for fap, fields, raw in ((0, _VIS_VE, (target.viseme[3],)),
                                 (1, _EXP_VE, (target.expression[4], target.expression[5]))):
            if not s.mask[fap]:
                continue
            ids = np.array(fields, dtype=np.int64)
            diff = ve[ids] - s.ve_prev[ids]
            level = self._tweak(frame, fap, np.where(VE_QUANTISED[ids], quantize(diff, q), diff))
            level = self._limit(level, s.ve_prev[ids], np.where(VE_QUANTISED[ids], q, 1), 0,
                                _ve_hi(ve[ids], ids))
            self._segment(w, P_VE + ids, level - rg.ve_p_min[ids], True, frame,
                          self._ve_what(fields), False, fap)
            s.ve_prev[ids] += np.where(VE_QUANTISED[ids], dequantize(level, q), level)
            for k, bit in enumerate(raw):
                s.flags[fap + k] = int(bit)
                w.write(1, int(bit))
        steps = s.steps[s.low]
        level = quantize(np.asarray(target.values, dtype=np.int64)[s.low] - s.fap_prev[s.low],
                         steps)
        level = self._tweak(frame, 2, level)
        level = self._limit(level, s.fap_prev[s.low], steps, -CODABLE_MAX[s.low],
                            CODABLE_MAX[s.low])
        self._segment(w, P_FAP + s.low, level - rg.p_min[s.low], True, frame, self._low_what(),
                      False, 2)
        s.fap_prev[s.low] += dequantize(level, steps)
        return s.frame()


register_face_coder(FaceCoder(PREDICTIVE_CODING, "predictive", PredictiveDecoder,
                              PredictiveEncoder))
