// What the mask's openings show — the mouth interior and the eyeballs — built in the browser
// from the head model and the portrait, as mpeg4fa/animation/interior.py builds them (same
// parts, sizes, colours and arithmetic, in float64 and in the same order), so that the rig
// need not carry the interior's mesh, motion and texture atlas (~37 KB gzip, issue 21): the
// geometry and motion come from the head model and what deform.js sets up from it (ES0, the
// jaw and tongue FAPs' displacement directions, the lip corners' motion, the eye lids), the
// atlas from the portrait — its preview first, made again when the full images are in.

import { rint } from "./headmodel.js";

/** Rows of texels per part in the atlas, and its width (interior.py BAND, ATLAS_W). */
export const BAND = 32;
export const ATLAS_W = 128;
/** 0-based FAP indices: jaw (3, 14, 15), tongue tip (43, 44, 45), tongue body (46). */
export const JAW_FAPS = [2, 13, 14];
export const TIP_FAPS = [42, 43, 44];
export const BODY_FAPS = [45];
const UPPER_TEETH = [0.0, 0.17, 0.31, 0.43, 0.55, 0.66, 0.77, 0.87, 1.0];
const LOWER_TEETH = [0.0, 0.12, 0.24, 0.37, 0.50, 0.63, 0.76, 0.88, 1.0];
const IVORY = [0.95, 0.91, 0.80];
const LUMA = [0.299, 0.587, 0.114];

const clip = (x, lo, hi) => Math.min(hi, Math.max(lo, x));
const smooth = (t) => {
  const c = clip(t, 0, 1);
  return c * c * (3 - 2 * c);
};
/** numpy's linspace: start + i·step, the last exactly stop. */
function linspace(start, stop, n) {
  const step = (stop - start) / (n - 1);
  const out = new Float64Array(n);
  for (let i = 0; i < n; i++) out[i] = i * step + start;
  out[n - 1] = stop;
  return out;
}
/** The curtain behind the mouth (interior.py Curtain, CURTAIN_DEPTH, CURTAIN_RING): its ring
 * 20 units of ES0/64 behind the lips, 0.3 of the rim's height above or below the opening's
 * middle row further out (under the lips). */
const CURTAIN_DEPTH = 20.0;
const CURTAIN_RING = 0.3;

/** The curtain of a mask with `triangles` (the drawn ones, a flat index array into its `nv`
 * vertices): the loop of
 * its boundary edges through vertex `start` (feature point 2.2), walked towards its
 * neighbour of smaller id (interior.py build_curtain). {rim, depth, triangles, uv}. */
export function buildCurtain(triangles, nv, start, es0, atlasHeight) {
  const count = new Map();
  for (let t = 0; t < triangles.length; t += 3) {
    for (const [p, q] of [[0, 1], [1, 2], [2, 0]]) {
      const a = triangles[t + p];
      const b = triangles[t + q];
      const key = Math.min(a, b) * nv + Math.max(a, b);
      count.set(key, (count.get(key) || 0) + 1);
    }
  }
  const nbrs = new Map();
  for (const [key, c] of count) {
    if (c !== 1) continue;
    const a = Math.floor(key / nv);
    const b = key % nv;
    if (!nbrs.has(a)) nbrs.set(a, []);
    if (!nbrs.has(b)) nbrs.set(b, []);
    nbrs.get(a).push(b);
    nbrs.get(b).push(a);
  }
  const two = (q) => {
    const n = nbrs.get(q);
    if (!n || n.length !== 2) throw new Error(`the mask's mouth opening is not a simple loop at vertex ${q}`);
    return n;
  };
  const rim = [start, Math.min(...two(start))];
  while (rim.length <= nbrs.size) {
    const [a, b] = two(rim[rim.length - 1]);
    const next = a === rim[rim.length - 2] ? b : a;
    if (next === start) break;
    rim.push(next);
  }
  const n = rim.length;
  const tris = [];
  for (let i = 0; i < n; i++) tris.push(i, (i + 1) % n, n + i);
  for (let i = 0; i < n; i++) tris.push((i + 1) % n, n + (i + 1) % n, n + i);
  for (let i = 0; i < n; i++) tris.push(n + i, n + (i + 1) % n, 2 * n);
  // the back wall's band along its middle row: lit side (texel column 1), throat (middle)
  const row = (1 + 0.5 * (BAND - 2)) / atlasHeight;
  const uv = [];
  for (let i = 0; i < 2 * n; i++) uv.push(1.0 / ATLAS_W, row);
  uv.push(0.5, row);
  return { rim: Int32Array.from(rim), depth: CURTAIN_DEPTH * es0 / 64.0,
    triangles: Uint32Array.from(tris), uv: Float32Array.from(uv) };
}

