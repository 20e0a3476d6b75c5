// The DCT face coder of the FBA stream (coding_type 1, the *mpeg4fa DCT profile*): a
// JavaScript port of mpeg4fa/fap/dct/codec.py (segment bit syntax), model.py (segments →
// frames) and transform.py (the normative integer inverse). Syntax and rules:
// docs/formats/fap-dct.md. The browser tests check that it decodes every DCT golden stream
// to the Python decoder's values.
//
// The Huffman code lengths and the inverse's integer basis are not copied here: they come
// from the server with the FAP tables (`/api/fap-tables`, key `dct`, generated from
// mpeg4fa/fap/dct/tables.py and transform.py).

import { FbaError } from "./fba.js";

const NUM_FAPS = 68;
const ZERO_RUN_LIMIT = 22; // facts §3.7, the stuffing filter every segment bit passes
const CLOSING_RUN = ZERO_RUN_LIMIT - 1; // §4: a segment ending in ≥ 21 zeros gets a closing 1
const MAX_DELTA_ZEROS = 4; // §4.1: frames are < 16, an event delta has ≤ 4 leading zeros
// §4.1: widths of the categorical states (select1, select2, flags...)
const VISEME_STATE_BITS = [4, 4, 1];
const EXPRESSION_STATE_BITS = [3, 3, 1, 1];
// Columns of the states in a frame's viseme [select1, select2, blend, def] and expression
// [select1, intensity1, select2, intensity2, init_face, def] arrays (fap/dct/model.py).
const VISEME_STATE_COLUMNS = [0, 1, 3];
const EXPRESSION_STATE_COLUMNS = [0, 2, 4, 5];
// §4.1 change types, numbered as the 2-bit codes 00, 01 and the 3-bit codes 100..111 read
const SWAP = 0;
const COLLAPSE = 1;
const SET_SELECT2 = 2;
const PUSH = 3;
const SHIFT = 4;

/**
 * A canonical prefix code from its symbols and code lengths (§7: shorter codes first, ties in
 * table order, each codeword the previous one plus one, shifted left when the length grows).
 */
class CanonicalCode {
  constructor({ name, symbols, lengths }) {
    this.name = name;
    const order = symbols.map((_, i) => i)
      .sort((a, b) => lengths[a] - lengths[b] || a - b);
    this.ordered = order.map((i) => symbols[i]);
    const maxLength = Math.max(...lengths);
    // per length n: first codeword of length n, rank of its symbol in `ordered`, count
    this.first = Array.from({ length: maxLength + 1 }, () => [0, 0, 0]);
    let code = 0;
    let prev = lengths[order[0]];
    order.forEach((i, rank) => {
      const n = lengths[i];
      code *= 2 ** (n - prev);
      prev = n;
      const f = this.first[n];
      if (f[2] === 0) {
        f[0] = code;
        f[1] = rank;
      }
      f[2]++;
      code++;
    });
  }

  /** The next symbol, reading one bit at a time; null if no codeword matches. */
  decode(readBit) {
    let code = 0;
    for (let n = 1; n < this.first.length; n++) {
      code = code * 2 + readBit();
      const [start, rank, count] = this.first[n];
      if (count && code >= start && code < start + count) return this.ordered[rank + code - start];
    }
    return null;
  }
}

/** How many 0 bits end the data just before `pos` (at most the stuffing limit), §4. */
function zerosBefore(reader, pos) {
  let n = 0;
  while (n < ZERO_RUN_LIMIT && n < pos && reader.bit(pos - 1 - n) === 0) n++;
  return n;
}

/** The stuffed bit input of one segment (§4): its zero run starts with the zeros before it;
 * every failure is an FbaError naming the bit offset and the segment's first frame. */
class SegmentInput {
  constructor(reader, frame) {
    this.reader = reader;
    this.frame = frame;
    this.zerorun = zerosBefore(reader, reader.pos);
  }

  get pos() {
    return this.reader.pos;
  }

  fail(message, at = this.pos) {
    return new FbaError(`DCT segment: ${message}`, { bitOffset: at, frame: this.frame });
  }

  raw() {
    const r = this.reader;
    if (r.pos >= r.nbits) throw this.fail("data ends inside a DCT segment");
    return r.bit(r.pos++);
  }

