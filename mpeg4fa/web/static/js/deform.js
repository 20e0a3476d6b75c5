// FAP frame → deformed and rotated meshes of the 2½-D head, the browser side of
// mpeg4fa/animation/animator.py (FaceAnimator.meshes). The server sends the head's animation
// rig (mpeg4fa/web/rig.py: the eyes' lid and middle-row vertices, the camera) and, with the
// page, the animator's head-independent tables; everything else — FAPU, the linear FAP →
// control map, the lid rule and pupils, the RBF fields and influence matrices, the
// image-plane grid, the rotation weights — is rebuilt here with the Python decoder's
// arithmetic, the interior (mouth and eyeballs, interior.js) and the rigid accessories
// (rigid.js) from the head model and the portrait.

import { rint } from "./headmodel.js";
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
/** The skirt's depth (mm) at x, y for the rim segments `seg` (ax, ay, bx, by in mm each),
 * falling over `inner` mm inside the rim and `outer` mm outside:
 * mpeg4fa.animation.skirt.rim_lift, the same operations in the same order. */
function rimLift(x, y, seg, height, inner, outer) {
  let dist = Infinity;
  let inside = false;
  for (let k = 0; k < seg.length; k += 4) {
    const [ax, ay, bx, by] = [seg[k], seg[k + 1], seg[k + 2], seg[k + 3]];
    const dx = bx - ax;
    const dy = by - ay;
    const t = Math.min(Math.max(((x - ax) * dx + (y - ay) * dy) / Math.max(dx * dx + dy * dy,
      1e-12), 0), 1);
    const ex = x - (ax + t * dx);
    const ey = y - (ay + t * dy);
    dist = Math.min(dist, Math.sqrt(ex * ex + ey * ey));
    if ((ay > y) !== (by > y) && x < ax + (y - ay) * dx / dy) inside = !inside;
  }
  const t = Math.min(dist / (inside ? inner : outer), 1);
  return height * (1 - t * t * (3 - 2 * t));
}

/** The skirt's field tabulated every `step` mm over the rim's bounding box grown by the
 * outer width: mpeg4fa.animation.skirt.lift_field. */
function liftField(seg, A) {
  const step = A.skirtGridMm;
  if (!seg.length) return { x0: 0, y0: 0, step, nx: 2, ny: 2, values: new Float64Array(4) };
  let [minX, minY, maxX, maxY] = [Infinity, Infinity, -Infinity, -Infinity];
  for (let k = 0; k < seg.length; k += 2) {
    minX = Math.min(minX, seg[k]); maxX = Math.max(maxX, seg[k]);
    minY = Math.min(minY, seg[k + 1]); maxY = Math.max(maxY, seg[k + 1]);
  }
  const x0 = Math.floor(minX) - A.skirtOuterMm;
  const y0 = Math.floor(minY) - A.skirtOuterMm;
  const nx = Math.ceil((maxX + A.skirtOuterMm - x0) / step) + 1;
  const ny = Math.ceil((maxY + A.skirtOuterMm - y0) / step) + 1;
  const values = new Float64Array(nx * ny);
  for (let j = 0; j < ny; j++) {
    for (let i = 0; i < nx; i++) {
      values[j * nx + i] = rimLift(x0 + step * i, y0 + step * j, seg, A.skirtHeightMm,
        A.skirtInnerMm, A.skirtOuterMm);
    }
  }
  return { x0, y0, step, nx, ny, values };
}

/** A copy of the (N×3) `points` raised by the field where they are (bilinear, 0 outside
 * the table): mpeg4fa.animation.skirt.LiftField.at, FaceAnimator._lifted. */
