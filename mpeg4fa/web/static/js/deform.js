// FAP frame → deformed and rotated meshes of the 2½-D head, the browser side of
// mpeg4fa/animation/animator.py (FaceAnimator.meshes). The server sends the head's animation
// rig (mpeg4fa/web/rig.py: control vertices, the linear FAP → control map, lid closure and
// pupils, RBF field memberships, camera); the RBF influence matrices, the image-plane grid
// and the rotation weights are recomputed here with the Python decoder's arithmetic, the
// interior (mouth and eyeballs, interior.js) and the rigid accessories (rigid.js) are built
// from the head model and the portrait.

import { buildInterior, interiorAtlas, ATLAS_W } from "./interior.js";
import { apply, influence } from "./rbf.js";
import { filledPatch, rigidLayer } from "./rigid.js";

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

/** out (3N) += the sparse linear map `rows` ([fap, point, dx, dy, dz], mm per FAPU) of the
 * 68 FAP `values`; returns out. */
function addSparse(rows, values, out) {
  for (const [k, p, dx, dy, dz] of rows) {
    const x = values[k];
    if (x !== 0) {
      out[3 * p] += x * dx;
      out[3 * p + 1] += x * dy;
      out[3 * p + 2] += x * dz;
    }
  }
  return out;
}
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

/** What FaceAnimator._setup_controls, _setup_fields and _setup_cavity make from the head
 * model (rig.fields: the fields' feature-point labels and the lip region codes; rig.eyes:
 * the lid and middle-row vertices): the control table (sorted vertices), each eye's middle
 * row as control rows, the RBF fields {controls (rows), targets (vertices)}, the mask's
 * triangles without the eye openings and the closed-lip pairs. */