  bit() {
    let b = this.raw();
    if (this.zerorun === ZERO_RUN_LIMIT) {
      if (b === 0) throw this.fail("marker-bit stuffing error (0 after 22 zeros)", this.pos - 1);
      b = this.raw();
      this.zerorun = b === 0 ? 1 : 0;
    } else {
      this.zerorun = b ? 0 : this.zerorun + 1;
    }
    return b;
  }

  get(nbits) {
    let v = 0;
    for (let i = 0; i < nbits; i++) v = v * 2 + this.bit();
    return v;
  }

  symbol(code) {
    const at = this.pos;
    const sym = code.decode(() => this.bit());
    if (sym === null) throw this.fail(`no ${code.name} code matches`, at);
    return sym;
  }

  /** sized(v), §4.2: an INTRA_DC size category c, then c bits (JPEG's rule for v < 0). */
  sized(intraDc) {
    const cat = this.symbol(intraDc);
    const mantissa = this.get(cat);
    if (cat === 0 || mantissa >= 2 ** (cat - 1)) return mantissa;
    return mantissa - 2 ** cat + 1;
  }
}

/** The tracks of a mask (§1): viseme_blend, the two expression intensities, then every
 * masked low-level FAP 3..68 ascending; each with where its values go in a frame (`key`,
 * `column`, see VISEME_STATE_COLUMNS) and its DC step index (`fap`: 0-based FAP or -1). */
function trackList(mask) {
  const tracks = [];
  if (mask[0]) tracks.push({ name: "viseme_blend", fap: -1, key: "viseme", column: 2 });
  if (mask[1]) {
    tracks.push({ name: "expression_intensity1", fap: -1, key: "expression", column: 1 });
    tracks.push({ name: "expression_intensity2", fap: -1, key: "expression", column: 3 });
  }
  for (let i = 2; i < NUM_FAPS; i++) {
    if (mask[i]) tracks.push({ name: `fap${i + 1}`, fap: i, key: "values", column: i });
  }
  return tracks;
}

/**
 * Decoder of the DCT face data, fed by FbaDecoder plane by plane (§2): an intra plane starts
 * an intra segment, the first P plane after a segment's frames carries the next (inter)
 * segment, and every plane hands out one frame of the current segment.
 * `tables` is the `dct` object of /api/fap-tables, `qp` the 68 QP values.
 */
export class DctDecoder {
  constructor(tables, qp) {
    this.intraDc = new CanonicalCode(tables.intraDc);
    this.dcDiff = new CanonicalCode(tables.dcDiff);
    this.ac = new CanonicalCode(tables.ac);
    this.endOfBlock = tables.endOfBlock;
    this.escape = tables.escape;
    this.escapeRunBits = tables.escapeRunBits;
    this.length = tables.segmentLength;
    this.acCount = tables.segmentLength - 1;
    this.acDivisor = tables.acDivisor;
    this.basis = tables.intBasis;
    this.denom = tables.acDivisor * 2 ** tables.basisBits;
    // §4.2: levels and DC differences are limited to 15 size categories
    this.maxLevel = 2 ** (tables.intraDc.symbols.length - 1) - 1;
    this.codableMax = Int32Array.from(tables.codableMax);
    this.maxBlend = tables.maxBlend;
    this.maxIntensity = tables.maxIntensity;
    this.visemeLimits = [tables.numVisemes, tables.numVisemes, 2];
    this.expressionLimits = [tables.numExpressions, tables.numExpressions, 2, 2];
    this.qp = qp;
    this.mask = null;
    this.context = null;
    this.pending = [];
  }

  /** The face of an intra plane: a new intra segment (frames of a segment cut short, after
   * damage, are dropped). */
  intra(reader, mask, fapQuant, frame) {
    this.mask = mask.slice();
    this.tracks = trackList(mask);
    // §1: s = fap_quant, or 1 when it is 0; DC step QP[i]·s for FAP i, s for the others
    const s = fapQuant || 1;
    this.steps = this.tracks.map((t) => (t.fap >= 0 ? this.qp[t.fap] * s : s));
    this.context = null;
    this.pending = [];
    return this._segment(reader, true, frame);
  }

  /** The faces of up to `count` slots the plane just decoded skips: the segment's next
   * frames (a segment's plane stands for its frames, fap-dct.md §2). */
  fill(count) {
    return this.pending.splice(0, count);
  }

