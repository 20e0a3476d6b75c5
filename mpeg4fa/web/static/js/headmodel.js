// The head-model blob of a VRT header (docs/formats/head-model.md; the same bytes
// mpeg4fa.fdp.head_model.HeadModel.to_bytes writes): "M4HM", version, flags, payload size,
// then the zlib-compressed payload (quantised vertices and uv as zig-zag delta varints,
// triangles, regions, static flags, feature points). A version-2 or -3 blob with flag 1 refers to
// the generic head's topology section instead of storing it: the player gets that section
// with its tables (/api/fap-tables "genericTopology").
// Version 3 adds the rigid accessories (polygons) after the labels.

import { crc32 } from "./vrt.js";

export const REGIONS = ["hindbrain", "upper_lip", "lower_lip", "face", "neck"];
const VERTEX_STEP = 1 / 64;
const UV_SCALE = 65535;
const MAX_TRIANGLES = 131072;
const FLAG_GENERIC_TOPOLOGY = 0x01;

export class HeadModelError extends Error {
  constructor(message) {
    super(`head model: ${message}`);
    this.name = "HeadModelError";
  }
}

/** numpy's rint: round half to even (so uv mode 1 gives the Python decoder's values). */
export function rint(x) {
  const f = Math.floor(x);
  const d = x - f;
  if (d > 0.5) return f + 1;
  if (d < 0.5) return f;
  return f % 2 === 0 ? f : f + 1;
}

async function inflate(bytes) {
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  try {
    return new Uint8Array(await new Response(stream).arrayBuffer());
  } catch (e) {
    throw new HeadModelError(`compressed payload is corrupt (${e.message})`);
  }
}

class Reader {
  constructor(bytes) {
    this.b = bytes;
    this.pos = 0;
    this.view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  }

  need(n) {
    if (this.pos + n > this.b.length) {
      throw new HeadModelError(`payload ends early at offset ${this.pos}: need ${n} bytes`);
    }
  }

  u8() { this.need(1); return this.b[this.pos++]; }
  u16() { this.need(2); const v = this.view.getUint16(this.pos, true); this.pos += 2; return v; }
  u32() { this.need(4); const v = this.view.getUint32(this.pos, true); this.pos += 4; return v; }
  f32() { this.need(4); const v = this.view.getFloat32(this.pos, true); this.pos += 4; return v; }

  take(n) {
    this.need(n);
    const out = this.b.subarray(this.pos, this.pos + n);
    this.pos += n;
    return out;
  }

  /** `count` unsigned varints, zig-zag decoded to signed integers (Float64Array). */
  zigzags(count) {
    const out = new Float64Array(count);
    for (let i = 0; i < count; i++) {
      let v = 0;
      let scale = 1;
      for (let k = 0; ; k++) {
        if (k > 4) throw new HeadModelError("varint longer than 5 bytes");
        const byte = this.u8();
        v += (byte & 0x7f) * scale;
        if (!(byte & 0x80)) break;
        scale *= 128;
      }
      out[i] = v % 2 ? -(v + 1) / 2 : v / 2;
    }
    return out;
  }

  varints(count) {
    return this.zigzags(count).map((z) => (z >= 0 ? 2 * z : -2 * z - 1));
  }
}

/**
 * Parse a head-model blob. Returns {vertices: Float32Array(3V) mm, triangles: Uint32Array(3T),
 * uv: Float32Array(2V) (v = 0 at the top row of the texture), regions: Uint8Array(V),
 * static: Uint8Array(V), featurePoints: Map("g.i" → vertex), neckJoint: [x, y, z] mm,
 * pixelMm, imageOrigin: [px, py], planeZ, textureSize: [w, h], name, rigid: Map(name →
 * Float32Array(2P) polygon, model mm)}. `genericTopology` (Uint8Array): the generic head's
 * topology section, for blobs that refer to it.
 */