/** The curtain's 2R + 1 points (flat, mm) for the deformed mask vertices `mask` (flat). */
export function curtainPoints(curtain, mask) {
  const { rim, depth } = curtain;
  const n = rim.length;
  const centre = [0, 1, 2].map((a) => {
    let sum = 0;
    for (const q of rim) sum += mask[3 * q + a];
    return sum / n;
  });
  const out = new Float64Array(3 * (2 * n + 1));
  rim.forEach((q, i) => {
    for (let a = 0; a < 3; a++) out[3 * i + a] = mask[3 * q + a];
    out[3 * (n + i)] = mask[3 * q];
    out[3 * (n + i) + 1] = mask[3 * q + 1] + CURTAIN_RING * (mask[3 * q + 1] - centre[1]);
    out[3 * (n + i) + 2] = mask[3 * q + 2] - depth;
  });
  out[6 * n] = centre[0];
  out[6 * n + 1] = centre[1];
  out[6 * n + 2] = centre[2] - depth;
  return out;
}
/** numpy's median of a list of numbers. */
function median(xs) {
  const s = Float64Array.from(xs).sort();
  const n = s.length;
  return n % 2 ? s[(n - 1) / 2] : (s[n / 2 - 1] + s[n / 2]) / 2;
}
/** numpy's linear percentile (q in 0..100) of a sorted Float64Array. */
function percentileSorted(s, q) {
  const idx = (q / 100) * (s.length - 1);
  const lo = Math.floor(idx);
  const hi = Math.min(lo + 1, s.length - 1);
  const t = idx - lo;
  const d = s[hi] - s[lo];
  return t >= 0.5 ? s[hi] - d * (1 - t) : s[lo] + d * t;
}
/** Per-channel median of RGB triples. */
const median3 = (rgbs) => [0, 1, 2].map((a) => median(rgbs.map((c) => c[a])));
const luma = (c) => c[0] * LUMA[0] + c[1] * LUMA[1] + c[2] * LUMA[2];
const mix = (a, b, t) => [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]),
  a[2] + t * (b[2] - a[2])];
const scale = (c, k) => [c[0] * k, c[1] * k, c[2] * k];

/** numpy's interp(x, xp, fp) with xp increasing. */
function interp(x, xp, fp) {
  const n = xp.length;
  if (x < xp[0]) return fp[0];
  if (x > xp[n - 1]) return fp[n - 1];
  let j = 0;
  while (j + 1 < n && xp[j + 1] <= x) j++;
  if (j === n - 1 || xp[j] === x) return fp[j];
  return ((fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])) * (x - xp[j]) + fp[j];
}

/** The photo (RGB Uint8 array of the texture's size) as a bilinear sampler at photo pixel
 * positions (pixel centres +0.5): interior.py _texel. */
function texelSampler(rgb, w, h) {
  return (px, py) => {
    const x = clip(px - 0.5, 0, w - 1.001);
    const y = clip(py - 0.5, 0, h - 1.001);
    const x0 = Math.floor(x);
    const y0 = Math.floor(y);
    const fx = x - x0;
    const fy = y - y0;
    const o00 = 3 * (y0 * w + x0);
    const o10 = o00 + 3 * w;
    const out = [0, 0, 0];
    for (let a = 0; a < 3; a++) {
      out[a] = (1 - fy) * ((1 - fx) * rgb[o00 + a] + fx * rgb[o00 + 3 + a])
        + fy * ((1 - fx) * rgb[o10 + a] + fx * rgb[o10 + 3 + a]);
    }
    return out;
  };
}

function modelToPx(head, x, y) {
  const [ox, oy] = head.imageOrigin;
  return [x / head.pixelMm + ox, oy - y / head.pixelMm];
}