  /** The face of a P plane: the next frame of the segment, or a new inter segment. */
  predictive(reader, frame) {
    if (this.pending.length) return this.pending.shift();
    return this._segment(reader, false, frame);
  }

  _segment(reader, intra, frame) {
    const seg = this._readSegment(new SegmentInput(reader, frame), intra);
    this.pending = this._frames(seg);
    // §2: the context of the next inter segment, its DC predictors and the last states
    const ctx = this.context;
    const last = (events, before) => (events.length ? events[events.length - 1][1] : before);
    this.context = {
      dc: seg.levels.map((row) => row[0]),
      viseme: last(seg.visemeEvents, ctx && ctx.viseme),
      expression: last(seg.expressionEvents, ctx && ctx.expression),
    };
    return this.pending.shift();
  }

  /** One dct_segment (§4) at the input's position. */
  _readSegment(inp, intra) {
    const begin = inp.pos;
    const length = inp.bit() ? this.length : inp.get(4) + 1;
    if (!intra && this.context === null) {
      // the intra segment before failed: nothing to predict from until the next intra plane
      throw inp.fail("inter DCT segment without a preceding intra segment", begin);
    }
    const ctx = intra ? null : this.context;
    const seg = { intra, length, visemeEvents: [], expressionEvents: [],
      levels: this.tracks.map(() => new Array(this.length).fill(0)) };
    if (this.mask[0]) {
      seg.visemeEvents = this._readEvents(inp, intra, ctx && ctx.viseme, VISEME_STATE_BITS,
        this.visemeLimits, length);
    }
    if (this.mask[1]) {
      seg.expressionEvents = this._readEvents(inp, intra, ctx && ctx.expression,
        EXPRESSION_STATE_BITS, this.expressionLimits, length);
    }
    this.tracks.forEach((track, t) => this._readTrack(inp, seg, ctx, t, track.name));
    if (inp.zerorun >= CLOSING_RUN) {
      const at = inp.pos;
      if (!inp.bit()) throw inp.fail("closing bit after a long zero run is 0", at);
    }
    return seg;
  }

  /** §4.1: the change events of a categorical state; `previous` is the state at the end of
   * the previous segment (an intra segment codes its initial state, the event at frame 0). */
  _readEvents(inp, intra, previous, widths, limits, length) {
    const check = (state, at) => {
      state.forEach((v, k) => {
        if (v >= limits[k]) {
          throw inp.fail(`categorical value ${v} outside 0..${limits[k] - 1}`, at);
        }
      });
      return state;
    };
    const events = [];
    let last = -1;
    let state = previous;
    if (intra) {
      const at = inp.pos;
      state = check(widths.map((w) => inp.get(w)), at);
      last = 0;
      events.push([0, state]);
    }
    while (inp.bit()) {
      let at = inp.pos;
      const frame = last + 1 + this._readDelta(inp);
      if (frame >= length) {
        throw inp.fail(`event at frame ${frame} past the segment (${length} frames)`, at);
      }
      let kind = inp.get(2);
      if (kind >= 2) kind = 2 + ((kind & 1) * 2 + inp.bit()); // 1xx: codes 100..111
      at = inp.pos;
      const [s1, s2, ...flags] = state;
      let next;
      if (kind === SWAP) next = [s2, s1, ...flags];
      else if (kind === COLLAPSE) next = [s1, s1, ...flags];
      else if (kind === SET_SELECT2) next = [s1, inp.get(widths[0]), ...flags];
      else if (kind === PUSH) next = [inp.get(widths[0]), s1, ...flags];
      else if (kind === SHIFT) next = [s2, inp.get(widths[0]), ...flags];
      else next = widths.map((w) => inp.get(w)); // 111: every field
      state = check(next, at);
      last = frame;
      events.push([frame, state]);
    }
    return events;
  }

  /** §4.1 delta: an order-0 Exp-Golomb code. */
  _readDelta(inp) {
    let zeros = 0;
    while (!inp.bit()) {
      zeros++;
      if (zeros > MAX_DELTA_ZEROS) throw inp.fail("event frame delta too long");
    }
    return 2 ** zeros + inp.get(zeros) - 1;
  }

