"""C3D motion-capture files: reading (every processor type and storage), writing, probing.

Reading goes through the ``c3d`` package (py-c3d) whenever it accepts the file. py-c3d and
ezc3d both reject some real files, e.g. c3d.org's ``Facial-Sing.c3d`` (its ``POINT:LABELS``
parameter has a next-parameter pointer one byte short: the description-length byte is
missing). For files py-c3d refuses, :func:`read_c3d` falls back to :class:`_NativeReader`, a
bounds-checked reader of our own that accepts exactly that defect and rejects everything
else with a :class:`C3DError` naming the byte offset (see ``docs/capture.md``).

Units: point coordinates as stored, in ``C3DData.units`` (usually mm). Samples whose
residual word is negative (invalid or occluded, C3D convention) are NaN, never zeros.
"""

from __future__ import annotations

import io
import math
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mpeg4fa.errors import C3DError, ParameterError, UnknownNameError
from mpeg4fa.probe import C3D_BLOCK, C3D_KEY, C3D_PROCESSORS, Prober

__all__ = ["PROBER", "PROCESSORS", "C3DData", "read_c3d", "read_c3d_bytes", "write_c3d"]

#: C3D processor-type byte (byte 4 of the parameter section) → name.
PROCESSORS = C3D_PROCESSORS
_BLOCK = C3D_BLOCK


@dataclass
class C3DData:
    """One C3D recording: ``n`` frames of ``m`` markers.

    ``points`` is ``(n, m, 3)`` float64 in ``units``, NaN where the sample is invalid;
    ``residuals`` ``(n, m)`` (NaN where invalid); ``cameras`` ``(n, m)`` the camera bit mask;
    ``analog`` ``(n, channels, samples_per_frame)`` in the file's analog units (after
    ANALOG:OFFSET/SCALE/GEN_SCALE). ``first_frame`` is the 1-based number of frame 0.
    """

    points: np.ndarray
    labels: list[str]
    rate: float
    units: str = "mm"
    residuals: np.ndarray | None = None
    cameras: np.ndarray | None = None
    first_frame: int = 1
    analog: np.ndarray | None = None
    analog_rate: float = 0.0
    analog_labels: list[str] = field(default_factory=list)
    processor: str = "intel"
    storage: str = "float"
    scale: float = -1.0
    reader: str = "mpeg4fa"

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        if self.points.ndim != 3 or self.points.shape[2] != 3:
            raise C3DError(f"points must be (frames, markers, 3), got {self.points.shape}")
        n, m = self.points.shape[:2]
        if len(self.labels) != m:
            raise C3DError(f"{len(self.labels)} labels for {m} markers")
        valid = np.isfinite(self.points).all(axis=2)
        if self.residuals is None:
            self.residuals = np.where(valid, 0.0, np.nan)
        if self.cameras is None:
            self.cameras = np.zeros((n, m), dtype=np.uint8)
        if self.analog is None:
            self.analog = np.zeros((n, 0, 0))

    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    @property
    def n_markers(self) -> int:
        return self.points.shape[1]

    @property
    def valid(self) -> np.ndarray:
        """``(n, m)`` True where the sample is valid."""
        return np.isfinite(self.points).all(axis=2)

    def index(self, label: str) -> int:
        """Column of marker ``label`` (exact match, then case-insensitive)."""
        if label in self.labels:
            return self.labels.index(label)
        lowered = [lab.lower() for lab in self.labels]
        if label.lower() in lowered:
            return lowered.index(label.lower())
        raise UnknownNameError(f"no marker {label!r} (markers: {', '.join(self.labels)})")

    def marker(self, label: str) -> np.ndarray:
        """``(n, 3)`` trajectory of one marker."""
        return self.points[:, self.index(label)]

    def gaps(self) -> dict[str, dict]:
        """Per marker: invalid frame count and the runs of invalid frames ``[start, stop)``."""
        out = {}
        for j, label in enumerate(self.labels):
            bad = ~self.valid[:, j]
            edges = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
            starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            out[label] = {"invalid_frames": int(bad.sum()),
                          "gaps": [[int(a), int(b)] for a, b in zip(starts, stops, strict=True)]}
        return out


