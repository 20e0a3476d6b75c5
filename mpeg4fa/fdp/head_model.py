"""The 2½-D head model record: a textured face mask with labelled feature points, and the
image plane that carries the photo behind it (paper Section 2).

One :class:`HeadModel` is what the renderer animates and what a VRT container header carries.
Files: :func:`save_head`/:func:`load_head` (a trimesh mesh file — PLY, OBJ or GLB — plus a JSON
side file for the labels, and PNG files for texture and alpha). Bytes: :meth:`HeadModel.to_bytes`
/ :meth:`HeadModel.from_bytes`, the compact serialisation of ``docs/formats/head-model.md``
(geometry and labels only; the texture travels as JPEG and the alpha table separately).

Units: millimetres; axes +x towards the face's own left, +y up, +z out of the face.
"""

from __future__ import annotations

import errno
import functools
import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from mpeg4fa._bytes import ByteReader, leb128_array, read_json
from mpeg4fa.errors import HeadModelError
from mpeg4fa.fdp.points import LABELS, FeaturePoints
from mpeg4fa.probe import matches, signature

__all__ = ["DATA_DIR", "FACE", "FLAG_GENERIC_TOPOLOGY", "HINDBRAIN", "LOWER_LIP", "MAGIC",
           "MAX_IMAGE_PIXELS", "MAX_RIGID", "MAX_RIGID_POINTS", "MAX_TRIANGLES", "MAX_VERTICES",
           "NECK", "REGIONS", "UPPER_LIP", "UV_SCALE", "VERSIONS", "VERSION_RIGID", "VERTEX_STEP",
           "HeadModel", "generic_topology", "load_head", "save_head"]

#: Region names; ``HeadModel.regions`` holds indices into this tuple.
REGIONS: tuple[str, ...] = ("hindbrain", "upper_lip", "lower_lip", "face", "neck")
HINDBRAIN, UPPER_LIP, LOWER_LIP, FACE, NECK = range(len(REGIONS))

#: Vertex coordinates are stored on a grid of 1/64 mm (docs/formats/head-model.md).
VERTEX_STEP = 1.0 / 64.0
#: Texture coordinates are stored as 16-bit fractions of 65535.
UV_SCALE = 65535.0
MAGIC = signature("head")
#: Blob versions: 1; 2 adds uv mode 2 (uv = front projection + stored residuals) and the
#: flag below; 3 is version 2 plus the rigid accessories section. The writer writes the
#: lowest version that has what the head needs.
VERSIONS = (1, 2, 3)
VERSION_RIGID = 3
#: Blob flag (versions 2 and 3): the topology section (triangles, regions, static flags,
#: labels) is the packaged generic head's and is not stored; a CRC-32 of it stands in its place.
FLAG_GENERIC_TOPOLOGY = 0x01
#: Upper bounds a blob may claim (a 16-bit index space).
MAX_VERTICES = 65535
MAX_TRIANGLES = 131072
#: At most this many rigid accessories, each a polygon of at most MAX_RIGID_POINTS points.
MAX_RIGID = 16
MAX_RIGID_POINTS = 1024


#: Largest texture or alpha table we decode, in pixels (our choice: 4096 × 4096, 48 MiB as
#: RGB). A few hundred bytes of JPEG may declare any size; without a bound a damaged
#: container would make us allocate what its header claims.
MAX_IMAGE_PIXELS = 4096 * 4096


def _decode_image(data: bytes, mode: str, what: str) -> np.ndarray:
    """``data`` (any format Pillow reads) as a uint8 array in ``mode``."""
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.width * im.height > MAX_IMAGE_PIXELS:
                raise HeadModelError(f"{what} declares {im.width}×{im.height} pixels, more "
                                     f"than {MAX_IMAGE_PIXELS}", path=f"<{what}>")
            return np.asarray(im.convert(mode))
    except HeadModelError:
        raise
    except Exception as exc:  # Pillow raises many types (OSError, SyntaxError, ...)
        raise HeadModelError(f"{what} is not a decodable image: {exc}",
                             path=f"<{what}>") from None


def _invalid(message: str) -> HeadModelError:
    """A head whose arrays do not fit together (not tied to a file: callers that read one
    relabel it with :meth:`HeadModelError.located`)."""
    return HeadModelError(message, path="<head model>")