  /** §4.2: one track's 16 levels (DC, then the run-length coded AC levels). */
  _readTrack(inp, seg, ctx, t, name) {
    const t0 = inp.pos;
    const row = seg.levels[t];
    if (t && inp.bit()) {
      // same_as_previous: the levels of the track before
      seg.levels[t] = seg.levels[t - 1].slice();
      return;
    }
    if (seg.intra) {
      row[0] = inp.sized(this.intraDc);
    } else {
      const sym = inp.symbol(this.dcDiff);
      let diff = sym;
      if (sym === this.escape) diff = inp.sized(this.intraDc);
      else if (sym && inp.bit()) diff = -sym;
      const dc = ctx.dc[t] + diff;
      if (Math.abs(dc) > this.maxLevel) {
        throw inp.fail(`DC level ${dc} of track ${name} exceeds ±${this.maxLevel}`, t0);
      }
      row[0] = dc;
    }
    let pos = 0; // AC coefficients done (1..15)
    while (pos < this.acCount) {
      const at = inp.pos;
      const sym = inp.symbol(this.ac);
      if (sym === this.endOfBlock) break;
      let run;
      let level;
      if (sym === this.escape) {
        run = inp.get(this.escapeRunBits);
        level = inp.sized(this.intraDc);
        if (level === 0) throw inp.fail("escaped AC level 0", at);
      } else {
        run = sym[0];
        level = inp.bit() ? -sym[1] : sym[1];
      }
      pos += run + 1;
      if (pos > this.acCount) {
        throw inp.fail(`AC run past coefficient ${this.acCount} in track ${name}`, at);
      }
      row[pos] = level;
    }
  }

  /** §3: the normative inverse of one track,
   * x[n] = ⌊(Σ_k E[k]·B[k][n] + 3·2^13) / (3·2^14)⌋ with E[0] = 3·DC·Q and E[k] = AC[k]·Q,
   * for the segment's first `length` frames. Sums stay
   * below 2^48 (levels ≤ 32767, Q ≤ 512·31), so doubles hold them exactly. */
  _inverse(levels, step, length) {
    const scaled = levels.map((v, k) => (k === 0 ? v * step * this.acDivisor : v * step));
    const half = this.denom / 2;
    const out = new Array(length);
    for (let n = 0; n < length; n++) {
      let total = half;
      for (let k = 0; k < this.length; k++) total += scaled[k] * this.basis[k][n];
      const rem = ((total % this.denom) + this.denom) % this.denom;
      out[n] = (total - rem) / this.denom; // floor division, exact
    }
    return out;
  }

  /** §3: a segment's frames — tracks reconstructed and clipped, categorical fields from the
   * events (an inter segment starts with the state of the previous segment's last frame). */
  _frames(seg) {
    const ctx = seg.intra ? null : this.context;
    const frames = [];
    for (let n = 0; n < seg.length; n++) {
      frames.push({ values: new Int32Array(NUM_FAPS),
        viseme: this.mask[0] ? [0, 0, 0, 0] : null,
        expression: this.mask[1] ? [0, 0, 0, 0, 0, 0] : null });
    }
    this.tracks.forEach((track, t) => {
      const x = this._inverse(seg.levels[t], this.steps[t], seg.length);
      // clipped to what the field may be: ±1860·QP for FAPs, 0..63 for blend and intensities
      const lo = track.fap >= 0 ? -this.codableMax[track.fap] : 0;
      const hi = track.fap >= 0 ? this.codableMax[track.fap]
        : track.key === "viseme" ? this.maxBlend : this.maxIntensity;
      frames.forEach((f, n) => {
        f[track.key][track.column] = Math.min(Math.max(x[n], lo), hi);
      });
    });
    if (this.mask[0]) {
      stateRows(frames, "viseme", seg.visemeEvents, ctx && ctx.viseme, VISEME_STATE_COLUMNS);
    }
    if (this.mask[1]) {
      stateRows(frames, "expression", seg.expressionEvents, ctx && ctx.expression,
        EXPRESSION_STATE_COLUMNS);
    }
    return frames;
  }
}

/** A state holds from its event's frame to the next event (§4.1). */
function stateRows(frames, key, events, initial, columns) {
  const at = new Map(events);
  let state = initial || columns.map(() => 0);
  frames.forEach((f, n) => {
    state = at.get(n) || state;
    columns.forEach((c, k) => {
      f[key][c] = state[k];
    });
  });
}