function lifted(points, f) {
  const out = Float64Array.from(points);
  const v = f.values;
  for (let p = 0; p < out.length; p += 3) {
    const gx = (out[p] - f.x0) / f.step;
    const gy = (out[p + 1] - f.y0) / f.step;
    if (!(gx >= 0 && gx <= f.nx - 1 && gy >= 0 && gy <= f.ny - 1)) continue;
    const i = Math.min(Math.max(Math.floor(gx), 0), f.nx - 2);
    const j = Math.min(Math.max(Math.floor(gy), 0), f.ny - 2);
    const fx = gx - i;
    const fy = gy - j;
    const r0 = j * f.nx + i;
    const r1 = r0 + f.nx;
    out[p + 2] += (v[r0] * (1 - fx) + v[r0 + 1] * fx) * (1 - fy)
      + (v[r1] * (1 - fx) + v[r1 + 1] * fx) * fy;
  }
  return out;
}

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

/** What FaceAnimator's set-up makes from the head model (`A` the animator tables of
 * /api/fap-tables, mpeg4fa/web/rig.py animator_tables; `rig.eyes` each eye's lid, middle-row
 * and corner vertices): the FAPU and the FAP displacement table (Fapu), the control table
 * (sorted vertices) and its linear FAP map (_setup_linear_map, as sparse rows [fap, row,
 * dx, dy, dz], mm per FAPU), the eyes (_setup_eyes, _setup_controls), the RBF fields
 * {controls (rows), targets (vertices)} (_setup_fields), the mask's triangles without the
 * eye openings and the closed-lip pairs (_setup_cavity), the rotation-weight numbers. */