@dataclass
class HeadModel:
    """A face mask (vertices in mm) with labels, texture, alpha table and image plane.

    * ``vertices`` (V,3) float32 mm, ``triangles`` (T,3) int32 (counter-clockwise seen from +z);
    * ``uv`` (V,2) float32 in [0,1], v = 0 at the top row of ``texture``;
    * ``regions`` (V,) uint8 indices into :data:`REGIONS`; ``static`` (V,) bool: vertices that
      never move (hindbrain rim, bottom of the neck);
    * ``feature_points`` ``{"g.i": vertex index}``; ``neck_joint`` (3,) mm, the centre of the
      head rotations (feature point 7.1, FAPs 48–50);
    * ``texture`` (H,W,3) uint8 photo, ``alpha`` (H,W) uint8 (255 = person, 0 = background,
      a linear ramp across the contour), both in texture space, or None for a generic head;
    * the image plane: photo pixel ``(px, py)`` lies at ``x = (px − image_origin[0])·pixel_mm``,
      ``y = (image_origin[1] − py)·pixel_mm``, ``z = plane_z`` (pixel centres at +0.5);
    * ``rigid`` ``{name: (P,2) float32}``: accessories of the photo that move with the head
      only (glasses), each a polygon of model x, y (mm, on the image plane).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    regions: np.ndarray
    feature_points: dict[str, int]
    static: np.ndarray
    neck_joint: np.ndarray
    texture: np.ndarray | None = None
    alpha: np.ndarray | None = None
    pixel_mm: float = 1.0
    image_origin: np.ndarray = field(default_factory=lambda: np.zeros(2, np.float32))
    plane_z: float = 0.0
    name: str = ""
    rigid: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32).reshape(-1, 3)
            self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32).reshape(-1, 3)
            n = len(self.vertices)
            self.uv = np.ascontiguousarray(self.uv, dtype=np.float32).reshape(n, 2)
            self.regions = np.ascontiguousarray(self.regions, dtype=np.uint8).reshape(n)
            self.static = np.ascontiguousarray(self.static, dtype=bool).reshape(n)
            self.neck_joint = np.asarray(self.neck_joint, dtype=np.float32).reshape(3)
            self.image_origin = np.asarray(self.image_origin, dtype=np.float32).reshape(2)
        except (TypeError, ValueError, OverflowError) as exc:
            raise _invalid(f"arrays of the wrong shape or type: {exc}") from None
        self.pixel_mm = float(np.float32(self.pixel_mm))
        self.plane_z = float(np.float32(self.plane_z))
        self.feature_points = {str(k): int(v) for k, v in self.feature_points.items()}
        try:
            self.rigid = {str(k): np.ascontiguousarray(p, dtype=np.float32).reshape(-1, 2)
                          for k, p in self.rigid.items()}
        except (TypeError, ValueError, OverflowError) as exc:
            raise _invalid(f"rigid accessories must be (P, 2) polygons: {exc}") from None
        if len(self.rigid) > MAX_RIGID or any(
                not 3 <= len(p) <= MAX_RIGID_POINTS or not np.isfinite(p).all()
                or len(k.encode("utf-8")) > 255 for k, p in self.rigid.items()):
            raise _invalid(f"at most {MAX_RIGID} rigid accessories, each named in at most 255 "
                           f"bytes with 3..{MAX_RIGID_POINTS} finite points")
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= n):
            raise _invalid(f"triangle indices must lie in 0..{n - 1}")
        if self.regions.size and self.regions.max() >= len(REGIONS):
            raise _invalid(f"region indices must lie in 0..{len(REGIONS) - 1}")
        for label, v in self.feature_points.items():
            if label not in LABELS or not 0 <= v < n:
                raise _invalid(f"feature point {label!r} → vertex {v} is not valid")
        if self.texture is not None:
            self.texture = np.ascontiguousarray(self.texture, dtype=np.uint8)
            if self.texture.ndim != 3 or self.texture.shape[2] != 3:
                raise _invalid(f"texture must be (H, W, 3), got {self.texture.shape}")
            if self.alpha is None:
                self.alpha = np.full(self.texture.shape[:2], 255, np.uint8)
        if self.alpha is not None:
            self.alpha = np.ascontiguousarray(self.alpha, dtype=np.uint8)
            if self.texture is None or self.alpha.shape != self.texture.shape[:2]:
                raise _invalid("alpha must have the texture's (H, W)")

    # -- derived data -------------------------------------------------------------------
    def feature_point_positions(self) -> FeaturePoints:
        """Positions (mm) of the labelled feature points plus 7.1 = the neck joint."""
        fp = FeaturePoints()
        for label, v in self.feature_points.items():
            fp[label] = self.vertices[v].astype(np.float64)
        fp["7.1"] = self.neck_joint.astype(np.float64)
        return fp

    def region_mask(self, name: str) -> np.ndarray:
        """(V,) bool: the vertices of region ``name``."""
        return self.regions == REGIONS.index(name)

    def photo_to_model(self, pixels: np.ndarray) -> np.ndarray:
        """(N,2) photo pixel coordinates → (N,2) model x, y in mm (on the image plane)."""
        p = np.asarray(pixels, dtype=np.float64)
        o = self.image_origin.astype(np.float64)
        return np.stack([(p[:, 0] - o[0]) * self.pixel_mm, (o[1] - p[:, 1]) * self.pixel_mm],
                        axis=1)

    def projected_uv(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """(V,2) texture coordinates of the orthographic front projection onto the photo
        (on the blob's 16-bit uv grid)."""
        if self.texture is None:
            raise _invalid("a head without texture has no photo to project onto")
        h, w = self.texture.shape[:2]
        q = _projection_q(self.vertices if vertices is None else vertices, self.pixel_mm,
                          self.image_origin, w, h)
        return (q / UV_SCALE).astype(np.float32)

    def plane_rectangle(self) -> np.ndarray:
        """(4,3) corners of the image plane in mm: top-left, top-right, bottom-right,
        bottom-left of the photo."""
        if self.texture is None:
            raise _invalid("a head without texture has no image plane")
        h, w = self.texture.shape[:2]
        xy = self.photo_to_model(np.array([[0, 0], [w, 0], [w, h], [0, h]], float))
        return np.column_stack([xy, np.full(4, self.plane_z)]).astype(np.float32)

    # -- texture and alpha for containers -------------------------------------------------
    def texture_jpeg(self, quality: int = 90) -> bytes:
        """The texture as a baseline JPEG (what a container carries)."""
        if self.texture is None:
            raise _invalid("this head has no texture")
        buf = io.BytesIO()
        Image.fromarray(self.texture).save(buf, format="JPEG", quality=int(quality),
                                           optimize=True)
        return buf.getvalue()

    def alpha_bytes(self) -> bytes:
        """The alpha table as PNG bytes (8-bit greyscale, lossless)."""
        if self.alpha is None:
            raise _invalid("this head has no alpha table")
        buf = io.BytesIO()
        Image.fromarray(self.alpha, mode="L").save(buf, format="PNG", optimize=True)
        return buf.getvalue()

    @staticmethod
    def texture_from_jpeg(data: bytes) -> np.ndarray:
        """Decode a texture JPEG into (H,W,3) uint8."""
        return _decode_image(data, "RGB", "texture")

    @staticmethod
    def alpha_from_bytes(data: bytes) -> np.ndarray:
        """Decode :meth:`alpha_bytes` output into (H,W) uint8."""
        return _decode_image(data, "L", "alpha table")

    # -- compact serialisation ------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The geometry-and-labels blob of docs/formats/head-model.md (texture excluded)."""
        return _encode(self)

    @classmethod
    def from_bytes(cls, data: bytes, texture: np.ndarray | None = None,
                   alpha: np.ndarray | None = None, *, path: str = "<head>",
                   fit: tuple[str, ...] = ()) -> HeadModel:
        """Parse a :meth:`to_bytes` blob; attach ``texture``/``alpha`` decoded elsewhere.

        ``fit`` names images ("texture", "alpha") that are a smaller preview of the one the
        blob was made for (a progressive VRT whose full image was lost): they are scaled
        (bilinear) to the blob's texture size instead of refused. Raises
        :class:`HeadModelError` naming the byte offset of the first problem.
        """
        return _decode(bytes(data), texture, alpha, path, fit)


# -- blob encoding --------------------------------------------------------------------------

def _zigzag(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.int64)
    return np.where(a >= 0, 2 * a, -2 * a - 1).astype(np.uint64)


def _unzigzag(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.int64)
    return np.where(a & 1, -(a >> 1) - 1, a >> 1)


def _quantise_vertices(v: np.ndarray) -> np.ndarray:
    q = np.rint(v.astype(np.float64) / VERTEX_STEP)
    if np.abs(q).max(initial=0) > 2**31 - 1:
        raise _invalid("vertex coordinates too large to serialise")
    return q.astype(np.int64)


def _quantise_uv(uv: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(uv.astype(np.float64), 0.0, 1.0) * UV_SCALE).astype(np.int64)


def _projection_q(vertices: np.ndarray, pixel_mm: float, origin: np.ndarray, w: int, h: int
                  ) -> np.ndarray:
    """Quantised uv of the front projection, in float64 (uv mode 1 of the blob)."""
    v = np.asarray(vertices, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float32).astype(np.float64)
    pm = float(np.float32(pixel_mm))
    uv = np.stack([(v[:, 0] / pm + o[0]) / w, (o[1] - v[:, 1] / pm) / h], axis=1)
    return _quantise_uv(uv)


def _encode(head: HeadModel) -> bytes:
    n, t = len(head.vertices), len(head.triangles)
    if n > MAX_VERTICES or t > MAX_TRIANGLES:
        raise _invalid(f"head too large to serialise ({n} vertices, {t} triangles)")
    qv = _quantise_vertices(head.vertices)
    qv_delta = np.diff(qv, axis=0, prepend=np.zeros((1, 3), np.int64))
    quv = _quantise_uv(head.uv)
    # uv mode 1: the uv are exactly the (quantised) orthographic projection onto the photo;
    # mode 2: they are close to it (a texture rescaled for a container: pixel_mm and origin
    # rounded to float32), the residuals are stored — a few hundred bytes instead of ~1.8 KB
    # of uv deltas for the default head.
    uv_mode = 0
    if head.texture is not None:
        h, w = head.texture.shape[:2]
        proj = _projection_q(qv * VERTEX_STEP, head.pixel_mm, head.image_origin, w, h)
        residual = quv - proj
        if not residual.any():
            uv_mode = 1
        elif len(leb128_array(_zigzag(residual.T.reshape(-1)))) < len(
                leb128_array(_zigzag(np.diff(quv, axis=0, prepend=np.zeros((1, 2), np.int64))
                                     .T.reshape(-1)))):
            uv_mode = 2
    labels = sorted(head.feature_points, key=LABELS.index)
    tex_h, tex_w = head.texture.shape[:2] if head.texture is not None else (0, 0)
    payload = bytearray()
    payload += struct.pack("<HIBB", n, t, len(labels), uv_mode)
    payload += struct.pack("<3f", *head.neck_joint.tolist())
    payload += struct.pack("<f2ffHH", head.pixel_mm, *head.image_origin.tolist(), head.plane_z,
                           tex_w, tex_h)
    name = head.name.encode("utf-8")[:255]
    payload += struct.pack("<B", len(name)) + name
    payload += leb128_array(_zigzag(qv_delta.T.reshape(-1)))
    if uv_mode == 0:
        uv_delta = np.diff(quv, axis=0, prepend=np.zeros((1, 2), np.int64))
        payload += leb128_array(_zigzag(uv_delta.T.reshape(-1)))
    elif uv_mode == 2:
        payload += leb128_array(_zigzag(residual.T.reshape(-1)))
    topology = _topology_section(head)
    flags = 0
    if topology == generic_topology():
        # a head individualised from the generic head keeps its topology: name it by the
        # CRC-32 of the generic head's section instead of storing 2.2 KB of it
        flags = FLAG_GENERIC_TOPOLOGY
        payload += struct.pack("<I", zlib.crc32(topology))
    else:
        payload += topology
    if head.rigid:
        payload += struct.pack("<B", len(head.rigid))
        for key, polygon in head.rigid.items():
            name = key.encode("utf-8")
            payload += struct.pack("<BH", len(name), len(polygon)) + name
            payload += polygon.astype("<f4").tobytes()
    body = zlib.compress(bytes(payload), 9)
    version = VERSION_RIGID if head.rigid else 2 if uv_mode == 2 or flags else 1
    return MAGIC + struct.pack("<BBI", version, flags, len(payload)) + body


def _topology_section(head: HeadModel) -> bytes:
    """The payload's topology section: triangles, regions, static flags, labels and their
    vertices (docs/formats/head-model.md)."""
    tri = head.triangles.astype(np.int64).reshape(-1)
    labels = sorted(head.feature_points, key=LABELS.index)
    out = bytearray(leb128_array(_zigzag(np.diff(tri, prepend=0))))
    out += head.regions.tobytes()
    out += np.packbits(head.static, bitorder="little").tobytes()
    for label in labels:
        g, i = (int(x) for x in label.split("."))
        out += struct.pack("<BB", g, i)
    out += leb128_array(np.array([head.feature_points[lb] for lb in labels], np.int64))
    return bytes(out)


@functools.cache
def generic_topology() -> bytes:
    """The topology section of the packaged generic head, which a version-2 blob with flag
    :data:`FLAG_GENERIC_TOPOLOGY` refers to (the web player loads it with its tables)."""
    from mpeg4fa.fdp.generic_head import generic_head  # it imports this module

    return _topology_section(generic_head())


def _fit(image: np.ndarray, w: int, h: int) -> np.ndarray:
    return np.asarray(Image.fromarray(image).resize((w, h), Image.Resampling.BILINEAR))


def _decode(data: bytes, texture: np.ndarray | None, alpha: np.ndarray | None,
            path: str, fit: tuple[str, ...] = ()) -> HeadModel:
    if len(data) < 10 or not matches(data, "head"):
        raise HeadModelError("not a head-model blob (magic 'M4HM' missing)", path=path, offset=0)
    version, flags, size = struct.unpack_from("<BBI", data, 4)
    if version not in VERSIONS:
        raise HeadModelError(f"unsupported head-model version {version}", path=path, offset=4)
    if flags & ~(FLAG_GENERIC_TOPOLOGY if version >= 2 else 0):
        raise HeadModelError(f"reserved flags {flags:#x} must be 0", path=path, offset=5)
    # the payload size is bounded by what the largest legal model needs
    limit = 64 + MAX_VERTICES * 32 + MAX_TRIANGLES * 15 + 84 * 7 + 255
    if version == VERSION_RIGID:
        limit += 1 + MAX_RIGID * (3 + 255 + 8 * MAX_RIGID_POINTS)
    if size > limit:
        raise HeadModelError(f"declared payload size {size} exceeds the limit {limit}",
                             path=path, offset=6)
    try:
        inflater = zlib.decompressobj()
        payload = inflater.decompress(data[10:], size + 1)
    except zlib.error as exc:
        raise HeadModelError(f"compressed payload is corrupt: {exc}", path=path,
                             offset=10) from None
    if len(payload) != size or not inflater.eof:
        raise HeadModelError(f"payload inflates to {len(payload)} bytes, header says {size}"
                             + ("" if inflater.eof else " (stream truncated)"),
                             path=path, offset=10)
    if inflater.unused_data:
        raise HeadModelError("trailing bytes after the compressed payload", path=path,
                             offset=len(data) - len(inflater.unused_data))
    # offsets of payload errors count from the payload's start (it is inflated data)
    r = ByteReader(payload, 0, path, HeadModelError, where="in the inflated payload")
    n, t, n_labels, uv_mode = r.unpack("<HIBB")
    if t > MAX_TRIANGLES or n_labels > len(LABELS) or uv_mode > (2 if version >= 2 else 1):
        raise r.fail(f"header out of range (triangles {t}, labels {n_labels}, uv mode "
                     f"{uv_mode})")
    neck = np.array(r.unpack("<3f"), np.float32)
    pixel_mm, ox, oy, plane_z, tex_w, tex_h = r.unpack("<f2ffHH")
    (name_len,) = r.unpack("<B")
    name = r.take(name_len).decode("utf-8", errors="replace")
    qv = np.cumsum(_unzigzag(r.leb128_array(3 * n)).reshape(3, n).T, axis=0)
    vertices = (qv * VERTEX_STEP).astype(np.float32)
    if uv_mode == 0:
        quv = np.cumsum(_unzigzag(r.leb128_array(2 * n)).reshape(2, n).T, axis=0)
    elif uv_mode == 2:
        residual = _unzigzag(r.leb128_array(2 * n)).reshape(2, n).T
    if flags & FLAG_GENERIC_TOPOLOGY:
        (crc,) = r.unpack("<I")
        section = generic_topology()
        if crc != zlib.crc32(section):
            raise r.fail(f"the blob refers to a generic-head topology (CRC-32 {crc:#010x}) "
                         f"that is not this package's ({zlib.crc32(section):#010x})")
        topo = ByteReader(section, 0, path, HeadModelError,
                          where="in the generic head's topology")
    else:
        topo = r
    tri = np.cumsum(_unzigzag(topo.leb128_array(3 * t)))
    if t and (tri.min() < 0 or tri.max() >= n):
        raise topo.fail(f"triangle index outside 0..{n - 1}")
    regions = np.frombuffer(topo.take(n), np.uint8).copy()
    if n and regions.max() >= len(REGIONS):
        raise topo.fail(f"region index {int(regions.max())} outside 0..{len(REGIONS) - 1}")
    static = np.unpackbits(np.frombuffer(topo.take((n + 7) // 8), np.uint8),
                           bitorder="little")[:n].astype(bool)
    labels = []
    for _ in range(n_labels):
        g, i = topo.unpack("<BB")
        label = f"{g}.{i}"
        if label not in LABELS:
            raise topo.fail(f"unknown feature point {label}")
        labels.append(label)
    fp_vertices = topo.leb128_array(n_labels)
    if n_labels and fp_vertices.max() >= n:
        raise topo.fail("feature point vertex index out of range")
    if topo is not r and topo.pos != len(section):
        raise r.fail("the generic head's topology does not fit the blob's vertex, triangle "
                     "and label counts")
    rigid: dict[str, np.ndarray] = {}
    if version == VERSION_RIGID:
        (count,) = r.unpack("<B")
        if not 1 <= count <= MAX_RIGID:
            raise r.fail(f"{count} rigid accessories, not 1..{MAX_RIGID}")
        for _ in range(count):
            name_len, points = r.unpack("<BH")
            key = r.take(name_len).decode("utf-8", errors="replace")
            if not 3 <= points <= MAX_RIGID_POINTS or key in rigid:
                raise r.fail(f"rigid accessory {key!r}: {points} points (3..{MAX_RIGID_POINTS}"
                             ", names unique)")
            polygon = np.frombuffer(r.take(8 * points), "<f4").reshape(points, 2)
            if not np.isfinite(polygon).all():
                raise r.fail(f"rigid accessory {key!r} has a non-finite point")
            rigid[key] = polygon.astype(np.float32)
    if r.pos != len(payload):
        raise r.fail(f"{len(payload) - r.pos} unparsed payload bytes")
    if tex_w and tex_h:
        if "texture" in fit and texture is not None:
            texture = _fit(texture, tex_w, tex_h)
        if "alpha" in fit and alpha is not None:
            alpha = _fit(alpha, tex_w, tex_h)
    if texture is not None and texture.shape[:2] != (tex_h, tex_w):
        raise HeadModelError(f"texture is {texture.shape[1]}×{texture.shape[0]}, the head "
                             f"expects {tex_w}×{tex_h}", path=path)
    try:
        head = HeadModel(vertices, tri.reshape(t, 3), np.zeros((n, 2), np.float32), regions,
                         dict(zip(labels, fp_vertices.tolist(), strict=True)), static, neck,
                         texture, alpha, pixel_mm, np.array([ox, oy], np.float32), plane_z,
                         name, rigid)
    except HeadModelError as exc:
        raise exc.located(path=path) from None
    if uv_mode:
        if tex_w == 0 or tex_h == 0:
            raise r.fail(f"uv mode {uv_mode} needs the texture size")
        quv = _projection_q(vertices, head.pixel_mm, head.image_origin, tex_w, tex_h)
        if uv_mode == 2:
            quv = quv + residual
    head.uv = (quv / UV_SCALE).astype(np.float32)
    return head


# -- files ----------------------------------------------------------------------------------

def _side_paths(path: Path) -> tuple[Path, Path, Path]:
    return (path.with_suffix(".json"), path.with_name(path.stem + "_texture.png"),
            path.with_name(path.stem + "_alpha.png"))


def save_head(head: HeadModel, path: str | Path) -> None:
    """Write ``path`` (.ply, .obj or .glb, through trimesh; textured, so that mesh viewers show
    the face) plus ``<stem>.json`` (labels, regions, static flags, uv, image plane) and, for a
    textured head, ``<stem>_texture.png`` and ``<stem>_alpha.png``."""
    path = Path(path)
    if path.suffix.lower() not in (".ply", ".obj", ".glb"):
        raise HeadModelError(f"head mesh must be .ply, .obj or .glb, not {path.suffix!r}",
                             path=str(path))
    visual = None
    if head.texture is not None:
        # trimesh (like OpenGL) puts v = 0 at the bottom of the image, we at the top
        uv = head.uv.astype(np.float64)
        visual = trimesh.visual.TextureVisuals(uv=np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]),
                                               image=Image.fromarray(head.texture))
    mesh = trimesh.Trimesh(head.vertices, head.triangles, process=False, visual=visual)
    if path.suffix.lower() == ".obj":
        mesh.export(path, mtl_name=path.stem + ".mtl")
    else:
        mesh.export(path)
    meta_path, tex_path, alpha_path = _side_paths(path)
    meta = {
        "format": "mpeg4fa-head", "version": 1, "name": head.name,
        "mesh": path.name, "regions_names": list(REGIONS),
        "regions": head.regions.tolist(),
        "static": np.flatnonzero(head.static).tolist(),
        "feature_points": dict(sorted(head.feature_points.items(),
                                      key=lambda kv: LABELS.index(kv[0]))),
        "neck_joint": head.neck_joint.tolist(),
        # float32 uv exactly (repr of the float64 value round-trips): rounded to 7 decimals
        # a uv could move by an ulp and flip a texel's 1/256 rounding in the rasteriser
        "uv": head.uv.astype(np.float64).tolist(),
        "pixel_mm": head.pixel_mm, "image_origin": head.image_origin.tolist(),
        "plane_z": head.plane_z,
        "texture": tex_path.name if head.texture is not None else None,
        "alpha": alpha_path.name if head.alpha is not None else None,
        "rigid": {k: p.astype(np.float64).tolist() for k, p in head.rigid.items()},
    }
    meta_path.write_text(json.dumps(meta, separators=(",", ":")) + "\n")
    if head.texture is not None:
        Image.fromarray(head.texture).save(tex_path)
    if head.alpha is not None:
        Image.fromarray(head.alpha, mode="L").save(alpha_path)


def load_head(path: str | Path) -> HeadModel:
    """Read what :func:`save_head` wrote; :class:`HeadModelError` names the file at fault."""
    path = Path(path)
    meta_path, _, _ = _side_paths(path)
    if not path.is_file():  # trimesh would take the name for mesh text ("string is not a file")
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))
    try:
        mesh = trimesh.load(path, force="mesh", process=False, maintain_order=True)
    except Exception as exc:
        raise HeadModelError(f"cannot read mesh: {exc}", path=str(path)) from None
    if not isinstance(mesh, trimesh.Trimesh):  # force="mesh" concatenates a scene's meshes
        raise HeadModelError("not a triangle mesh", path=str(path))
    try:
        meta = read_json(meta_path, HeadModelError)
    except OSError as exc:
        raise HeadModelError(f"cannot read labels: {exc.strerror}", path=str(meta_path)) from None
    if not isinstance(meta, dict) or meta.get("format") != "mpeg4fa-head":
        raise HeadModelError("not an mpeg4fa head label file", path=str(meta_path))
    n = len(mesh.vertices)
    try:
        static = np.zeros(n, bool)
        static[np.asarray(meta["static"], dtype=np.int64)] = True
        texture = alpha = None
        if meta.get("texture"):
            texture = np.asarray(Image.open(path.with_name(meta["texture"])).convert("RGB"))
            alpha = np.asarray(Image.open(path.with_name(meta["alpha"])).convert("L"))
        return HeadModel(np.asarray(mesh.vertices), np.asarray(mesh.faces), meta["uv"],
                         meta["regions"], meta["feature_points"], static, meta["neck_joint"],
                         texture, alpha, meta["pixel_mm"], meta["image_origin"],
                         meta["plane_z"], meta.get("name", ""), meta.get("rigid", {}))
    except (KeyError, IndexError, TypeError, ValueError, OSError) as exc:
        raise HeadModelError(f"inconsistent head files: {exc}", path=str(meta_path)) from None


DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "head"
