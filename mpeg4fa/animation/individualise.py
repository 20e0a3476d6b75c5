"""Individualisation (paper Section 2): fit the generic mask to one front photo.

Input: the photo and a point file (JSON, ``docs/formats/head-model.md`` §"Photo point file")
with the 2-D pixel positions of the feature points, a few rim anchors of the mask and the
person's contour. The generic mask's x, y are warped onto the photo by an RBF interpolant
(φ(r) = e^(−r/64), affine term; :mod:`mpeg4fa.animation.rbf`) through the feature points and
anchors; depth is the generic depth scaled by the warp's overall scale and flattened towards
the rim (:func:`flatten_rim`, so a turned head keeps its rim as silhouette). The photo becomes the
texture (uv = the orthographic front projection, so the neutral model reproduces the photo) and
the image plane behind the mask; the alpha table is 0 outside the contour and rises linearly
to 255 over :data:`RAMP_PX` pixels inside it. Near the contour the texture is decontaminated
(:func:`decontaminate`) so that no colour of the photo's own background shows through the ramp
or the bilinear filter when the head is composited on another background.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from scipy import ndimage

from mpeg4fa._bytes import read_json
from mpeg4fa.animation.feather import rim_edges
from mpeg4fa.animation.rbf import warp
from mpeg4fa.errors import PhotoPointsError
from mpeg4fa.fdp.generic_head import RIM_ANCHORS, generic_head
from mpeg4fa.fdp.head_model import DATA_DIR, VERTEX_STEP, HeadModel
from mpeg4fa.fdp.points import LABELS

__all__ = ["BACKGROUND_PX", "DEFAULT_POINTS", "FILL_OUT_PX", "GUARD_PX", "MIN_FOREGROUND",
           "PLANE_OFFSET", "RAMP_PX", "RIM_SLOPE", "RIM_SOFTNESS", "contour_alpha",
           "contour_distance", "decontaminate", "default_head", "flatten_rim", "individualise",
           "individualise_files", "load_photo_points", "ramp_alpha", "rim_distance"]

#: Width (photo pixels) of the alpha ramp inside the contour.
RAMP_PX = 3.0
#: Decontamination band (photo pixels): texels this far inside the ramp are checked for
#: background colour, texels this far outside the contour are filled (bilinear and JPEG
#: neighbours), and the photo's background is sampled at least this far outside it.
GUARD_PX = 3.0
FILL_OUT_PX = 2.0
BACKGROUND_PX = 2.0
#: A guard-band texel less than this fraction foreground (the rest its local background
#: colour) is replaced.
MIN_FOREGROUND = 0.9
#: The image plane lies this far behind the mask's rim (mm, before scaling).
PLANE_OFFSET = 1.0
#: Steepest the mask may rise from its rim: depth ≤ RIM_SLOPE × (distance to the rim), as a
#: smooth minimum of power RIM_SOFTNESS (our choice, issue 22). The generic relief rises
#: vertically at its rim, so a turned head showed a stretched wall and a silhouette that was
#: not the rim; with slope 2.75 no part of the mask folds over its rim for turns up to
#: atan(1/2.75) = 20.0°, the yaw limit of a talk (pitch ±15° and roll ±10° stay below).
#: Slopes of 2 and 2.5 fold mouth-corner triangles for visemes 13/14 (the RBF fields use
#: 3-D distances), measured on the default head.
RIM_SLOPE = 2.75
RIM_SOFTNESS = 8.0
DEFAULT_POINTS = DATA_DIR / "grace_hopper.json"


def load_photo_points(path: str | Path) -> dict:
    """Read and check a photo point file; returns the parsed dict with numpy arrays."""
    path = Path(path)
    try:
        data = read_json(path, PhotoPointsError)
    except OSError as exc:
        raise PhotoPointsError(f"cannot read point file: {exc.strerror}",
                               path=str(path)) from None
    if not isinstance(data, dict) or data.get("format") != "mpeg4fa-photo-points":
        raise PhotoPointsError("not an mpeg4fa photo point file (format field)", path=str(path))
    out: dict[str, Any] = {"path": path, "image": data.get("image")}
    for key in ("feature_points", "rim"):
        table = data.get(key)
        if not isinstance(table, dict):
            raise PhotoPointsError(f"'{key}' must be an object", path=str(path))
        for label, xy in table.items():
            if key == "feature_points" and label not in LABELS:
                raise PhotoPointsError(f"unknown feature point {label!r}", path=str(path))
            if key == "rim" and label not in RIM_ANCHORS:
                raise PhotoPointsError(f"unknown rim anchor {label!r}", path=str(path))
            if not (isinstance(xy, list) and len(xy) == 2
                    and all(isinstance(c, int | float) for c in xy)):
                raise PhotoPointsError(f"{key} {label}: need [x, y] pixels", path=str(path))
        out[key] = {k: np.asarray(v, np.float64) for k, v in table.items()}
    contour = np.asarray(data.get("contour", []), dtype=np.float64)
    if contour.ndim != 2 or contour.shape[1] != 2 or len(contour) < 3:
        raise PhotoPointsError("'contour' must be a list of at least 3 [x, y] points",
                               path=str(path))
    out["contour"] = contour
    rigid = data.get("rigid", {})
    if not isinstance(rigid, dict):
        raise PhotoPointsError("'rigid' must be an object {name: polygon}", path=str(path))
    out["rigid"] = {}
    for name, polygon in rigid.items():
        p = np.asarray(polygon if isinstance(polygon, list) else [], dtype=object)
        if (p.ndim != 2 or p.shape[1] != 2 or len(p) < 3
                or not all(isinstance(c, int | float) for c in p.ravel())):
            raise PhotoPointsError(f"rigid {name!r}: need a list of at least 3 [x, y] pixels",
                                   path=str(path))
        out["rigid"][name] = p.astype(np.float64)
    return out


def contour_distance(contour: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H,W) float64 signed distance (pixels, positive inside) from every pixel centre to the
    polygon ``contour``."""
    # matplotlib is imported here, not at module top: only building a head needs it, and
    # every command that renders imports this module.
    from matplotlib.path import Path as PolyPath

    yy, xx = np.mgrid[0:height, 0:width]
    centres = np.column_stack([xx.ravel() + 0.5, yy.ravel() + 0.5])
    inside = PolyPath(np.vstack([contour, contour[:1]]), closed=True).contains_points(centres)
    inside = inside.reshape(height, width)
    d_in = ndimage.distance_transform_edt(inside)
    d_out = ndimage.distance_transform_edt(~inside)
    return np.where(inside, d_in - 0.5, 0.5 - d_out)