# -- reading -------------------------------------------------------------------------------
def read_c3d(path: str | Path) -> C3DData:
    """Read a C3D file (py-c3d, or our reader for files py-c3d rejects)."""
    return read_c3d_bytes(Path(path).read_bytes(), str(path))


def read_c3d_bytes(raw: bytes, path: str = "<c3d>") -> C3DData:
    """Read C3D data held in memory (``path`` names it in errors)."""
    _check_header(raw, path)
    try:
        return _read_with_py_c3d(raw)
    except Exception:  # noqa: BLE001 - py-c3d raises anything (struct.error, UnboundLocalError)
        return _NativeReader(raw, path).read()


def _check_header(raw: bytes, path: str) -> None:
    """The checks every C3D file must pass whichever reader decodes it."""
    if len(raw) < 2 * _BLOCK:
        raise C3DError(f"file of {len(raw)} bytes is shorter than a C3D header and parameter "
                       "block (1024 bytes)", path=path, offset=0)
    if raw[1] != C3D_KEY:
        raise C3DError(f"byte 1 is 0x{raw[1]:02x}, not the C3D key 0x{C3D_KEY:02x}", path=path,
                       offset=1)
    start = (raw[0] - 1) * _BLOCK
    if raw[0] < 2 or start + 4 > len(raw):
        raise C3DError(f"parameter section block {raw[0]} lies outside the file",
                       path=path, offset=0)
    proc = raw[start + 3]
    if proc not in PROCESSORS:
        raise C3DError(f"processor type {proc} is not 84 (Intel), 85 (DEC) or 86 (MIPS)",
                       path=path, offset=start + 3)


def _read_with_py_c3d(raw: bytes) -> C3DData:
    import c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(io.BytesIO(raw))
        frames = list(reader.read_frames(copy=True))
    m = int(reader.point_used)
    n = len(frames)
    if n != int(reader.last_frame) - int(reader.first_frame) + 1:
        # py-c3d stops quietly at the end of a truncated file; our reader reports it
        raise C3DError("py-c3d read fewer frames than announced")
    pts = np.empty((n, m, 5))
    channels, per_frame = int(reader.analog_used), int(reader.analog_per_frame)
    analog = np.zeros((n, channels, per_frame))
    for k, (_, p, a) in enumerate(frames):
        pts[k] = p
        if channels:
            analog[k] = a
    invalid = pts[:, :, 3] < 0
    xyz = pts[:, :, :3].copy()
    xyz[invalid] = np.nan
    units = reader.get("POINT:UNITS")
    alabels = [s.strip() for s in reader.analog_labels[:channels]] if channels else []
    return C3DData(
        xyz, [s.strip() for s in reader.point_labels[:m]], float(reader.point_rate),
        units.string_value.strip() if units is not None else "",
        np.where(invalid, np.nan, pts[:, :, 3]),
        np.where(invalid, 0, pts[:, :, 4]).astype(np.uint8),
        int(reader.first_frame), analog, float(reader.analog_rate), alabels,
        reader.proc_type.lower(), "float" if reader.point_scale < 0 else "int",
        float(reader.point_scale), "c3d")


@dataclass
class _Param:
    type: int          # -1 char, 1 byte, 2 int16, 4 float
    dims: tuple[int, ...]
    data: bytes
    offset: int        # byte offset of the data in the file (for messages)