/** The neutral mask's depth at x, y (mm) on its own triangles (the lowest mask depth
 * outside it): FaceAnimator._setup_cavity's surface. */
function surfaceOf(head) {
  const v = head.vertices;
  const tri = head.triangles;
  const nt = tri.length / 3;
  const t = new Float64Array(10 * nt); // ax ay az bx by bz cx cy cz det
  let floor = Infinity;
  for (let i = 0; i < v.length / 3; i++) floor = Math.min(floor, v[3 * i + 2]);
  for (let k = 0; k < nt; k++) {
    for (let c = 0; c < 3; c++) {
      for (let a = 0; a < 3; a++) t[10 * k + 3 * c + a] = v[3 * tri[3 * k + c] + a];
    }
    const o = 10 * k;
    t[o + 9] = (t[o + 3] - t[o]) * (t[o + 7] - t[o + 1]) - (t[o + 6] - t[o]) * (t[o + 4] - t[o + 1]);
  }
  return (x, y) => {
    for (let k = 0; k < nt; k++) {
      const o = 10 * k;
      const det = t[o + 9];
      if (det === 0) continue;
      const dx = x - t[o];
      const dy = y - t[o + 1];
      const l1 = (dx * (t[o + 7] - t[o + 1]) - (t[o + 6] - t[o]) * dy) / det;
      const l2 = ((t[o + 3] - t[o]) * dy - dx * (t[o + 4] - t[o + 1])) / det;
      if (l1 >= -1e-9 && l2 >= -1e-9 && l1 + l2 <= 1 + 1e-9) {
        return t[o + 2] + l1 * (t[o + 5] - t[o + 2]) + l2 * (t[o + 8] - t[o + 2]);
      }
    }
    return floor;
  };
}

/** A part: (ny, nx) points from columns `xs` and rows `ys(x)` (ny values per column). */
function grid(xs, ys, z) {
  const ny = ys(xs[0]).length;
  const nx = xs.length;
  const pts = new Float64Array(3 * nx * ny);
  const cols = Array.from(xs, (x) => ys(x));
  for (let r = 0; r < ny; r++) {
    for (let q = 0; q < nx; q++) {
      const o = 3 * (r * nx + q);
      pts[o] = xs[q];
      pts[o + 1] = cols[q][r];
      pts[o + 2] = z(xs[q], cols[q][r]);
    }
  }
  return { nx, ny, points: pts };
}

/** The interior's geometry and motion (interior.py build_interior without the colours):
 * `rig` = {es0 (mm), fm (68 × [dx, dy, dz], mm per FAPU), linear (sparse rows [fap, row,
 * dx, dy, dz] of the control table `controls`: the lip corners' x motion), eyes (per eye its
 * `upper`, `lower` and `corners` vertices and `gap`)}. Returns {points, triangles, uv, linear: sparse rows [fap, point,
 * dx, dy, dz], eyeballs, bands (what the atlas needs per part)}. */
