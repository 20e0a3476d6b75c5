// FAP frame → deformed and rotated meshes of the 2½-D head, the browser side of
// mpeg4fa/animation/animator.py (FaceAnimator.meshes). The server sends the head's animation
// rig (mpeg4fa/web/rig.py: control vertices, the linear FAP → control map, lid closure and
// pupils, RBF field memberships, mouth cavity, camera); the RBF influence matrices, the
// image-plane grid and the rotation weights are recomputed here with the Python decoder's
// arithmetic.

import { apply, influence } from "./rbf.js";

const NUM_FAPS = 68;
const MAX_BLEND = 63;
const MAX_INTENSITY = 63;

/** value / top clamped to 0..1: a decoded blend or intensity may pass 63 (64 at fap_quant
 * 8), the face takes the weight clamped, as fap/keyframes.py does. */
function weight(value, top) {
  return Math.min(Math.max(value / top, 0), 1);
}

/** numpy's rint (round half to even). */
function rint(x) {
  const f = Math.floor(x);
  const d = x - f;
  if (d > 0.5) return f + 1;
  if (d < 0.5) return f;
  return f % 2 === 0 ? f : f + 1;
}

/** sin and cos by the animator's fixed Taylor evaluation (same bits as the Python side). */
function sincos(x) {
  const twoPi = 6.283185307179586;
  // Python's round() is half-to-even, like rint
  x -= twoPi * rint(x / twoPi);
  const x2 = x * x;
  let s = x;
  let c = 1;
  let ts = x;
  let tc = 1;
  for (let k = 1; k < 16; k++) {
    ts = (-ts * x2) / ((2 * k) * (2 * k + 1));
    tc = (-tc * x2) / ((2 * k - 1) * (2 * k));
    s += ts;
    c += tc;
  }
  return [s, c];
}

/** R = Ry(yaw)·Rx(pitch)·Rz(roll) as 3×3 rows. */
function rotationMatrix(pitch, yaw, roll) {
  const [sp, cp] = sincos(pitch);
  const [sy, cy] = sincos(yaw);
  const [sr, cr] = sincos(roll);
  const rx = [[1, 0, 0], [0, cp, -sp], [0, sp, cp]];
  const ry = [[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]];
  const rz = [[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]];
  const mul = (a, b) => a.map((row) => [0, 1, 2].map((j) =>
    row[0] * b[0][j] + row[1] * b[1][j] + row[2] * b[2][j]));
  return mul(mul(ry, rx), rz);
}

const smooth = (t) => t * t * (3 - 2 * t);
const clip = (x, lo, hi) => Math.min(hi, Math.max(lo, x));

/** Grid of quads (a c b, then b c d per cell, like the animator) over nx × ny points. */
function gridTriangles(nx, ny) {
  const first = [];
  const second = [];
  for (let r = 0; r < ny - 1; r++) {
    for (let q = 0; q < nx - 1; q++) {
      const a = r * nx + q;
      const b = a + 1;
      const c = a + nx;
      const d = c + 1;
      first.push(a, c, b);
      second.push(b, c, d);
    }
  }
  return new Uint32Array(first.concat(second));
}

