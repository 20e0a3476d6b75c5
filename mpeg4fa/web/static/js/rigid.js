// Rigid accessories of the portrait (glasses), built in the browser from the head model's
// polygons as mpeg4fa/animation/rigid.py builds them: the coverage alpha table, the overlay
// mesh (the neutral mask's triangles over the polygons' box, moved towards the viewer, its
// fully transparent triangles dropped as FaceAnimator does) and the mask's photo with the
// covered texels filled from the skin above. Nothing of it travels in the rig (issue 21).

import { rint } from "./headmodel.js";

/** The overlay lies this far (ES0/64 units) in front of the neutral mask; samples per texel
 * side for the coverage (rigid.py OFFSET, SAMPLES). */
const OFFSET = 2.0;
const SAMPLES = 4;

const f32 = Math.fround;
const clip = (x, lo, hi) => Math.min(hi, Math.max(lo, x));


/** Coverage of the box's texels by the polygons (even-odd over all of them), from SAMPLES²
 * points per texel: rigid.py coverage. */
function coverage(polygons, [x0, x1, y0, y1]) {
  const w = x1 - x0;
  const h = y1 - y0;
  const count = new Float64Array(w * h);
  const edges = [];
  for (const poly of polygons) {
    const n = poly.length / 2;
    for (let i = 0; i < n; i++) {
      const j = (i + 1) % n;
      if (poly[2 * i + 1] !== poly[2 * j + 1]) {
        edges.push([poly[2 * i], poly[2 * i + 1], poly[2 * j], poly[2 * j + 1]]);
      }
    }
  }
  for (let sy = 0; sy < h * SAMPLES; sy++) {
    const py = y0 + Math.floor(sy / SAMPLES) + ((sy % SAMPLES) + 0.5) / SAMPLES;
    // where this row of samples crosses the edges: a sample is inside when an odd number
    // of crossings lies to its right (the even-odd rule)
    const xs = [];
    for (const [ax, ay, bx, by] of edges) {
      if ((ay > py) !== (by > py)) xs.push(ax + ((py - ay) * (bx - ax)) / (by - ay));
    }
    for (let sx = 0; sx < w * SAMPLES; sx++) {
      const px = x0 + Math.floor(sx / SAMPLES) + ((sx % SAMPLES) + 0.5) / SAMPLES;
      let inside = false;
      for (const xt of xs) if (px < xt) inside = !inside;
      if (inside) count[Math.floor(sy / SAMPLES) * w + Math.floor(sx / SAMPLES)] += 1;
    }
  }
  return count.map((c) => c / (SAMPLES * SAMPLES));
}

/** Triangles whose every fragment has alpha 0 (animator.py _transparent): no texel within
 * two of their uv box is above 0. */
function transparent(triangles, uv, alpha, tw, th) {
  const area = new Int32Array((th + 1) * (tw + 1));
  for (let y = 0; y < th; y++) {
    for (let x = 0; x < tw; x++) {
      area[(y + 1) * (tw + 1) + x + 1] = (alpha[y * tw + x] > 0 ? 1 : 0)
        + area[y * (tw + 1) + x + 1] + area[(y + 1) * (tw + 1) + x] - area[y * (tw + 1) + x];
    }
  }
  const out = [];
  for (let t = 0; t < triangles.length / 3; t++) {
    const us = [0, 1, 2].map((c) => uv[2 * triangles[3 * t + c]] * tw - 0.5);
    const vs = [0, 1, 2].map((c) => uv[2 * triangles[3 * t + c] + 1] * th - 0.5);
    const x0 = clip(Math.floor(Math.min(...us)) - 2, 0, tw - 1);
    const x1 = clip(Math.floor(Math.max(...us)) + 3, 0, tw - 1);
    const y0 = clip(Math.floor(Math.min(...vs)) - 2, 0, th - 1);
    const y1 = clip(Math.floor(Math.max(...vs)) + 3, 0, th - 1);
    const at = (y, x) => area[y * (tw + 1) + x];
    out.push(at(y1 + 1, x1 + 1) - at(y0, x1 + 1) - at(y1 + 1, x0) + at(y0, x0) === 0);
  }
  return out;
}

/** The layer of `head.rigid` (null without accessories): {points (neutral, mm), triangles,
 * uv, alpha (texture-sized Uint8Array), box [x0, x1, y0, y1], full (box-sized: the texels
 * the mask's photo fills)}; `es0` in mm. */