export function buildInterior(head, rig) {
  const v = head.vertices;
  const fp = head.featurePoints;
  const P = (label, a) => v[3 * fp.get(label) + a];
  const s = rig.es0 / 64.0;
  const surface = surfaceOf(head);
  const right = P("8.4", 0);
  const left = P("8.3", 0);
  const cx = 0.5 * (left + right);
  const hw = 0.5 * (left - right);
  const slit = P("2.2", 1);
  const behind = (depth, recede = 0) => (gx, gy) => {
    const u = (gx - cx) / hw;
    // and behind the skin a smile slides in front of it (CORNER_REACH 1.25)
    const front = Math.min(surface(gx, slit), surface(gx, gy),
      surface(cx + 1.25 * (gx - cx), gy));
    return front - depth * s - recede * s * u * u;
  };
  const across = (span, n) => linspace(-span, span, n).map((u) => cx + u * hw);
  const sq = (x) => ((x - cx) / hw) * ((x - cx) / hw);
  const parts = [];
  // the back wall: three rows on the skull, four on the jaw
  let xs = linspace(-1.0, 1.0, 9).map((u) => cx + u * (hw + 9.0 * s));
  const wallRows = [7.0, 3.5, 0.0, 0.0, -4.0, -9.0, -15.0].map((k) => slit + s * k);
  const wall = grid(xs, () => wallRows, behind(11.0, 6.0));
  wall.jaw = (r) => (r >= 3 ? 1 : 0);
  wall.band = { kind: "wall", split: [3.0 / 6.0 - 0.08, 3.0 / 6.0 + 0.08] };
  parts.push(wall);
  xs = across(0.92, 13);
  const upper = grid(xs, (x) => [slit + 3.0 * s, slit - 0.6 * s + 0.5 * s * sq(x),
    slit - 1.6 * s + 0.9 * s * sq(x)], behind(2.2, 2.5));
  upper.jaw = () => 0;
  upper.band = { kind: "teeth", bounds: UPPER_TEETH, gumAtTop: true, span: 0.92, dim: 1 };
  parts.push(upper);
  xs = across(0.85, 13);
  const lower = grid(xs, (x) => [slit + 1.0 * s + 0.4 * s * sq(x),
    slit - 2.0 * s + 0.4 * s * sq(x), slit - 9.0 * s], behind(3.4, 2.5));
  lower.jaw = () => 1;
  lower.band = { kind: "teeth", bounds: LOWER_TEETH, gumAtTop: false, span: 0.85, dim: 0.9 };
  parts.push(lower);
  // tongue: on the jaw behind the lower teeth
  xs = across(0.8, 11);
  const tu = Array.from(xs, (x) => (x - cx) / (0.8 * hw));
  const top = tu.map((u) => slit + 1.0 * s + s * (1.2 * (1 - u * u) - 1.0 * u * u));
  const fractions = [0.0, 0.25, 0.55, 1.0];
  const bottom = slit - 9.0 * s;
  const tongue = grid(xs, (x) => {
    const t0 = top[xs.indexOf(x)];
    return fractions.map((f) => t0 - f * (t0 - bottom));
  }, behind(5.0, 2.0));
  tongue.jaw = () => 1;
  tongue.tip = (r, q) => Math.exp(-((tu[q] / 0.5) * (tu[q] / 0.5))) * (1.0 - fractions[r]) ** 1.5;
  tongue.body = (r) => 1.0 - fractions[r];
  tongue.band = { kind: "tongue" };
  parts.push(tongue);
  // eyeballs: from corner to corner, from below the lower lid to well above the upper one
  for (const eye of rig.eyes) {
    const gap = eye.gap;
    const xy = (ids) => ids.map((id) => [v[3 * id], v[3 * id + 1]]);
    const up = xy([...eye.upper, ...eye.corners]);
    const lo = xy([...eye.lower, ...eye.corners]);
    const all = [...up, ...lo];
    // EYEBALL_CORNER_MARGIN: the ball reaches 0.4 lid gaps beyond the corners
    const x0 = Math.min(...all.map((p) => p[0])) - 0.4 * gap;
    const x1 = Math.max(...all.map((p) => p[0])) + 0.4 * gap;
    const y0 = Math.min(...lo.map((p) => p[1])) - 0.5 * gap;
    const y1 = Math.max(...up.map((p) => p[1])) + 0.7 * gap;
    const mid = Math.floor(eye.upper.length / 2);
    const pupil = [0, 1].map((a) => 0.5 * (v[3 * eye.upper[mid] + a] + v[3 * eye.lower[mid] + a]));
    const ex = 0.5 * (x0 + x1);
    const ey = 0.5 * (y0 + y1);
    const hx = 0.5 * (x1 - x0);
    const hy = 0.5 * (y1 - y0);
    const rows = linspace(y1, y0, 6);
    const ball = grid(linspace(x0, x1, 7), () => rows, (gx, gy) => {
      const rx = (gx - ex) / hx;
      const ry = (gy - ey) / hy;
      return surface(gx, gy) - s * (1.2 + 5.0 * (ry * ry) + 3.0 * rx ** 8);
    });
    ball.jaw = () => 0;
    ball.eye = true;
    ball.band = { kind: "eye", box: [x0, x1, y0, y1], up, lo, pupil, gap };
    parts.push(ball);
  }
  // the lip corners' x motion (mm per FAPU, control rows of 2.4 and 2.5)
  const ctrlOf = (label) => rig.controls.indexOf(fp.get(label));
  const corners = [new Float64Array(68), new Float64Array(68)];
  ["2.4", "2.5"].forEach((label, j) => {
    const c = ctrlOf(label);
    for (const [k, ci, dx] of rig.linear) if (ci === c) corners[j][k] = dx;
  });
  const edge = 1.0 + (9.0 * s) / hw;
  const fm = rig.fm;
  // per FAP: which weight moves with it (0 jaw, 1 tongue tip, 2 tongue body, -1 none) and
  // whether it moves a lip corner
  const group = Array.from({ length: 68 }, (_, k) => [JAW_FAPS, TIP_FAPS, BODY_FAPS]
    .findIndex((faps) => faps.includes(k)));
  const moving = group.map((g, k) => g >= 0 || corners[0][k] !== 0 || corners[1][k] !== 0);
  const points = [];
  const triangles = [];
  const uv = [];
  const linear = [];
  const eyeballs = [];
  const height = BAND * parts.length;
  let start = 0;
  parts.forEach((part, b) => {
    const { nx, ny } = part;
    for (let r = 0; r < ny - 1; r++) {
      for (let q = 0; q < nx - 1; q++) {
        const a = start + r * nx + q;
        triangles.push(a, a + nx, a + 1);
      }
    }
    for (let r = 0; r < ny - 1; r++) {
      for (let q = 0; q < nx - 1; q++) {
        const a = start + r * nx + q;
        triangles.push(a + 1, a + nx, a + nx + 1);
      }
    }
    const gu = linspace(0, 1, nx);
    const gv = linspace(0, 1, ny);
    const ball = [];
    for (let r = 0; r < ny; r++) {
      for (let q = 0; q < nx; q++) {
        const i = r * nx + q;
        const p = start + i;
        points.push(part.points[3 * i], part.points[3 * i + 1], part.points[3 * i + 2]);
        uv.push((1 + gu[q] * (ATLAS_W - 2)) / ATLAS_W, (b * BAND + 1 + gv[r] * (BAND - 2)) / height);
        if (part.eye) ball.push(p);
        // the motion: jaw, tongue tip and body weights times their FAPs' directions; the
        // mouth parts follow the lip corners by their fraction of the half-width
        const w = [part.jaw(r, q), part.tip ? part.tip(r, q) : 0, part.body ? part.body(r, q) : 0];
        let u = 0;
        if (b < 4) {
          const ux = (part.points[3 * i] - cx) / hw;
          u = clip(ux, -1, 1) * clip((edge - Math.abs(ux)) / (edge - 1.0), 0, 1);
        }
        for (let k = 0; k < 68; k++) {
          if (!moving[k]) continue;
          const g = group[k];
          const d = g >= 0 ? [w[g] * fm[k][0], w[g] * fm[k][1], w[g] * fm[k][2]] : [0, 0, 0];
          if (b < 4) d[0] += Math.max(u, 0.0) * corners[0][k] + Math.max(-u, 0.0) * corners[1][k];
          if (d[0] !== 0 || d[1] !== 0 || d[2] !== 0) linear.push([k, p, d[0], d[1], d[2]]);
        }
      }
    }
    if (part.eye) eyeballs.push(Int32Array.from(ball));
    start += nx * ny;
  });
  linear.sort((x, y) => x[0] - y[0] || x[1] - y[1]);
  return { points: Float64Array.from(points), triangles: Uint32Array.from(triangles),
    uv: Float32Array.from(uv), linear, eyeballs, bands: parts.map((p) => p.band) };
}