class _NativeReader:
    """Bounds-checked C3D reader for files py-c3d rejects (C3D format as documented by c3d.org:
    512-byte blocks, header block, parameter section of groups and parameters, point data
    interleaved with analog data per frame)."""

    def __init__(self, raw: bytes, path: str) -> None:
        self.raw, self.path = raw, path
        self.param_start = (raw[0] - 1) * _BLOCK
        self.proc = PROCESSORS[raw[self.param_start + 3]]
        self.int16 = np.dtype(">i2" if self.proc == "mips" else "<i2")
        self.uint16 = np.dtype(">u2" if self.proc == "mips" else "<u2")

    def fail(self, message: str, offset: int) -> C3DError:
        return C3DError(message, path=self.path, offset=offset)

    # numbers in the file's processor format
    def floats(self, buf: bytes) -> np.ndarray:
        if self.proc == "mips":
            return np.frombuffer(buf, ">f4").astype(np.float64)
        if self.proc == "intel":
            return np.frombuffer(buf, "<f4").astype(np.float64)
        # DEC (VAX F-float): the two 16-bit words are swapped relative to IEEE and the
        # exponent bias is 2 higher, hence the division by 4.
        words = np.frombuffer(buf, "<u2").reshape(-1, 2)
        bits = (words[:, 0].astype(np.uint32) << 16) | words[:, 1]
        return bits.view("<f4").astype(np.float64) / 4.0

    def read(self) -> C3DData:
        params = self.parameters()
        raw = self.raw

        def scalar(key: str, default: float | None = None) -> float:
            p = params.get(key)
            if p is None or not p.data:
                if default is None:
                    raise self.fail(f"required parameter {key} missing", self.param_start)
                return default
            return float(self.values(p)[0])

        m = int(scalar("POINT:USED"))
        header_m = int(np.frombuffer(raw[2:4], self.uint16)[0])
        if m != header_m:
            raise self.fail(f"header says {header_m} points, POINT:USED says {m}", 2)
        analog_words = int(np.frombuffer(raw[4:6], self.uint16)[0])
        first, last = (int(v) for v in np.frombuffer(raw[6:10], self.uint16))
        scale = float(self.floats(raw[12:16])[0])
        scale = scalar("POINT:SCALE", scale)
        rate = scalar("POINT:RATE", float(self.floats(raw[20:24])[0]))
        data_block = int(scalar("POINT:DATA_START", float(np.frombuffer(raw[16:18],
                                                                        self.uint16)[0])))
        n = last - first + 1
        # the header's 16-bit frame numbers cannot count past 65535: longer files give the
        # range in TRIAL:ACTUAL_START/END_FIELD (two 16-bit words each) or POINT:LONG_FRAMES
        start_f, end_f = params.get("TRIAL:ACTUAL_START_FIELD"), params.get(
            "TRIAL:ACTUAL_END_FIELD")
        if start_f is not None and end_f is not None and start_f.type == end_f.type == 2 \
                and len(start_f.data) == len(end_f.data) == 4:
            lo_s, hi_s = np.frombuffer(start_f.data, self.uint16)
            lo_e, hi_e = np.frombuffer(end_f.data, self.uint16)
            first = int(lo_s) + 65536 * int(hi_s)
            n = int(lo_e) + 65536 * int(hi_e) - first + 1
        elif "POINT:LONG_FRAMES" in params and params["POINT:LONG_FRAMES"].data:
            n = int(self.values(params["POINT:LONG_FRAMES"])[0])
        if n < 0 or not rate > 0:
            raise self.fail(f"frame range {first}..{last} at {rate} Hz is invalid", 6)
        is_float = scale < 0
        word = 4 if is_float else 2
        per_frame = (4 * m + analog_words) * word
        start = (data_block - 1) * _BLOCK
        if data_block < 2 or start > len(raw):
            raise self.fail(f"data start block {data_block} outside the file", 16)
        if start + n * per_frame > len(raw):
            have = (len(raw) - start) // per_frame if per_frame else 0
            raise self.fail(f"{n} frames of {per_frame} bytes announced, only {have} present",
                            start + have * per_frame)
        body = raw[start:start + n * per_frame]
        if is_float:
            values = self.floats(body)
        else:
            values = np.frombuffer(body, self.int16).astype(np.float64)
        values = values.reshape(n, 4 * m + analog_words)
        pts = values[:, :4 * m].reshape(n, m, 4)
        resid_word = pts[:, :, 3].astype(np.int32)
        if is_float:
            # a float residual carries the same 16-bit word as the integer format
            resid_word = np.where(resid_word < 0, -1, resid_word & 0xFFFF)
        else:
            resid_word = np.where(resid_word < 0, -1, resid_word)
        invalid = resid_word < 0
        xyz = pts[:, :, :3] * (1.0 if is_float else abs(scale))
        xyz[invalid] = np.nan
        residuals = np.where(invalid, np.nan, (resid_word & 0xFF) * abs(scale))
        cameras = np.where(invalid, 0, (resid_word >> 8) & 0xFF).astype(np.uint8)

        labels = self.strings(params.get("POINT:LABELS"), m, "POINT:LABELS")
        units_p = params.get("POINT:UNITS")
        units = units_p.data.decode("latin-1").strip() if units_p is not None else ""
        channels = int(scalar("ANALOG:USED", 0.0))
        analog_rate = scalar("ANALOG:RATE", 0.0)
        analog = np.zeros((n, 0, 0))
        alabels: list[str] = []
        if channels and analog_words:
            if analog_words % channels:
                raise self.fail(f"{analog_words} analog words per frame is not a multiple of "
                                f"{channels} channels", 4)
            per = analog_words // channels
            raw_a = values[:, 4 * m:].reshape(n, per, channels).transpose(0, 2, 1)
            fmt = params.get("ANALOG:FORMAT")
            if not is_float and fmt is not None and \
                    fmt.data.decode("latin-1").strip().upper() == "UNSIGNED":
                raw_a = np.mod(raw_a, 65536.0)      # stored as unsigned 16-bit words
            gen = scalar("ANALOG:GEN_SCALE", 1.0)
            sc = self.array(params.get("ANALOG:SCALE"), channels, 1.0)
            off = self.array(params.get("ANALOG:OFFSET"), channels, 0.0)
            analog = (raw_a - off[None, :, None]) * sc[None, :, None] * gen
            alabels = self.strings(params.get("ANALOG:LABELS"), channels, "ANALOG:LABELS")
        return C3DData(xyz, labels, rate, units, residuals, cameras, first, analog,
                       analog_rate, alabels, self.proc, "float" if is_float else "int",
                       scale, "mpeg4fa")

    def values(self, p: _Param) -> np.ndarray:
        if p.type == 4:
            return self.floats(p.data)
        if p.type == 2:
            return np.frombuffer(p.data, self.int16).astype(np.float64)
        if p.type == 1:
            return np.frombuffer(p.data, np.int8).astype(np.float64)
        raise self.fail("numeric parameter expected", p.offset)

    def array(self, p: _Param | None, count: int, default: float) -> np.ndarray:
        out = np.full(count, default)
        if p is not None and p.type != -1:
            v = self.values(p)[:count]
            out[:len(v)] = v
        return out

    def strings(self, p: _Param | None, count: int, key: str) -> list[str]:
        if p is None or p.type != -1 or len(p.dims) != 2:
            return [f"M{i + 1:03d}" if key.startswith("POINT") else f"A{i + 1:03d}"
                    for i in range(count)]
        width, number = p.dims
        if number < count:
            raise self.fail(f"{key} has {number} entries for {count} channels", p.offset)
        return [p.data[i * width:(i + 1) * width].decode("latin-1").strip()
                for i in range(count)]

    def parameters(self) -> dict[str, _Param]:
        """Parse the parameter section into ``{"GROUP:NAME": _Param}`` (bounds-checked)."""
        raw, base = self.raw, self.param_start
        n_blocks = raw[base + 2]
        end = min(len(raw), base + max(n_blocks, 1) * _BLOCK)
        groups: dict[int, str] = {}
        pending: list[tuple[int, str, _Param]] = []
        pos = base + 4
        while pos + 2 <= end:
            name_len, gid = struct.unpack_from("bb", raw, pos)
            if name_len == 0:
                break
            n_len = abs(name_len)
            if pos + 4 + n_len > end:
                raise self.fail("parameter record runs past the parameter section", pos)
            name = raw[pos + 2:pos + 2 + n_len].decode("latin-1").upper()
            next_off = int(np.frombuffer(raw[pos + 2 + n_len:pos + 4 + n_len], self.int16)[0])
            body = pos + 4 + n_len
            pointed = body - 2 + next_off
            if gid < 0:
                groups[-gid] = name
                content_end = body + 1 + (raw[body] if body < end else 0)
            else:
                if body + 2 > end:
                    raise self.fail(f"parameter {name} is truncated", body)
                ptype, nd = struct.unpack_from("bB", raw, body)
                if ptype not in (-1, 1, 2, 4):
                    raise self.fail(f"parameter {name}: unknown type {ptype}", body)
                dims = tuple(raw[body + 2:body + 2 + nd])
                size = abs(ptype) * (math.prod(dims) if nd else 1)
                data_at = body + 2 + nd
                if data_at + size > end:
                    raise self.fail(f"parameter {name}: {size} data bytes run past the "
                                    "parameter section", data_at)
                pending.append((gid, name, _Param(ptype, dims, raw[data_at:data_at + size],
                                                  data_at)))
                content_end = data_at + size
                # Facial-Sing.c3d: the pointer lands right after the data, the
                # description-length byte is missing; accept that and nothing shorter.
                if next_off and pointed == content_end:
                    content_end = pointed
                elif content_end < end:
                    content_end += 1 + raw[content_end]
            if content_end > end:
                raise self.fail(f"parameter {name}: description runs past the parameter "
                                "section", pos)
            # Some writers (c3d.org's SGI samples) store the pointer in the wrong byte order:
            # trust it only when it lands between the record's end and the section's end.
            stop = pointed if next_off and content_end <= pointed <= end else content_end
            if next_off == 0:
                break
            pos = stop
        return {f"{groups.get(g, str(g))}:{name}": p for g, name, p in pending}