export class FaceAnimator {
  /** `head` from parseHeadModel, `rig` from /api/rig/NAME, `keyframes` {visemes,
   * expressions} from /api/fap-tables (fap/keyframes.py: 68 FAP values per viseme and per
   * expression at full intensity). */
  constructor(head, rig, keyframes) {
    this.head = head;
    this.rig = rig;
    this.keyframes = keyframes;
    const nv = head.vertices.length / 3;
    this.nv = nv;
    this.neutral = Float64Array.from(head.vertices);
    this.controls = Int32Array.from(rig.controls);
    this.linear = rig.linear;
    this.joint = head.neckJoint.map(Number);
    this.au = rig.angleUnit;
    const cav = rig.cavity;
    // the grid's points: row r, column c at (x[c], y[r], z[r·nx + c])
    const nx = cav.x.length;
    const ny = cav.y.length;
    this.cavityNeutral = new Float64Array(3 * nx * ny);
    for (let i = 0; i < nx * ny; i++) {
      this.cavityNeutral.set([cav.x[i % nx], cav.y[Math.floor(i / nx)], cav.z[i]], 3 * i);
    }
    this._setupCavityGrid(nx, ny);
    this.fields = rig.fields.map((f) => {
      const centres = new Float64Array(3 * f.controls.length);
      f.controls.forEach((ci, j) => {
        const v = this.controls[ci];
        for (let a = 0; a < 3; a++) centres[3 * j + a] = this.neutral[3 * v + a];
      });
      const cavity = f.cavity || [];
      const points = new Float64Array(3 * (f.targets.length + cavity.length));
      f.targets.forEach((v, i) => {
        for (let a = 0; a < 3; a++) points[3 * i + a] = this.neutral[3 * v + a];
      });
      cavity.forEach((k, i) => {
        for (let a = 0; a < 3; a++) {
          points[3 * (f.targets.length + i) + a] = this.cavityNeutral[3 * k + a];
        }
      });
      return { controls: Int32Array.from(f.controls), targets: Int32Array.from(f.targets),
        cavity: Int32Array.from(cavity), follow: f.follow, m: points.length / 3,
        n: f.controls.length,
        b: influence(centres, points) };
    });
    this._setupPlane();
    const w = (xyz) => {
      const n = xyz.length / 3;
      const out = new Int32Array(n);
      for (let i = 0; i < n; i++) out[i] = this._weight(xyz[3 * i], xyz[3 * i + 1]);
      return out;
    };
    this.wMask = w(this.neutral);
    this.wCavity = w(this.cavityNeutral);
    this.wPlane = w(this.planeNeutral);
  }

  _setupPlane() {
    const h = this.head;
    const [tw, th] = h.textureSize;
    const step = this.rig.plane.stepPx;
    const axis = (n) => {
      const out = [];
      for (let p = 0; p < n; p += step) out.push(p);
      if (out[out.length - 1] !== n) out.push(n);
      return out;
    };
    const xs = axis(tw);
    const ys = axis(th);
    const [ox, oy] = h.imageOrigin;
    const pts = [];
    const uv = [];
    for (const py of ys) {
      for (const px of xs) {
        pts.push((px - ox) * h.pixelMm, (oy - py) * h.pixelMm, h.planeZ);
        uv.push(px / tw, py / th);
      }
    }
    this.planeNeutral = Float64Array.from(pts);
    this.planeUv = Float32Array.from(uv);
    this.planeTriangles = gridTriangles(xs.length, ys.length);
  }

  /** Rotation weight level (0..steps) at a neutral x, y: the animator's _weights. */
  _weight(x, y) {
    const { steps, chinY, neckBottomY, neckHalf } = this.rig.weights;
    const span = chinY - neckBottomY;
    let neck = smooth(clip((y - neckBottomY) / span, 0, 1));
    const side = clip((Math.abs(x) - neckHalf) / neckHalf + 1.0, 0, 1);
    neck *= 1 - side * side * (3 - 2 * side);
    const headT = clip((y - (chinY - 0.25 * span)) / (0.25 * span), 0, 1);
    return rint(Math.max(neck, smooth(headT)) * steps);
  }

  /** 68 FAPU values of a decoded frame: FAP 1/2 through the key frames plus the masked
   * low-level values; `override` {select, intensity} replaces the frame's expression. */
  lowLevel(frame, override = null) {
    const v = new Float64Array(NUM_FAPS);
    if (!frame) return v;
    const kf = this.keyframes;
    if (frame.mask[0] && frame.viseme) {
      const [s1, s2, blend] = frame.viseme;
      const a = weight(blend, MAX_BLEND);
      for (let k = 0; k < NUM_FAPS; k++) {
        v[k] = a * kf.visemes[s1][k] + (1 - a) * kf.visemes[s2][k];
      }
    }
    let expr = frame.mask[1] && frame.expression ? frame.expression : null;
    if (override) expr = [override.select, override.intensity, 0, 0];
    if (expr) {
      const [e1, i1, e2, i2] = expr;
      for (let k = 0; k < NUM_FAPS; k++) {
        v[k] += weight(i1, MAX_INTENSITY) * kf.expressions[e1][k]
          + weight(i2, MAX_INTENSITY) * kf.expressions[e2][k];
      }
    }
    for (let k = 2; k < NUM_FAPS; k++) if (frame.mask[k]) v[k] += frame.values[k];
    return v;
  }