/** Lip colour, skin and white of the portrait (interior.py palette): `rgb` the texture's
 * pixels (RGB, w × h), `alpha` its alpha table (w × h, or null). */
export function palette(head, rgb, alpha) {
  const [w, h] = head.textureSize;
  const texel = texelSampler(rgb, w, h);
  const v = head.vertices;
  const fp = head.featurePoints;
  const at = (label) => [v[3 * fp.get(label)], v[3 * fp.get(label) + 1]];
  const around = (points) => {
    const samples = [];
    for (const [x, y] of points) {
      const [px, py] = modelToPx(head, x, y);
      for (const dx of [-1, 0, 1]) for (const dy of [-1, 0, 1]) samples.push(texel(px + dx, py + dy));
    }
    return median3(samples);
  };
  const pairs = [["8.1", "2.2"], ["8.2", "2.3"], ["8.5", "2.6"], ["8.6", "2.7"], ["8.7", "2.8"],
    ["8.8", "2.9"]].filter(([o, i]) => fp.has(o) && fp.has(i));
  const lip = around(pairs.map(([o, i]) => [0, 1].map((a) => (at(o)[a] + at(i)[a]) / 2)));
  const cheeks = ["5.1", "5.2", "2.10"].filter((p) => fp.has(p));
  const skin = around((cheeks.length ? cheeks : ["2.1"]).map(at));
  // the person's unsaturated texels (typed arrays: the photo has ~10⁵ of them)
  const grey = new Uint8Array(3 * w * h);
  let n = 0;
  for (let i = 0; i < w * h; i++) {
    if (alpha && alpha[i] !== 255) continue;
    const r = rgb[3 * i];
    const g = rgb[3 * i + 1];
    const b = rgb[3 * i + 2];
    const hi = Math.max(r, g, b);
    if (hi - Math.min(r, g, b) < 0.2 * Math.max(hi, 1.0)) {
      grey[3 * n] = r; grey[3 * n + 1] = g; grey[3 * n + 2] = b;
      n++;
    }
  }
  let white;
  if (n >= 50) {
    const l = new Float64Array(n);
    for (let i = 0; i < n; i++) {
      l[i] = grey[3 * i] * LUMA[0] + grey[3 * i + 1] * LUMA[1] + grey[3 * i + 2] * LUMA[2];
    }
    const cut = percentileSorted(Float64Array.from(l).sort(), 99.9);
    const top = [];
    for (let i = 0; i < n; i++) if (l[i] >= cut) top.push(grey.subarray(3 * i, 3 * i + 3));
    white = median3(top);
  } else {
    white = skin.map((c) => 0.4 * c + 0.6 * 255.0);
  }
  return { lip, skin, white };
}