def contour_alpha(contour: np.ndarray, width: int, height: int,
                  ramp: float = RAMP_PX) -> np.ndarray:
    """(H,W) uint8 alpha: 0 outside the polygon, rising linearly to 255 over ``ramp`` pixels
    inside it (distances between pixel centres and the contour)."""
    return ramp_alpha(contour_distance(contour, width, height), ramp)


def ramp_alpha(signed: np.ndarray, ramp: float = RAMP_PX) -> np.ndarray:
    """uint8 alpha from the signed contour distance (:func:`contour_distance`)."""
    # the ramp lies just inside the line, so no background pixel of the photo shows
    return np.rint(np.clip(signed / ramp, 0.0, 1.0) * 255).astype(np.uint8)


def decontaminate(photo: np.ndarray, signed: np.ndarray, ramp: float = RAMP_PX
                  ) -> np.ndarray:
    """The texture: ``photo`` (H,W,3 uint8) with the old background removed near the contour.

    ``signed`` is :func:`contour_distance`. Our rule (the standard is silent; issue 7 item 8):
    a texel's *foreground* colour is that of the nearest core texel (``signed ≥ ramp +
    GUARD_PX``), its *background* colour that of the nearest photo texel at least
    ``BACKGROUND_PX`` outside the contour. Replaced by the foreground colour are every texel of
    the ramp and up to ``FILL_OUT_PX`` outside it (α < 1: their colour mixes the old
    background in, and the bilinear filter and JPEG coding of the texture reach one to two
    texels further), and every guard-band texel (``ramp ≤ signed < ramp + GUARD_PX``) that,
    seen as a mix β·foreground + (1 − β)·background, has β < ``MIN_FOREGROUND`` (a contour
    drawn a little outside the true edge, or JPEG ringing). Texels further inside are the
    photo's own: the contour must not enclose background deeper than the guard band.
    """
    core = signed >= ramp + GUARD_PX
    back = signed <= -BACKGROUND_PX
    band = (signed > -FILL_OUT_PX) & ~core
    if not core.any() or not band.any():
        return photo.copy()
    _, (fy, fx) = ndimage.distance_transform_edt(~core, return_indices=True)
    out = photo.copy()
    by, bx = np.nonzero(band)
    fg = photo[fy[by, bx], fx[by, bx]].astype(np.int32)
    replace = signed[by, bx] < ramp
    if back.any():
        _, (gy, gx) = ndimage.distance_transform_edt(~back, return_indices=True)
        bg = photo[gy[by, bx], gx[by, bx]].astype(np.int32)
        own = photo[by, bx].astype(np.int32)
        # the texel as a mix β·foreground + (1 − β)·background (least squares along the line)
        span = fg - bg
        beta = ((own - bg) * span).sum(1) / np.maximum((span * span).sum(1), 1)
        replace |= beta < MIN_FOREGROUND
    out[by[replace], bx[replace]] = fg[replace].astype(np.uint8)
    return out