  /** (C×3) control displacements, mm. */
  controlDisplacements(values) {
    const out = new Float64Array(3 * this.controls.length);
    for (const [k, c, dx, dy, dz] of this.linear) {
      const x = values[k];
      if (x !== 0) {
        out[3 * c] += x * dx;
        out[3 * c + 1] += x * dy;
        out[3 * c + 2] += x * dz;
      }
    }
    // the two non-linear terms of FaceAnimator.control_displacements (mpeg4fa/animation/rig.py)
    for (const eye of this.rig.eyes) {
      // lid closure: past closure (s > 1, the lids overlap) the middle row stays on the
      // lid-to-lid segment, where the linear map would carry it on by (1 − s)·offset
      const s = (out[3 * eye.bottom + 1] - out[3 * eye.top + 1]) / eye.gap;
      if (s > 1) {
        eye.middle.forEach((c, i) => {
          for (let a = 0; a < 3; a++) out[3 * c + a] += (s - 1) * eye.middleOffset[3 * i + a];
        });
      }
      // the pupils turn with the eyeballs within the lid opening
      const [sy] = sincos(values[eye.yawFap] * this.au);
      const [sp] = sincos(values[eye.pitchFap] * this.au);
      const gap = Math.max(eye.topY + out[3 * eye.top + 1] - eye.bottomY
        - out[3 * eye.bottom + 1], 0);
      const limY = eye.gapFraction * gap;
      out[3 * eye.pupil] += clip(eye.radius * sy, -eye.limitX, eye.limitX);
      out[3 * eye.pupil + 1] += clip(-eye.radius * sp, -limY, limY);
    }
    return out;
  }

  _rotate(points, weights, values) {
    const angles = [values[47] * this.au, values[48] * this.au, values[49] * this.au];
    if (!angles.some((a) => a !== 0)) return points;
    const steps = this.rig.weights.steps;
    const [jx, jy, jz] = this.joint;
    const out = Float64Array.from(points);
    const mats = new Map();
    for (let i = 0; i < weights.length; i++) {
      const level = weights[i];
      if (level === 0) continue;
      let r = mats.get(level);
      if (!r) {
        const t = level / steps;
        r = rotationMatrix(angles[0] * t, angles[1] * t, angles[2] * t);
        mats.set(level, r);
      }
      const qx = points[3 * i] - jx;
      const qy = points[3 * i + 1] - jy;
      const qz = points[3 * i + 2] - jz;
      for (let a = 0; a < 3; a++) {
        const j = [jx, jy, jz][a];
        out[3 * i + a] = j + (qx * r[a][0] + qy * r[a][1] + qz * r[a][2]);
      }
    }
    return out;
  }

  /** {plane, cavity, mask}: Float32Array vertex positions (mm) for one frame. */
  meshes(frame, override = null) {
    const values = this.lowLevel(frame, override);
    const ctrl = this.controlDisplacements(values);
    const disp = new Float64Array(3 * this.nv);
    this.controls.forEach((v, c) => {
      for (let a = 0; a < 3; a++) disp[3 * v + a] = ctrl[3 * c + a];
    });
    const cavDisp = new Float64Array(this.cavityNeutral.length);
    for (const f of this.fields) {
      const d = new Float64Array(3 * f.n);
      f.controls.forEach((c, j) => {
        for (let a = 0; a < 3; a++) d[3 * j + a] = ctrl[3 * c + a];
      });
      const res = apply(f.b, f.m, f.n, d, new Float64Array(3 * f.m));
      const nt = f.targets.length;
      f.targets.forEach((v, i) => {
        for (let a = 0; a < 3; a++) disp[3 * v + a] = res[3 * i + a];
      });
      f.cavity.forEach((k, i) => {
        for (let a = 0; a < 3; a++) cavDisp[3 * k + a] = f.follow * res[3 * (nt + i) + a];
      });
    }
    const mask = new Float64Array(3 * this.nv);
    for (let i = 0; i < mask.length; i++) mask[i] = this.neutral[i] + disp[i];
    const cav = new Float64Array(this.cavityNeutral.length);
    for (let i = 0; i < cav.length; i++) cav[i] = this.cavityNeutral[i] + cavDisp[i];
    return {
      plane: Float32Array.from(this._rotate(this.planeNeutral, this.wPlane, values)),
      cavity: Float32Array.from(this._rotate(cav, this.wCavity, values)),
      mask: Float32Array.from(this._rotate(mask, this.wMask, values)),
    };
  }