const atlasU = (q) => ((q + 0.5) / ATLAS_W) * 2 - 1;
const atlasT = (r) => (r + 0.5) / BAND;

function teethTexel(band, q, r, tooth, gum, dark) {
  const u = atlasU(q);
  const t = band.gumAtTop ? atlasT(r) : 1.0 - atlasT(r);
  const a = Math.abs(u);
  const b = band.bounds;
  let k = 0;
  while (k + 1 < b.length && b[k + 1] <= a) k++;
  k = clip(k, 0, b.length - 2);
  const p = (a - b[k]) / (b[k + 1] - b[k]);
  const edge = Math.abs(2 * p - 1);
  const shade = 1.0 - 0.04 * ((k * 7) % 3);
  let col = mix(scale(tooth, shade), dark, 0.16 * edge ** 3);
  const gumLine = 0.2 + 0.12 * (edge * edge);
  col = mix(col, gum, smooth((gumLine - t) / 0.06));
  col = mix(col, scale(col, 0.9), smooth((t - 0.85) / 0.15));
  return mix(col, dark, 0.75 * smooth((a * band.span - 0.35) / 0.65));
}

function tongueTexel(q, r, lip, dark) {
  const u = atlasU(q);
  const t = atlasT(r);
  const tongue = [12.0, 4.0, 8.0].map((k, a) => clip(lip[a] * 1.08 + k, 0, 255));
  let col = mix(tongue, scale(tongue, 0.82), Math.exp(-((u / 0.05) * (u / 0.05))) * 0.6);
  const lit = Math.exp(-((u / 0.4) * (u / 0.4)) - ((t - 0.1) / 0.12) * ((t - 0.1) / 0.12));
  col = mix(col, tongue.map((c) => Math.min(c * 1.12, 255)), lit);
  return mix(col, dark, smooth((Math.abs(u) - 0.3) / 0.7) * 0.8 + 0.2 * smooth(t));
}

/** One eyeball's band (interior.py _eye_band): the photo inside the neutral opening, an
 * iris and the sclera outside it. */