export async function parseHeadModel(blob, genericTopology = null) {
  if (blob.length < 10 || String.fromCharCode(...blob.subarray(0, 4)) !== "M4HM") {
    throw new HeadModelError("not a head-model blob (magic 'M4HM' missing)");
  }
  const header = new DataView(blob.buffer, blob.byteOffset, 10);
  const version = blob[4];
  if (version < 1 || version > 3) throw new HeadModelError(`unsupported version ${version}`);
  const flags = blob[5];
  if (flags & ~(version >= 2 ? FLAG_GENERIC_TOPOLOGY : 0)) {
    throw new HeadModelError("reserved flags must be 0");
  }
  const size = header.getUint32(6, true);
  const payload = await inflate(blob.subarray(10));
  if (payload.length !== size) {
    throw new HeadModelError(`payload inflates to ${payload.length} bytes, header says ${size}`);
  }
  const r = new Reader(payload);
  const n = r.u16();
  const t = r.u32();
  const nLabels = r.u8();
  const uvMode = r.u8();
  if (t > MAX_TRIANGLES || nLabels > 84 || uvMode > (version >= 2 ? 2 : 1)) {
    throw new HeadModelError(`header out of range (${t} triangles, ${nLabels} labels)`);
  }
  const neckJoint = [r.f32(), r.f32(), r.f32()];
  const pixelMm = r.f32();
  const imageOrigin = [r.f32(), r.f32()];
  const planeZ = r.f32();
  const textureSize = [r.u16(), r.u16()];
  const name = new TextDecoder().decode(r.take(r.u8()));
  const dv = r.zigzags(3 * n);
  const vertices = new Float32Array(3 * n);
  for (let axis = 0; axis < 3; axis++) {
    let q = 0;
    for (let i = 0; i < n; i++) {
      q += dv[axis * n + i];
      vertices[3 * i + axis] = q * VERTEX_STEP;
    }
  }
  const uv = new Float32Array(2 * n);
  // uv mode 2 (versions 2, 3): residuals against the projection, u of every vertex then v
  const residual = uvMode === 2 ? r.zigzags(2 * n) : null;
  if (uvMode === 0) {
    const du = r.zigzags(2 * n);
    for (let axis = 0; axis < 2; axis++) {
      let q = 0;
      for (let i = 0; i < n; i++) {
        q += du[axis * n + i];
        uv[2 * i + axis] = q / UV_SCALE;
      }
    }
  }
  let topo = r;
  if (flags & FLAG_GENERIC_TOPOLOGY) {
    const crc = r.u32();
    if (!genericTopology) throw new HeadModelError("the blob needs the generic head's topology");
    if (crc !== crc32(genericTopology)) {
      throw new HeadModelError("the blob refers to another generic-head topology");
    }
    topo = new Reader(genericTopology);
  }
  const dt = topo.zigzags(3 * t);
  const triangles = new Uint32Array(3 * t);
  let idx = 0;
  for (let i = 0; i < 3 * t; i++) {
    idx += dt[i];
    if (idx < 0 || idx >= n) throw new HeadModelError(`triangle index ${idx} outside 0..${n - 1}`);
    triangles[i] = idx;
  }
  const regions = topo.take(n).slice();
  for (const g of regions) if (g >= REGIONS.length) throw new HeadModelError(`bad region ${g}`);
  const staticBits = topo.take((n + 7) >> 3);
  const isStatic = new Uint8Array(n);
  for (let i = 0; i < n; i++) isStatic[i] = (staticBits[i >> 3] >> (i & 7)) & 1;
  const labels = [];
  for (let k = 0; k < nLabels; k++) labels.push(`${topo.u8()}.${topo.u8()}`);
  const fpVertices = topo.varints(nLabels);
  const featurePoints = new Map();
  labels.forEach((label, k) => {
    if (fpVertices[k] >= n) throw new HeadModelError("feature point vertex out of range");
    featurePoints.set(label, fpVertices[k]);
  });
  if (topo !== r && topo.pos !== genericTopology.length) {
    throw new HeadModelError("the generic head's topology does not fit the blob's counts");
  }
  // version 3: the rigid accessories, name → polygon of model x, y (mm)
  const rigid = new Map();
  if (version === 3) {
    const count = r.u8();
    if (count < 1 || count > 16) throw new HeadModelError(`${count} rigid accessories`);
    for (let k = 0; k < count; k++) {
      const nameLen = r.u8();
      const points = r.u16();
      const key = new TextDecoder().decode(r.take(nameLen));
      if (points < 3 || points > 1024 || rigid.has(key)) {
        throw new HeadModelError(`rigid accessory ${key}: ${points} points`);
      }
      const polygon = new Float32Array(2 * points);
      for (let i = 0; i < 2 * points; i++) polygon[i] = r.f32();
      rigid.set(key, polygon);
    }
  }
  if (r.pos !== payload.length) {
    throw new HeadModelError(`${payload.length - r.pos} unparsed payload bytes`);
  }
  if (uvMode) {
    // uv = the orthographic front projection onto the photo, quantised like the writer
    // (mode 2: plus the stored residuals).
    const [w, h] = textureSize;
    if (!w || !h) throw new HeadModelError(`uv mode ${uvMode} needs the texture size`);
    const [ox, oy] = imageOrigin;
    for (let i = 0; i < n; i++) {
      const u = (vertices[3 * i] / pixelMm + ox) / w;
      const v = (oy - vertices[3 * i + 1] / pixelMm) / h;
      const du = residual ? residual[i] : 0;
      const dv = residual ? residual[n + i] : 0;
      uv[2 * i] = (rint(Math.min(1, Math.max(0, u)) * UV_SCALE) + du) / UV_SCALE;
      uv[2 * i + 1] = (rint(Math.min(1, Math.max(0, v)) * UV_SCALE) + dv) / UV_SCALE;
    }
  }
  return { vertices, triangles, uv, regions, static: isStatic, featurePoints, neckJoint,
    pixelMm, imageOrigin, planeZ, textureSize, name, rigid };
}

/** (4 corners × xyz) of the image plane: top-left, top-right, bottom-right, bottom-left of
 * the photo, at z = planeZ (HeadModel.plane_rectangle). */
export function planeRectangle(head) {
  const [w, h] = head.textureSize;
  const [ox, oy] = head.imageOrigin;
  const s = head.pixelMm;
  const corner = (px, py) => [(px - ox) * s, (oy - py) * s, head.planeZ];
  return [corner(0, 0), corner(w, 0), corner(w, h), corner(0, h)];
}