function setup(head, rig, A) {
  const fp = head.featurePoints;
  const v = head.vertices;
  const P = (label, a) => v[3 * fp.get(label) + a];
  // FAPU (mpeg4fa/fdp/fapu.py): neutral-face distances / 1024
  const dist = { IRISD: P("3.1", 1) - P("3.3", 1), ES: P("3.5", 0) - P("3.6", 0),
    ENS: P("3.5", 1) - P("9.15", 1), MNS: P("9.15", 1) - P("2.2", 1),
    MW: P("8.3", 0) - P("8.4", 0) };
  const fm = A.faps.map((f) => (f.axis && f.unit
    ? f.axis.map((x) => x * (dist[f.unit] / A.fapuDivisor)) : [0, 0, 0]));
  const isStatic = [];
  head.static.forEach((f, i) => { if (f) isStatic.push(i); });
  const lids = new Set(rig.eyes.flatMap((e) => [...e.middle, ...e.upper, ...e.lower]));
  const pointsOf = (names) => names.filter((p) => fp.has(p)).map((p) => fp.get(p));
  const sorted = (set) => Int32Array.from([...set]).sort();
  const controls = sorted(new Set([...isStatic, ...fp.values(), ...lids]));
  const row = new Map(Array.from(controls, (c, i) => [c, i]));
  const nc = controls.length;
  // the linear map: each FAP on its feature point, the jaw ride, the derived points
  const m = new Float64Array(nc * 3 * 68);
  const at = (c, a, k) => (3 * c + a) * 68 + k;
  A.faps.forEach((f, k) => {
    if (f.featurePoint && f.axis && fp.has(f.featurePoint)) {
      const c = row.get(fp.get(f.featurePoint));
      for (let a = 0; a < 3; a++) m[at(c, a, k)] += fm[k][a];
    }
  });
  for (const [label, frac] of Object.entries(A.jawRide)) {
    if (!fp.has(label)) continue;
    const c = row.get(fp.get(label));
    for (const k of A.jawFaps) for (let a = 0; a < 3; a++) m[at(c, a, k)] += frac * fm[k][a];
  }
  for (const [label, sources] of Object.entries(A.derived)) {
    if (!fp.has(label)) continue;
    const src = sources.filter((q) => fp.has(q)).map((q) => row.get(fp.get(q)));
    const c = row.get(fp.get(label));
    for (let i = 0; i < 3 * 68; i++) {
      let sum = 0;
      for (const q of src) sum += m[q * 3 * 68 + i];
      m[c * 3 * 68 + i] = sum / src.length;
    }
  }
  const linear = [];
  for (let k = 0; k < 68; k++) {
    for (let c = 0; c < nc; c++) {
      const d = [0, 1, 2].map((a) => m[at(c, a, k)]);
      if (d.some((x) => x !== 0)) linear.push([k, c, ...d]);
    }
  }
  // the eyes: gap, lid blend, spans and the middle row's place between the lids
  const es0 = dist.ES;
  const xyz = (i) => [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
  const eyes = rig.eyes.map((e, side) => {
    const names = A.eyes[side];
    const top = fp.get(names.top);
    const bottom = fp.get(names.bottom);
    const gap = v[3 * top + 1] - v[3 * bottom + 1];
    const col = e.middle.map((mid, i) => {
      const up = xyz(e.upper[i]);
      const lo = xyz(e.lower[i]);
      const gapI = up[1] - lo[1];
      const middleAt = (v[3 * mid + 1] - lo[1]) / gapI;
      const blend = Math.min(Math.max(2.0 * (1.0 - gapI / gap), 0.0), 1.0);
      const span = [0, 1, 2].map((a) => lo[a] - up[a]);
      const onSegment = [0, 1, 2].map((a) => lo[a] + middleAt * (up[a] - lo[a]));
      const offset = [0, 1, 2].map((a) => v[3 * mid + a] - onSegment[a]);
      return { up, lo, neutral: xyz(mid), middleAt, blend, span, offset,
        upper: row.get(e.upper[i]), lower: row.get(e.lower[i]), middle: row.get(mid) };
    });
    const [c0, c1] = names.corners.map((q) => fp.get(q));
    return { pupil: row.get(fp.get(names.pupil)), top: row.get(top), bottom: row.get(bottom),
      gap, columns: col, halfWidth: Math.abs(v[3 * c0] - v[3 * c1]) / 2,
      yawFap: names.yawFap, pitchFap: names.pitchFap,
      upper: e.upper, lower: e.lower, corners: e.corners };
  });
  // the RBF fields
  const inner = new Set(pointsOf([...A.innerUpper, ...A.innerLower]));
  const face = new Set([...isStatic, ...fp.values(), ...lids].filter((q) => !inner.has(q)));
  const upperF = new Set([...isStatic, ...pointsOf(A.upperField)]);
  const lowerF = new Set([...isStatic, ...pointsOf(A.lowerField)]);
  const targets = [[], [], []];
  head.regions.forEach((g, q) => {
    if (row.has(q)) return;
    if (g === A.regions.upperLip) targets[1].push(q);
    else if (g === A.regions.lowerLip) targets[2].push(q);
    else targets[0].push(q);
  });
  const fields = [face, upperF, lowerF].map((set, k) => ({
    controls: Array.from(sorted(set), (q) => row.get(q)), targets: targets[k] }));
  // the mask without the eye openings (triangles with a middle-row vertex)
  const middle = new Set(rig.eyes.flatMap((e) => e.middle));
  const tri = head.triangles;
  const kept = [];
  for (let t = 0; t < tri.length / 3; t++) {
    const abc = tri.subarray(3 * t, 3 * t + 3);
    if (!abc.some((q) => middle.has(q))) kept.push(...abc);
  }
  // the mask's rim (mpeg4fa.animation.feather.rim_edges): the edges of one drawn triangle
  // only with both ends on z = 0, in numpy's unique order (smaller vertex first, sorted)
  const nv = v.length / 3;
  const edgeCount = new Map();
  for (let t = 0; t < kept.length; t += 3) {
    for (let e = 0; e < 3; e++) {
      const a = kept[t + e];
      const b = kept[t + ((e + 1) % 3)];
      const key = Math.min(a, b) * nv + Math.max(a, b);
      edgeCount.set(key, (edgeCount.get(key) || 0) + 1);
    }
  }
  const rim = [];
  for (const [key, count] of edgeCount) {
    const a = Math.floor(key / nv);
    const b = key % nv;
    if (count === 1 && v[3 * a + 2] === 0 && v[3 * b + 2] === 0) rim.push([a, b]);
  }
  rim.sort((p, q) => p[0] - q[0] || p[1] - q[1]);
  // the closed lip line: upper- and lower-lip vertices at one place
  const region = (g) => Array.from(head.regions.keys()).filter((i) => head.regions[i] === g);
  const lo = region(A.regions.lowerLip);
  const lipPairs = [];
  for (const u of region(A.regions.upperLip)) {
    for (const l of lo) {
      if (v[3 * u] === v[3 * l] && v[3 * u + 1] === v[3 * l + 1] && v[3 * u + 2] === v[3 * l + 2]) {
        lipPairs.push([u, l]);
      }
    }
  }
  // the rotation weights' numbers (FaceAnimator._setup_rotation_weights)
  let neckBottomY = Infinity;
  for (let i = 0; i < v.length / 3; i++) neckBottomY = Math.min(neckBottomY, v[3 * i + 1]);
  const neck = region(A.regions.neck);
  const weights = { steps: A.weightSteps, fall: A.neckFall, chinY: P("2.1", 1), neckBottomY,
    neckHalf: neck.length ? Math.max(...neck.map((i) => Math.abs(v[3 * i]))) : 40.0 };
  return { es0, fm, controls, linear, eyes, fields, maskTriangles: Uint32Array.from(kept),
    maskRim: rim, rimXy: Float64Array.from(rim.flatMap(([a, b]) => [v[3 * a], v[3 * a + 1],
      v[3 * b], v[3 * b + 1]])), lipPairs, weights, radius: A.eyeballRadiusEs * es0 };
}

export class FaceAnimator {
  /** `head` from parseHeadModel, `rig` from /api/rig/NAME, `tables` from /api/fap-tables:
   * its `keyframes` {visemes, expressions} (fap/keyframes.py: 68 FAP values per viseme and
   * per expression at full intensity) and `animator` (mpeg4fa/web/rig.py animator_tables). */
  constructor(head, rig, tables) {
    this.head = head;
    this.rig = rig;
    this.keyframes = tables.keyframes;
    const A = tables.animator;
    this.A = A;
    const nv = head.vertices.length / 3;
    this.nv = nv;
    this.neutral = Float64Array.from(head.vertices);
    const s = setup(head, rig, A);
    this.controls = s.controls;
    this.eyes = s.eyes;
    this.lipPairs = s.lipPairs;
    this.linear = s.linear;
    this.weights = s.weights;
    this.radius = s.radius;
    this.joint = head.neckJoint.map(Number);
    this.au = A.angleUnit;
    const cav = buildInterior(head, { es0: s.es0, fm: s.fm, linear: s.linear,
      controls: s.controls, eyes: s.eyes });
    this.interior = cav;
    this.cavityNeutral = cav.points;
    this.cavityTriangles = cav.triangles;
    this.cavityUv = cav.uv;
    // the interior (mouth, eyeballs): sparse rows [fap, point, dx, dy, dz] (mm per FAPU),
    // and per eye the points that take its pupil's displacement
    this.cavityLinear = cav.linear;
    this.eyeballs = cav.eyeballs;
    // the mask without the eye openings: the eyeballs show there
    this.maskTriangles = s.maskTriangles;
    // its rim ([a, b] vertex pairs), from which it fades into the image plane (maskAlpha)
    this.maskRim = s.maskRim;
    // the skirt (mpeg4fa/animation/skirt.py): one static depth added to every point drawn
    this.rimXy = s.rimXy;
    this.liftField = liftField(this.rimXy, A);
    // rigid accessories (glasses): an overlay that only turns with the head
    const rigid = rigidLayer(head, s.es0);
    this.rigidLayer = rigid;
    this.rigidNeutral = rigid ? rigid.points : null;
    this.rigidTriangles = rigid ? rigid.triangles : null;
    this.rigidUv = rigid ? rigid.uv : null;
    this.rigidLifted = rigid ? lifted(rigid.points, this.liftField) : null;
    this.fields = s.fields.map((f) => {
      const centres = new Float64Array(3 * f.controls.length);
      f.controls.forEach((ci, j) => {
        const q = this.controls[ci];
        for (let a = 0; a < 3; a++) centres[3 * j + a] = this.neutral[3 * q + a];
      });
      const points = new Float64Array(3 * f.targets.length);
      f.targets.forEach((q, i) => {
        for (let a = 0; a < 3; a++) points[3 * i + a] = this.neutral[3 * q + a];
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
    const step = this.A.planeStepPx;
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
        const x = (px - ox) * h.pixelMm;
        const y = (oy - py) * h.pixelMm;
        // the plane's skirt: a wider fall inside the rim (FaceAnimator._setup_plane)
        pts.push(x, y, h.planeZ + rimLift(x, y, this.rimXy, this.A.skirtHeightMm,
          this.A.skirtPlaneInnerMm, this.A.skirtOuterMm));
        uv.push(px / tw, py / th);
      }
    }
    this.planeNeutral = Float64Array.from(pts);
    this.planeUv = Float32Array.from(uv);
    this.planeTriangles = gridTriangles(xs.length, ys.length);
  }

  /** Rotation weight level (0..steps) at a neutral x, y: the animator's _weights. */
  _weight(x, y) {
    const { steps, fall, chinY, neckBottomY, neckHalf } = this.weights;
    const span = chinY - neckBottomY;
    let neck = smooth(clip((y - neckBottomY) / span, 0, 1));
    const side = clip((Math.abs(x) - neckHalf) / neckHalf + 1.0, 0, 1);
    neck *= 1 - side * side * (3 - 2 * side);
    const headT = clip((y - (chinY - 0.25 * span)) / (0.25 * span), 0, 1);
    // under the jaw the head's weight falls over NECK_FALL of the neck (no fold when nodding)
    const fallT = clip((y - (chinY - fall * span)) / (fall * span), 0, 1);
    const fallX = clip((Math.abs(x) - neckHalf) / neckHalf, 0, 1);
    const under = smooth(fallT) * (1 - fallX * fallX * (3 - 2 * fallX));
    return rint(Math.max(Math.max(neck, smooth(headT)), under) * steps);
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

  /** (C×3) control displacements, mm: FaceAnimator.control_displacements — the linear map,
   * then per eye the lid rule (each column closes by its share τ of the lids' closed
   * fractions, the middle row keeps its place between the lids) and the pupil. */
  controlDisplacements(values) {
    const out = addSparse(this.linear, values, new Float64Array(3 * this.controls.length));
    const L = this.A;
    for (const eye of this.eyes) {
      const fu = -out[3 * eye.top + 1] / eye.gap;
      const fl = out[3 * eye.bottom + 1] / eye.gap;
      const half = 0.5 * (fu + fl);
      const moves = eye.columns.map((c) => {
        const tu = fu * (1 - c.blend) + c.blend * half;
        const tl = fl * (1 - c.blend) + c.blend * half;
        return { c, tu, tl, du: c.span.map((x) => tu * x), dl: c.span.map((x) => -tl * x) };
      });
      for (const { c, du, dl } of moves) {
        for (let a = 0; a < 3; a++) {
          out[3 * c.upper + a] = du[a];
          out[3 * c.lower + a] = dl[a];
        }
      }
      for (const { c, tu, tl, du, dl } of moves) {
        const stillOpen = Math.max(1.0 - tu - tl, 0.0);
        for (let a = 0; a < 3; a++) {
          const top = c.up[a] + du[a];
          const bot = c.lo[a] + dl[a];
          out[3 * c.middle + a] = bot + c.middleAt * (top - bot) + stillOpen * c.offset[a]
            - c.neutral[a];
        }
      }
      // the pupils turn with the eyeballs within the lid opening
      const [sy] = sincos(values[eye.yawFap] * this.au);
      const [sp] = sincos(values[eye.pitchFap] * this.au);
      const gap = Math.max(eye.gap + out[3 * eye.top + 1] - out[3 * eye.bottom + 1], 0.0);
      const limit = L.pupilLimitX * eye.halfWidth;
      out[3 * eye.pupil] += clip(this.radius * sy, -limit, limit);
      out[3 * eye.pupil + 1] += clip(-this.radius * sp, -L.pupilLimitY * gap, L.pupilLimitY * gap);
    }
    return out;
  }

  _rotate(points, weights, values) {
    const angles = [values[47] * this.au, values[48] * this.au, values[49] * this.au];
    if (!angles.some((a) => a !== 0)) return points;
    const steps = this.weights.steps;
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
    this.eyes.forEach((eye, i) => {
      for (const p of this.eyeballs[i]) {
        for (let a = 0; a < 3; a++) cavDisp[3 * p + a] += ctrl[3 * eye.pupil + a];
      }
    });
    const mask = new Float64Array(3 * this.nv);
    for (let i = 0; i < mask.length; i++) mask[i] = this.neutral[i] + disp[i];
    // the closed lip line: pairs that meet are one point (FaceAnimator.deform)
    for (const [u, l] of this.lipPairs) {
      if (Math.abs(mask[3 * u + 1] - mask[3 * l + 1]) < this.A.lipSeal) {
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
      // the skirt's depth where the deformed points are (FaceAnimator.meshes)
      cavity: Float32Array.from(this._rotate(lifted(cav, this.liftField), this.wCavity, values)),
      mask: Float32Array.from(this._rotate(lifted(mask, this.liftField), this.wMask, values)),
      rigid: this.rigidNeutral
        ? Float32Array.from(this._rotate(this.rigidLifted, this.wRigid, values)) : null,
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

  /** The mask's rim as segments in texels: x0, y0, x1, y1 of each rim edge's ends
   * (mpeg4fa.animation.feather.rim_feather). */
  maskSegments() {
    const [tw, th] = this.head.textureSize;
    const uv = this.head.uv;
    return Float64Array.from(this.maskRim.flatMap(([a, b]) => [uv[2 * a] * tw,
      uv[2 * a + 1] * th, uv[2 * b] * tw, uv[2 * b + 1] * th]));
  }

  /** The mask's alpha table as ImageData of the texture's size (null: the mask has no
   * rim): 255·s(d / width), s the smoothstep of t clipped to 0..1, d the distance of a
   * texel centre to the nearest rim segment, width the tables' featherMm in texels
   * (mpeg4fa.animation.feather.feather_alpha, rim_feather). */
  maskAlpha() {
    if (!this.maskRim.length) return null;
    const [width, height] = this.head.textureSize;
    const w = this.A.featherMm / this.head.pixelMm;
    const dist = new Float64Array(width * height).fill(w);
    const s = this.maskSegments();
    for (let k = 0; k < s.length; k += 4) {
      const [ax, ay, bx, by] = [s[k], s[k + 1], s[k + 2], s[k + 3]];
      const dx = bx - ax;
      const dy = by - ay;
      const len2 = Math.max(dx * dx + dy * dy, 1e-12);
      const y1 = Math.min(Math.ceil(Math.max(ay, by) + w), height);
      const x1 = Math.min(Math.ceil(Math.max(ax, bx) + w), width);
      for (let y = Math.max(Math.floor(Math.min(ay, by) - w), 0); y < y1; y++) {
        for (let x = Math.max(Math.floor(Math.min(ax, bx) - w), 0); x < x1; x++) {
          const px = x + 0.5;
          const py = y + 0.5;
          const t = Math.min(Math.max(((px - ax) * dx + (py - ay) * dy) / len2, 0), 1);
          const d = Math.hypot(px - (ax + t * dx), py - (ay + t * dy));
          if (d < dist[y * width + x]) dist[y * width + x] = d;
        }
      }
    }
    const rgba = new Uint8ClampedArray(width * height * 4);
    for (let i = 0; i < width * height; i++) {
      const t = dist[i] / w;
      const v = rint(255 * t * t * (3 - 2 * t));
      rgba[4 * i] = v; rgba[4 * i + 1] = v; rgba[4 * i + 2] = v; rgba[4 * i + 3] = 255;
    }
    return new ImageData(rgba, width, height);
  }

  /** The interior's texture atlas (ImageData) from the portrait's `rgb` and `alpha`
   * (interior.js, as mpeg4fa/animation/interior.py makes it from the head's texture). */
  cavityImage(rgb, alpha) {
    const data = interiorAtlas(this.head, this.interior, rgb, alpha);
    return new ImageData(data, ATLAS_W, data.length / (4 * ATLAS_W));
  }
}