function eyeBand(head, band, texel, colours) {
  const [x0, x1, y0, y1] = band.box;
  const { up: upper, lo: lower, pupil, gap } = band;
  const byX = (pts) => [...pts].sort((p, q) => p[0] - q[0]);
  const us = byX(upper);
  const ls = byX(lower);
  const [usx, usy, lsx, lsy] = [us, us, ls, ls].map((pts, i) => pts.map((p) => p[i % 2]));
  const px = head.pixelMm;
  const ux = upper.map((p) => p[0]);
  const uMin = Math.min(...ux);
  const uMax = Math.max(...ux);
  const rIris = 0.65 * gap;
  const cells = [];
  for (let r = 0; r < BAND; r++) {
    const gy = y1 - ((r + 0.5) / BAND) * (y1 - y0);
    for (let q = 0; q < ATLAS_W; q++) {
      const gx = x0 + ((q + 0.5) / ATLAS_W) * (x1 - x0);
      const photo = texel(...modelToPx(head, gx, gy));
      const up = interp(gx, usx, usy);
      const lo = interp(gx, lsx, lsy);
      let inside = smooth((Math.min(up - gy, gy - lo) + 1.5 * px) / px);
      if (!(gx > uMin && gx < uMax)) inside = 0;
      const rr = Math.hypot(gx - pupil[0], gy - pupil[1]);
      cells.push({ gx, gy, photo, inside, r: rr, opening: rr < 0.5 * rIris && gy < up && gy > lo });
    }
  }
  const open = cells.filter((c) => c.opening);
  const iris = open.length ? median3(open.map((c) => c.photo)) : scale(colours.lip, 0.3);
  const around = cells.filter((c) => c.inside === 0 && c.r > rIris).map((c) => c.photo);
  let skin = colours.skin;
  if (around.length) {
    const l = around.map(luma);
    const m = median(l);
    skin = median3(around.filter((c, i) => l[i] >= m));
  }
  const sclera = [0, 1, 2].map((a) => 0.3 * skin[a] + 0.65 * colours.white[a]);
  const half = 0.5 * (x1 - x0);
  return cells.map((c) => {
    const d = (c.gx - 0.5 * (x0 + x1)) / half;
    let shade = 1.0 - 0.2 * (d * d);
    shade -= 0.15 * smooth((c.gy - (pupil[1] + 0.5 * gap)) / (0.6 * gap));
    let col = scale(sclera, shade);
    col = mix(col, iris, smooth((rIris - c.r) / (0.15 * rIris)));
    col = mix(col, scale(iris, 0.45), smooth((0.4 * rIris - c.r) / (0.1 * rIris)));
    return mix(col, c.photo, c.inside);
  });
}


/** The interior's texture atlas (ATLAS_W × BAND·parts, RGBA bytes) from the portrait `rgb`
 * (texture size) and its `alpha` table: interior.py's bands, rounded as its atlas. */
export function interiorAtlas(head, interior, rgb, alpha) {
  const [w, h] = head.textureSize;
  const colours = palette(head, rgb, alpha);
  const texel = texelSampler(rgb, w, h);
  const { lip, skin, white } = colours;
  const dark = scale(lip, 0.35);
  const throat = scale(lip, 0.06);
  const tooth = [0, 1, 2].map((a) => ((0.88 * white[a]) * IVORY[a]) * 0.9 + 0.1 * skin[a]);
  const gum = scale(lip, 0.85);
  const wall = scale(lip, 0.42);
  const out = new Uint8ClampedArray(4 * ATLAS_W * BAND * interior.bands.length);
  interior.bands.forEach((band, b) => {
    let texels;
    if (band.kind === "eye") texels = eyeBand(head, band, texel, colours);
    else {
      texels = [];
      for (let r = 0; r < BAND; r++) {
        for (let q = 0; q < ATLAS_W; q++) {
          if (band.kind === "wall") {
            const mid = 0.5 * (band.split[0] + band.split[1]);
            const rr = Math.hypot(atlasU(q) / 0.8, (atlasT(r) - mid) / 0.45);
            texels.push(mix(throat, wall, smooth(rr)));
          } else if (band.kind === "teeth") {
            texels.push(teethTexel(band, q, r, scale(tooth, band.dim), gum, dark));
          } else {
            texels.push(tongueTexel(q, r, lip, dark));
          }
        }
      }
    }
    texels.forEach((c, i) => {
      const o = 4 * (b * BAND * ATLAS_W + i);
      for (let a = 0; a < 3; a++) out[o + a] = clip(rint(c[a]), 0, 255);
      out[o + 3] = 255;
    });
  });
  return out;
}