def rim_distance(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V,) mm: front-projection distance of every vertex to the mask's rim
    (:func:`mpeg4fa.animation.feather.rim_edges`)."""
    rim = rim_edges(vertices, triangles)
    a, b = vertices[rim[:, 0], :2], vertices[rim[:, 1], :2]
    ab = b - a
    p = vertices[:, None, :2]
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.sqrt(((p - (a + t[..., None] * ab)) ** 2).sum(-1)).min(axis=1)


def flatten_rim(z: np.ndarray, rim_mm: np.ndarray, slope: float = RIM_SLOPE,
                softness: float = RIM_SOFTNESS) -> np.ndarray:
    """Depth ``z`` (mm) limited to ``slope × rim_mm`` by a smooth minimum
    ``(z^−p + (slope·d)^−p)^(−1/p)``: 0 on the rim; for p = 8 within 0.2 % of ``z`` where
    ``slope·d ≥ 1.7 z``."""
    z = np.asarray(z, np.float64)
    cap = slope * np.asarray(rim_mm, np.float64)
    out = np.zeros_like(z)
    ok = (z > 0) & (cap > 0)
    out[ok] = (z[ok] ** -softness + cap[ok] ** -softness) ** (-1.0 / softness)
    return out


def individualise(generic: HeadModel, photo: np.ndarray, points: dict,
                  name: str = "") -> HeadModel:
    """Fit ``generic`` to ``photo`` (H,W,3 uint8) with the parsed ``points`` file.

    Needs at least the FAPU points (3.1, 3.3, 3.5, 3.6, 9.15, 2.2, 8.3, 8.4) in the file.
    """
    photo = np.ascontiguousarray(photo, dtype=np.uint8)
    h, w = photo.shape[:2]
    fp_px = points["feature_points"]
    missing = [p for p in ("3.1", "3.3", "3.5", "3.6", "9.15", "2.2", "8.3", "8.4")
               if p not in fp_px]
    if missing:
        raise PhotoPointsError(f"point file lacks feature points {', '.join(missing)}",
                               path=str(points.get("path", "<points>")))
    gv = generic.vertices.astype(np.float64)
    gfp = generic.feature_points
    # scale: the photo's eye separation becomes the generic one (mm per photo pixel)
    es_px = fp_px["3.5"][0] - fp_px["3.6"][0]
    es_mm = gv[gfp["3.5"], 0] - gv[gfp["3.6"], 0]
    if not es_px > 0:
        raise PhotoPointsError("3.5 must lie right of 3.6 in the photo (the face's left is "
                               "the viewer's right)", path=str(points.get("path", "<points>")))
    pixel_mm = float(np.float32(es_mm / es_px))
    # origin: the photo pixel that lands on the generic eyes' midpoint
    eye_mid_px = 0.5 * (fp_px["3.5"] + fp_px["3.6"])
    eye_mid_mm = 0.5 * (gv[gfp["3.5"], :2] + gv[gfp["3.6"], :2])
    origin = np.array([eye_mid_px[0] - eye_mid_mm[0] / pixel_mm,
                       eye_mid_px[1] + eye_mid_mm[1] / pixel_mm], np.float32)

    def to_mm(px: np.ndarray) -> np.ndarray:
        return np.array([(px[0] - origin[0]) * pixel_mm, (origin[1] - px[1]) * pixel_mm])

    src, dst = [], []
    seen: set[tuple[float, float]] = set()  # the lips touch: 2.2 and 2.3 share a position
    for label, px in fp_px.items():
        key = tuple(gv[gfp[label], :2]) if label in gfp else None
        if key is not None and key not in seen:
            seen.add(key)
            src.append(gv[gfp[label], :2])
            dst.append(to_mm(px))
    rim = np.flatnonzero(gv[:, 2] == 0.0)  # the rim lies exactly on z = 0
    for name_, px in points["rim"].items():
        ax, ay = RIM_ANCHORS[name_]
        v = rim[np.argmin(np.hypot(gv[rim, 0] - ax, gv[rim, 1] - ay))]
        if tuple(gv[v, :2]) not in seen:
            seen.add(tuple(gv[v, :2]))
            src.append(gv[v, :2])
            dst.append(to_mm(px))
    src_a, dst_a = np.array(src), np.array(dst)
    xy = warp(src_a, dst_a, gv[:, :2])
    # overall scale of the fit: least-squares affine map src → dst
    aff, *_ = np.linalg.lstsq(np.column_stack([src_a, np.ones(len(src_a))]), dst_a, rcond=None)
    scale = float(np.sqrt(abs(np.linalg.det(aff[:2, :2]))))
    # the generic relief rises like an ellipsoid, vertically from its rim: flattened there so
    # that a turned head shows no fold-over or stretched wall at the rim (RIM_SLOPE)
    z = flatten_rim(gv[:, 2] * scale,
                    rim_distance(np.column_stack([xy, gv[:, 2]]), generic.triangles))
    # on the blob's 1/64 mm grid, so that file, blob and memory agree exactly
    vertices = np.rint(np.column_stack([xy, z]) / VERTEX_STEP) * VERTEX_STEP
    neck = generic.neck_joint.astype(np.float64)
    neck_xy = warp(src_a, dst_a, neck[None, :2])[0]
    neck_joint = np.array([neck_xy[0], neck_xy[1], neck[2] * scale])
    signed = contour_distance(points["contour"], w, h)
    alpha = ramp_alpha(signed)
    texture = decontaminate(photo, signed)
    head = HeadModel(vertices, generic.triangles, np.zeros((len(vertices), 2)), generic.regions,
                     generic.feature_points, generic.static, neck_joint, texture, alpha,
                     pixel_mm, origin, -PLANE_OFFSET * scale, name,
                     {k: np.array([to_mm(p) for p in poly])
                      for k, poly in points.get("rigid", {}).items()})
    head.uv = head.projected_uv()
    return head


def individualise_files(photo_path: str | Path, points_path: str | Path,
                        generic: HeadModel | None = None) -> HeadModel:
    """:func:`individualise` from a photo file and a point file."""
    points = load_photo_points(points_path)
    try:
        photo = np.asarray(Image.open(photo_path).convert("RGB"))
    except OSError as exc:
        raise PhotoPointsError(f"cannot read photo: {exc}", path=str(photo_path)) from None
    return individualise(generic or generic_head(), photo, points, Path(photo_path).stem)


@functools.cache
def default_head() -> HeadModel:
    """The individualised Grace Hopper head, built once per process: matplotlib's
    ``grace_hopper.jpg`` (public domain) with the project's feature points
    (``mpeg4fa/data/head/grace_hopper.json``) on the committed generic mask; geometry on
    the 1/64 mm grid of the blob."""
    points = load_photo_points(DEFAULT_POINTS)
    return individualise_files(DATA_DIR / points["image"], DEFAULT_POINTS)