function controlTable(head, rig) {
  const fp = head.featurePoints;
  const labels = rig.fields;
  const isStatic = [];
  head.static.forEach((f, i) => { if (f) isStatic.push(i); });
  const lids = new Set(rig.eyes.flatMap((e) => [...e.middle, ...e.upper, ...e.lower]));
  const pointsOf = (names) => names.filter((p) => fp.has(p)).map((p) => fp.get(p));
  const sorted = (set) => Int32Array.from([...set]).sort();
  const controls = sorted(new Set([...isStatic, ...fp.values(), ...lids]));
  const row = new Map(Array.from(controls, (v, i) => [v, i]));
  const inner = new Set(pointsOf([...labels.innerUpper, ...labels.innerLower]));
  const face = new Set([...isStatic, ...fp.values(), ...lids].filter((v) => !inner.has(v)));
  const upper = new Set([...isStatic, ...pointsOf(labels.upper)]);
  const lower = new Set([...isStatic, ...pointsOf(labels.lower)]);
  const targets = [[], [], []];
  head.regions.forEach((g, v) => {
    if (row.has(v)) return;
    if (g === labels.upperLip) targets[1].push(v);
    else if (g === labels.lowerLip) targets[2].push(v);
    else targets[0].push(v);
  });
  const fields = [face, upper, lower].map((set, k) => ({
    controls: Array.from(sorted(set), (v) => row.get(v)), targets: targets[k] }));
  const middle = new Set(rig.eyes.flatMap((e) => e.middle));
  const tri = head.triangles;
  const kept = [];
  for (let t = 0; t < tri.length / 3; t++) {
    const abc = tri.subarray(3 * t, 3 * t + 3);
    if (!abc.some((v) => middle.has(v))) kept.push(...abc);
  }
  const v = head.vertices;
  const lip = (g) => Array.from(head.regions.keys()).filter((i) => head.regions[i] === g);
  const lo = lip(labels.lowerLip);
  const lipPairs = [];
  for (const u of lip(labels.upperLip)) {
    for (const l of lo) {
      if (v[3 * u] === v[3 * l] && v[3 * u + 1] === v[3 * l + 1] && v[3 * u + 2] === v[3 * l + 2]) {
        lipPairs.push([u, l]);
      }
    }
  }
  return { controls, middleRows: rig.eyes.map((e) => e.middle.map((m) => row.get(m))), fields,
    maskTriangles: Uint32Array.from(kept), lipPairs };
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
    const table = controlTable(head, rig);
    this.controls = table.controls;
    this.middleRows = table.middleRows;
    this.lipPairs = table.lipPairs;
    this.linear = rig.linear;
    this.joint = head.neckJoint.map(Number);
    this.au = rig.angleUnit;
    const cav = buildInterior(head, rig, this.controls);
    this.interior = cav;
    this.cavityNeutral = cav.points;
    this.cavityTriangles = cav.triangles;
    this.cavityUv = cav.uv;
    // the interior (mouth, eyeballs): sparse rows [fap, point, dx, dy, dz] (mm per FAPU),
    // and per eye the points that take its pupil's displacement
    this.cavityLinear = cav.linear;
    this.eyeballs = cav.eyeballs;
    // the mask without the eye openings: the eyeballs show there
    this.maskTriangles = table.maskTriangles;
    // rigid accessories (glasses): an overlay that only turns with the head
    const rigid = rigidLayer(head, rig.interior.es0);
    this.rigidLayer = rigid;
    this.rigidNeutral = rigid ? rigid.points : null;
    this.rigidTriangles = rigid ? rigid.triangles : null;
    this.rigidUv = rigid ? rigid.uv : null;
    this.fields = table.fields.map((f) => {
      const centres = new Float64Array(3 * f.controls.length);
      f.controls.forEach((ci, j) => {
        const v = this.controls[ci];
        for (let a = 0; a < 3; a++) centres[3 * j + a] = this.neutral[3 * v + a];
      });
      const points = new Float64Array(3 * f.targets.length);
      f.targets.forEach((v, i) => {
        for (let a = 0; a < 3; a++) points[3 * i + a] = this.neutral[3 * v + a];
      });
      return { controls: Int32Array.from(f.controls), targets: Int32Array.from(f.targets),
        m: f.targets.length, n: f.controls.length, b: influence(centres, points) };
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
    this.wRigid = rigid ? w(this.rigidNeutral) : null;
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
    const out = addSparse(this.linear, values, new Float64Array(3 * this.controls.length));
    // the two non-linear terms of FaceAnimator.control_displacements (mpeg4fa/animation/rig.py)
    this.rig.eyes.forEach((eye, e) => {
      // lid closure: past closure (s > 1, the lids overlap) the middle row stays on the
      // lid-to-lid segment, where the linear map would carry it on by (1 − s)·offset
      const s = (out[3 * eye.bottom + 1] - out[3 * eye.top + 1]) / eye.gap;
      if (s > 1) {
        this.middleRows[e].forEach((c, i) => {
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
    });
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

  /** {plane, cavity, mask, rigid}: Float32Array vertex positions (mm) for one frame (rigid:
   * null for a head without accessories). */
  meshes(frame, override = null) {
    const values = this.lowLevel(frame, override);
    const ctrl = this.controlDisplacements(values);
    const disp = new Float64Array(3 * this.nv);
    this.controls.forEach((v, c) => {
      for (let a = 0; a < 3; a++) disp[3 * v + a] = ctrl[3 * c + a];
    });
    for (const f of this.fields) {
      const d = new Float64Array(3 * f.n);
      f.controls.forEach((c, j) => {
        for (let a = 0; a < 3; a++) d[3 * j + a] = ctrl[3 * c + a];
      });
      const res = apply(f.b, f.m, f.n, d, new Float64Array(3 * f.m));
      f.targets.forEach((v, i) => {
        for (let a = 0; a < 3; a++) disp[3 * v + a] = res[3 * i + a];
      });
    }
    const cavDisp = addSparse(this.cavityLinear, values,
      new Float64Array(this.cavityNeutral.length));
    this.rig.eyes.forEach((eye, i) => {
      for (const p of this.eyeballs[i]) {
        for (let a = 0; a < 3; a++) cavDisp[3 * p + a] += ctrl[3 * eye.pupil + a];
      }
    });
    const mask = new Float64Array(3 * this.nv);
    for (let i = 0; i < mask.length; i++) mask[i] = this.neutral[i] + disp[i];
    // the closed lip line: pairs that meet are one point (FaceAnimator.deform)
    for (const [u, l] of this.lipPairs) {
      if (Math.abs(mask[3 * u + 1] - mask[3 * l + 1]) < this.rig.lipSeal) {
        for (let a = 0; a < 3; a++) {
          const m = 0.5 * (mask[3 * u + a] + mask[3 * l + a]);
          mask[3 * u + a] = m;
          mask[3 * l + a] = m;
        }
      }
    }
    const cav = new Float64Array(this.cavityNeutral.length);
    for (let i = 0; i < cav.length; i++) cav[i] = this.cavityNeutral[i] + cavDisp[i];
    return {
      plane: Float32Array.from(this._rotate(this.planeNeutral, this.wPlane, values)),
      cavity: Float32Array.from(this._rotate(cav, this.wCavity, values)),
      mask: Float32Array.from(this._rotate(mask, this.wMask, values)),
      rigid: this.rigidNeutral
        ? Float32Array.from(this._rotate(this.rigidNeutral, this.wRigid, values)) : null,
    };
  }

  /** The portrait's pixels at the head's texture size: {rgb, alpha} (Uint8Arrays) from the
   * texture and alpha-table images (ImageBitmap, canvas; a VRT-3 preview is scaled up to the
   * texture size as the Python decoder scales it); `alpha` null gives none. */
  portrait(photo, alpha) {
    const [w, h] = this.head.textureSize;
    const read = (img) => {
      const ctx = new OffscreenCanvas(w, h).getContext("2d", { willReadFrequently: true });
      ctx.drawImage(img, 0, 0, w, h);
      return ctx.getImageData(0, 0, w, h).data;
    };
    const px = read(photo);
    const rgb = new Uint8Array(3 * w * h);
    for (let i = 0; i < w * h; i++) for (let a = 0; a < 3; a++) rgb[3 * i + a] = px[4 * i + a];
    let a8 = null;
    if (alpha) {
      const pa = read(alpha);
      a8 = new Uint8Array(w * h);
      for (let i = 0; i < w * h; i++) a8[i] = pa[4 * i];
    }
    return { rgb, alpha: a8 };
  }

  /** The photo for the mask (ImageData of the texture size): the portrait's `rgb` with the
   * texels under the rigid accessories filled (rigid.js); null for a head without them
   * (the mask takes the photo itself). */
  maskPhoto(rgb) {
    const layer = this.rigidLayer;
    if (!layer) return null;
    const [w, h] = this.head.textureSize;
    const out = new Uint8ClampedArray(4 * w * h);
    for (let i = 0; i < w * h; i++) {
      for (let a = 0; a < 3; a++) out[4 * i + a] = rgb[3 * i + a];
      out[4 * i + 3] = 255;
    }
    const patch = filledPatch(layer, rgb, w);
    const [x0, x1, y0, y1] = layer.box;
    for (let y = y0; y < y1; y++) {
      for (let x = x0; x < x1; x++) {
        const o = 3 * ((y - y0) * (x1 - x0) + x - x0);
        for (let a = 0; a < 3; a++) out[4 * (y * w + x) + a] = patch[o + a];
      }
    }
    return new ImageData(out, w, h);
  }

  /** The rigid accessories' alpha table as ImageData of the texture's size (null: none). */
  rigidAlpha() {
    const layer = this.rigidLayer;
    if (!layer) return null;
    const [w, h] = this.head.textureSize;
    const rgba = new Uint8ClampedArray(4 * w * h);
    layer.alpha.forEach((v, i) => {
      rgba[4 * i] = v; rgba[4 * i + 1] = v; rgba[4 * i + 2] = v; rgba[4 * i + 3] = 255;
    });
    return new ImageData(rgba, w, h);
  }

  /** The interior's texture atlas (ImageData) from the portrait's `rgb` and `alpha`
   * (interior.js, as mpeg4fa/animation/interior.py makes it from the head's texture). */
  cavityImage(rgb, alpha) {
    const data = interiorAtlas(this.head, this.interior, rgb, alpha);
    return new ImageData(data, ATLAS_W, data.length / (4 * ATLAS_W));
  }
}