  /** Triangles and uv of the cavity grid (nx columns, ny rows, row-major, rows going down),
   * as the animator's _setup_cavity makes them: the (a, c, b) triangles of every cell, then
   * the (b, c, d) ones (counter-clockwise seen from +z); u = (x − x0)/(x1 − x0) and
   * v = (yTop − y)/(yTop − yBottom) over the grid's corners. */
  _setupCavityGrid(nx, ny) {
    const cells = (nx - 1) * (ny - 1);
    const tris = new Uint32Array(6 * cells);
    let k = 0;
    for (const second of [false, true]) {
      for (let r = 0; r < ny - 1; r++) {
        for (let c = 0; c < nx - 1; c++) {
          const a = r * nx + c;
          const b = a + 1;
          const cc = a + nx;
          const d = cc + 1;
          tris.set(second ? [b, cc, d] : [a, cc, b], 3 * k++);
        }
      }
    }
    this.cavityTriangles = tris;
    const v = this.cavityNeutral;
    const n = nx * ny;
    const x0 = v[0];
    const x1 = v[3 * (nx - 1)];
    const yTop = v[1];
    const span = yTop - v[3 * (n - 1) + 1];
    this.cavityUv = new Float32Array(2 * n);
    for (let i = 0; i < n; i++) {
      this.cavityUv[2 * i] = (v[3 * i] - x0) / (x1 - x0);
      this.cavityUv[2 * i + 1] = (yTop - v[3 * i + 1]) / span;
    }
  }

  /** The procedural cavity texture (animator.py _cavity_texture) as opaque ImageData: a dark
   * mouth, darker towards the corners, with a row of upper and lower teeth between the rig's
   * texture v ranges. */
  cavityImage() {
    const size = 128;
    const [upper, lower] = this.rig.cavity.teeth;
    const bands = [[upper, [230, 222, 204], true], [lower, [205, 196, 178], false]];
    // the x-dependent factors, once per column
    const sx = new Float64Array(size);
    const gap = new Float64Array(size);
    for (let j = 0; j < size; j++) {
      const x = (j + 0.5) / size;
      sx[j] = Math.sin(Math.PI * x);
      const toothX = Math.abs(((x * 12) % 1.0) - 0.5) * 2.0;
      gap[j] = 1.0 - 0.22 * Math.min(Math.max((toothX - 0.75) / 0.25, 0), 1);
    }
    const rgba = new Uint8ClampedArray(size * size * 4);
    const put = (o, r, g, b) => {
      rgba[o] = Math.min(Math.max(rint(r), 0), 255);
      rgba[o + 1] = Math.min(Math.max(rint(g), 0), 255);
      rgba[o + 2] = Math.min(Math.max(rint(b), 0), 255);
      rgba[o + 3] = 255;
    };
    for (let i = 0; i < size; i++) {
      const y = (i + 0.5) / size;
      // the last band that holds this row wins (np.where in band order)
      let band = null;
      for (const b of bands) if (y >= b[0][0] && y < b[0][1]) band = b;
      for (let j = 0; j < size; j++) {
        const o = 4 * (i * size + j);
        if (band === null) {
          const shade = 0.35 + 0.65 * sx[j];
          put(o, 70 * shade, 24 * shade, 28 * shade);
          continue;
        }
        const [[top, bottom], colour, gumAtTop] = band;
        const t = Math.min(Math.max((y - top) / Math.max(bottom - top, 1e-6), 0), 1);
        const gum = gumAtTop ? 1 - t : t;
        const light = (0.6 + 0.4 * sx[j]) * gap[j] * (1.0 - 0.25 * gum ** 3);
        put(o, colour[0] * light, colour[1] * light, colour[2] * light);
      }
    }
    return new ImageData(rgba, size, size);
  }
}