export function rigidLayer(head, es0) {
  if (!head.rigid || head.rigid.size === 0) return null;
  const [tw, th] = head.textureSize;
  const [ox, oy] = head.imageOrigin;
  // rigid.py divides the float32 polygons by pixel_mm in float32, then adds the origin
  const pm = f32(head.pixelMm);
  const polygons = [...head.rigid.values()].map((p) => {
    const out = new Float64Array(p.length);
    for (let i = 0; i < p.length; i += 2) {
      out[i] = f32(p[i] / pm) + ox;
      out[i + 1] = oy - f32(p[i + 1] / pm);
    }
    return out;
  });
  let [minX, maxX, minY, maxY] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const p of polygons) {
    for (let i = 0; i < p.length; i += 2) {
      minX = Math.min(minX, p[i]); maxX = Math.max(maxX, p[i]);
      minY = Math.min(minY, p[i + 1]); maxY = Math.max(maxY, p[i + 1]);
    }
  }
  const x0 = clip(Math.floor(minX) - 1, 0, tw);
  const x1 = clip(Math.ceil(maxX) + 1, 0, tw);
  const y0 = clip(Math.floor(minY) - 1, 0, th);
  const y1 = clip(Math.ceil(maxY) + 1, 0, th);
  const bw = x1 - x0;
  const bh = y1 - y0;
  const cover = coverage(polygons, [x0, x1, y0, y1]);
  const alpha = new Uint8Array(tw * th);
  for (let y = 0; y < bh; y++) {
    for (let x = 0; x < bw; x++) alpha[(y0 + y) * tw + x0 + x] = rint(cover[y * bw + x] * 255);
  }
  // filled: fully covered texels whose eight neighbours are too
  const full = new Uint8Array(bw * bh);
  for (let y = 0; y < bh; y++) {
    for (let x = 0; x < bw; x++) {
      let all = true;
      for (let dy = -1; dy <= 1 && all; dy++) {
        for (let dx = -1; dx <= 1 && all; dx++) {
          const yy = y + dy;
          const xx = x + dx;
          all = yy >= 0 && yy < bh && xx >= 0 && xx < bw && cover[yy * bw + xx] === 1.0;
        }
      }
      full[y * bw + x] = all ? 1 : 0;
    }
  }
  // the overlay: the neutral mask's own triangles over the box
  const tri = head.triangles;
  const uv = head.uv;
  const over = [];
  for (let t = 0; t < tri.length / 3; t++) {
    const us = [0, 1, 2].map((c) => f32(uv[2 * tri[3 * t + c]] * tw));
    const vs = [0, 1, 2].map((c) => f32(uv[2 * tri[3 * t + c] + 1] * th));
    if (Math.max(...us) >= x0 && Math.min(...us) <= x1 && Math.max(...vs) >= y0
        && Math.min(...vs) <= y1) over.push(t);
  }
  const used = [...new Set(over.flatMap((t) => [tri[3 * t], tri[3 * t + 1], tri[3 * t + 2]]))]
    .sort((a, b) => a - b);
  const renumber = new Map(used.map((v, i) => [v, i]));
  const dz = (OFFSET * es0) / 64.0;
  const points = new Float64Array(3 * used.length);
  const luv = new Float32Array(2 * used.length);
  used.forEach((v, i) => {
    for (let a = 0; a < 3; a++) points[3 * i + a] = head.vertices[3 * v + a];
    points[3 * i + 2] += dz;
    luv[2 * i] = uv[2 * v];
    luv[2 * i + 1] = uv[2 * v + 1];
  });
  const all = Uint32Array.from(over.flatMap((t) => [0, 1, 2].map((c) => renumber.get(tri[3 * t + c]))));
  const hidden = transparent(all, luv, alpha, tw, th);
  const drawn = [];
  hidden.forEach((h, t) => { if (!h) drawn.push(all[3 * t], all[3 * t + 1], all[3 * t + 2]); });
  return { points, triangles: Uint32Array.from(drawn), uv: luv, alpha, box: [x0, x1, y0, y1],
    full };
}

/** The mask's photo under the accessories (rigid.py _fill_from_above): `rgb` (texture
 * size, RGB) with each fully covered texel ``k`` rows into a covered run of its column
 * taking the texel ``k`` rows above the run, smoothed over 3 texels along the row. Returns
 * the box's RGB bytes. */
export function filledPatch(layer, rgb, tw) {
  const [x0, x1, y0, y1] = layer.box;
  const bw = x1 - x0;
  const bh = y1 - y0;
  const src = (y, x, a) => rgb[3 * (y * tw + x) + a];
  const filled = new Float64Array(3 * bw * bh);
  for (let i = 0; i < bh; i++) {
    for (let j = 0; j < bw; j++) {
      for (let a = 0; a < 3; a++) filled[3 * (i * bw + j) + a] = src(y0 + i, x0 + j, a);
    }
  }
  for (let j = 0; j < bw; j++) {
    let start = -1;
    for (let i = 0; i < bh; i++) {
      if (!layer.full[i * bw + j]) {
        start = -1;
        continue;
      }
      if (start < 0) start = i;
      const row = Math.max(y0 + start - 1 - (i - start), 0);
      for (let a = 0; a < 3; a++) filled[3 * (i * bw + j) + a] = src(row, x0 + j, a);
    }
  }
  const out = new Uint8Array(3 * bw * bh);
  for (let i = 0; i < bh; i++) {
    for (let j = 0; j < bw; j++) {
      for (let a = 0; a < 3; a++) {
        const o = 3 * (i * bw + j) + a;
        if (!layer.full[i * bw + j]) {
          out[o] = src(y0 + i, x0 + j, a);
          continue;
        }
        const f = (jj) => filled[3 * (i * bw + clip(jj, 0, bw - 1)) + a];
        out[o] = clip(rint((f(j - 1) + f(j) + f(j + 1)) / 3.0), 0, 255);
      }
    }
  }
  return out;
}