# -- writing -------------------------------------------------------------------------------
def write_c3d(data: C3DData, path: str | Path) -> None:
    """Write ``data`` as an Intel float C3D (invalid samples written with residual -1)."""
    import c3d

    n, m = data.points.shape[:2]
    if n == 0:
        raise ParameterError("cannot write a C3D file without frames")
    writer = c3d.Writer(point_rate=float(data.rate), analog_rate=0.0, point_scale=-1.0,
                        point_units=(data.units or "mm").ljust(4)[:4])
    writer.set_point_labels([lab[:32] for lab in data.labels])
    writer.set_start_frame(max(1, int(data.first_frame)))
    valid = data.valid
    block = np.zeros((n, m, 5), dtype=np.float32)
    block[:, :, :3] = np.where(valid[:, :, None], data.points, 0.0)
    resid = np.nan_to_num(np.asarray(data.residuals, dtype=np.float64), nan=0.0)
    block[:, :, 3] = np.where(valid, np.clip(resid, 0.0, None), -1.0)
    block[:, :, 4] = np.where(valid, data.cameras, 0)
    empty = np.zeros((0, 0), dtype=np.float32)
    writer.add_frames([(block[k], empty) for k in range(n)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # py-c3d warns that there is no analog data
        with open(path, "wb") as fh:
            writer.write(fh)


# -- inspect -------------------------------------------------------------------------------
def _probe(path: str, show_frames: bool) -> dict:
    data = read_c3d(path)
    gaps = data.gaps()
    out = {
        "format": "c3d",
        "reader": data.reader,
        "processor": data.processor,
        "storage": data.storage,
        "scale": data.scale,
        "rate": data.rate,
        "frames": data.n_frames,
        "first_frame": data.first_frame,
        "duration": data.n_frames / data.rate,
        "units": data.units,
        "markers": data.n_markers,
        "labels": data.labels,
        "valid_fraction": float(data.valid.mean()) if data.valid.size else 0.0,
        "gaps": {k: v["invalid_frames"] for k, v in gaps.items()},
        "analog": {"channels": int(data.analog.shape[1]), "rate": data.analog_rate,
                   "labels": data.analog_labels},
    }
    if show_frames:
        out["frames_detail"] = [
            {"frame": data.first_frame + k,
             "points": {lab: (None if not np.isfinite(data.points[k, j]).all()
                              else [float(v) for v in data.points[k, j]])
                        for j, lab in enumerate(data.labels)}}
            for k in range(data.n_frames)]
        out["gap_runs"] = {k: v["gaps"] for k, v in gaps.items()}
    return out


PROBER = Prober("c3d", _probe, read_c3d)
