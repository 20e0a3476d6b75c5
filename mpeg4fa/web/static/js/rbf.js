// Radial-basis-function interpolation with an affine term (the paper's eq. 7), the same
// construction as mpeg4fa/animation/rbf.py: φ(r) = exp(−r/64) (r in mm), the (n+4)×(n+4)
// system [Φ P; Pᵀ 0] LU-factorised once (partial pivoting), the influence matrix
// B = E·A⁻¹ (m × n) rounded to the same 2⁻³⁰ grid, and per frame the product B·D in the same
// summation order. Recomputed in the browser from the head model (nothing extra is sent).

export const PHI_RADIUS = 64;
const B_GRID = 2 ** 30;

const phi = (r) => Math.exp(-r / PHI_RADIUS);

function dist(a, ai, b, bi) {
  const dx = a[3 * ai] - b[3 * bi];
  const dy = a[3 * ai + 1] - b[3 * bi + 1];
  const dz = a[3 * ai + 2] - b[3 * bi + 2];
  return Math.sqrt(dx * dx + dy * dy + dz * dz);
}

/** LU factorisation with partial pivoting of the dense n×n row-major matrix `a` (in place). */
function luFactor(a, n) {
  const piv = new Int32Array(n);
  for (let k = 0; k < n; k++) {
    let p = k;
    let best = Math.abs(a[k * n + k]);
    for (let i = k + 1; i < n; i++) {
      const v = Math.abs(a[i * n + k]);
      if (v > best) { best = v; p = i; }
    }
    piv[k] = p;
    if (p !== k) {
      for (let j = 0; j < n; j++) {
        const t = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = t;
      }
    }
    const d = a[k * n + k];
    if (d === 0) throw new Error("RBF system is singular");
    for (let i = k + 1; i < n; i++) {
      const f = (a[i * n + k] /= d);
      if (f !== 0) for (let j = k + 1; j < n; j++) a[i * n + j] -= f * a[k * n + j];
    }
  }
  return piv;
}

function luSolve(lu, piv, n, b) {
  const x = Float64Array.from(b);
  for (let k = 0; k < n; k++) {
    const p = piv[k];
    if (p !== k) { const t = x[k]; x[k] = x[p]; x[p] = t; }
  }
  for (let i = 0; i < n; i++) {
    let s = x[i];
    for (let j = 0; j < i; j++) s -= lu[i * n + j] * x[j];
    x[i] = s;
  }
  for (let i = n - 1; i >= 0; i--) {
    let s = x[i];
    for (let j = i + 1; j < n; j++) s -= lu[i * n + j] * x[j];
    x[i] = s / lu[i * n + i];
  }
  return x;
}

/**
 * Influence matrix B (Float64Array, m×n row-major) with f(points) = B·values for values at
 * the n `centres` (Float64Array 3n) and the m `points` (Float32Array/Float64Array 3m).
 */
export function influence(centres, points) {
  const n = centres.length / 3;
  const m = points.length / 3;
  const size = n + 4;
  const a = new Float64Array(size * size);
  for (let i = 0; i < n; i++) {
    for (let j = 0; j < n; j++) a[i * size + j] = phi(dist(centres, i, centres, j));
    const p = [1, centres[3 * i], centres[3 * i + 1], centres[3 * i + 2]];
    for (let k = 0; k < 4; k++) {
      a[i * size + n + k] = p[k];
      a[(n + k) * size + i] = p[k];
    }
  }
  const lu = a;
  const piv = luFactor(lu, size);
  // The system matrix is symmetric, so row i of B is A⁻¹ applied to row i of E.
  const b = new Float64Array(m * n);
  const e = new Float64Array(size);
  for (let i = 0; i < m; i++) {
    for (let j = 0; j < n; j++) e[j] = phi(dist(points, i, centres, j));
    e[n] = 1;
    e[n + 1] = points[3 * i];
    e[n + 2] = points[3 * i + 1];
    e[n + 3] = points[3 * i + 2];
    const x = luSolve(lu, piv, size, e);
    for (let j = 0; j < n; j++) b[i * n + j] = Math.round(x[j] * B_GRID) / B_GRID;
  }
  return b;
}

/** out(m×3) += B(m×n)·values(n×3), summed in the Python kernel's order. */
export function apply(b, m, n, values, out) {
  for (let i = 0; i < m; i++) {
    let x = 0;
    let y = 0;
    let z = 0;
    for (let j = 0; j < n; j++) {
      const bij = b[i * n + j];
      if (bij !== 0) {
        x += bij * values[3 * j];
        y += bij * values[3 * j + 1];
        z += bij * values[3 * j + 2];
      }
    }
    out[3 * i] += x;
    out[3 * i + 1] += y;
    out[3 * i + 2] += z;
  }
  return out;
}
