// MPEG-4 FBA face bitstream decoder: a JavaScript port of mpeg4fa's predictive
// (arithmetic-coded) FAP decoder. Facts: shared/spec/mpeg4-fba-facts.md §1–§4 (start codes,
// plane header, face data, adaptive arithmetic coder, quantisation, ranges). It follows the
// VisageSDK decoder semantics the Python decoder follows; the browser tests check that both
// decode every golden stream to the same values. Face data of intra planes with
// coding_type 1 (and of the P planes after them) goes to the DCT face coder, dct.js
// (docs/formats/fap-dct.md).
//
// The FAP tables (QP, default I/P ranges, group bounds, the DCT coder's tables) are not
// copied here: the player gets them from the server (`/api/fap-tables`, generated from
// mpeg4fa/fap/tables.py and fap/dct/tables.py).

import { DctDecoder } from "./dct.js";

export const FBA_OBJECT_START = [0x1ba, 0x101];
export const FBA_PLANE_START = [0x1bb, 0x103];
export const FBA_END = 0x1b1;

const NUM_FAPS = 68;
const TOP = 65535;
const Q1 = 16384;
const Q2 = 32768;
const Q3 = 49152;
const MAX_FREQUENCY = 16383;
const LOOKAHEAD_BITS = 14; // §3.6 adjust_bits
const ZERO_RUN_LIMIT = 22; // §3.7
const RANGE_DELTA = 60; // §3.4
const DEFAULT_FRAME_RATE = 30.0; // V-COM DEF_FRAME_RATE
const DCT_CODING = 1; // coding_type of the DCT mode (docs/formats/fap-dct.md)
// The FAP codec of each coding_type (the Python codec table's: tests/test_web_tables.py).
export const FBA_MODES = { 0: "arith", 1: "dct" };

/** Malformed or unsupported FBA data; `bitOffset` and `frame` say where. */
export class FbaError extends Error {
  constructor(message, { bitOffset = null, frame = null } = {}) {
    const where = [];
    if (frame !== null) where.push(`frame ${frame}`);
    if (bitOffset !== null) where.push(`bit ${bitOffset}`);
    super(where.length ? `${where.join(", ")}: ${message}` : message);
    this.name = "FbaError";
    this.reason = message;
    this.bitOffset = bitOffset;
    this.frame = frame;
  }
}

/** MSB-first reader of fixed-length fields over a Uint8Array. */
export class BitReader {
  constructor(bytes, pos = 0) {
    this.bytes = bytes;
    this.nbits = bytes.length * 8;
    this.pos = pos;
  }

  bit(at) {
    return (this.bytes[at >> 3] >> (7 - (at & 7))) & 1;
  }

  peek(n, at = this.pos) {
    if (at < 0 || at + n > this.nbits) {
      throw new FbaError(`${n}-bit read past the end of the data (${this.nbits} bits)`,
        { bitOffset: at });
    }
    let v = 0;
    for (let i = 0; i < n; i++) v = v * 2 + this.bit(at + i);
    return v;
  }

  read(n) {
    const v = this.peek(n);
    this.pos += n;
    return v;
  }

  /** End of next_start_code stuffing: next byte boundary, one byte on if aligned (§1.3). */
  alignedPosition() {
    return (this.pos | 7) + 1;
  }

  /** Bit position of the first byte-aligned 32-bit value in `codes` at or after bit
   * `start`, or null (resynchronisation; bitio.BitReader.find_start_code). */
  findStartCode(codes, start) {
    const b = this.bytes;
    for (let byte = (start + 7) >> 3; byte + 4 <= b.length; byte++) {
      if (b[byte] === 0 && b[byte + 1] === 0 && b[byte + 2] === 1
          && codes.includes(((b[byte] << 24) | (b[byte + 1] << 16) | (b[byte + 2] << 8)
            | b[byte + 3]) >>> 0)) {
        return 8 * byte;
      }
    }
    return null;
  }

  /** The 32 bits after the stuffing, or null if the data ends first (§1.3). */
  nextbitsBytealigned() {
    const at = this.alignedPosition();
    return at + 32 > this.nbits ? null : this.peek(32, at);
  }
}

// -- the adaptive arithmetic coder (§4.2–§4.5) -------------------------------------------

/** A uniform adaptive model of `n` symbols: descending cumulative table, cum[n] = 0. */
function makeModel(n) {
  const cum = new Int32Array(n + 1);
  for (let k = 0; k <= n; k++) cum[k] = n - k;
  return cum;
}

function updateModel(cum, s) {
  const n = cum.length - 1;
  if (cum[0] === MAX_FREQUENCY) {
    let total = 0;
    for (let k = n - 1; k >= 0; k--) {
      total += ((cum[k] - cum[k + 1] + 1) / 2) | 0;
      cum[k] = total;
    }
    cum[n] = 0;
  }
  for (let k = 0; k <= s; k++) cum[k] += 1;
}

/** Decode one arithmetic-coded segment (one symbol per model) starting at reader.pos; the
 * reader is left after the segment (the 14-bit look-ahead rewound, §3.6). */
function decodeSegment(reader, models, adapt, frame) {
  const nbits = reader.nbits;
  let pos = reader.pos;
  let zerorun = 0;
  const coderBit = () => {
    // Bits past the end read as 0 without the stuffing check, as in the Python decoder:
    // only the look-ahead of the last segment of a stream gets there.
    let b = pos < nbits ? reader.bit(pos) : 0;
    pos++;
    if (zerorun === ZERO_RUN_LIMIT) {
      if (b === 0 && pos <= nbits) {
        throw new FbaError("marker-bit stuffing error (0 after 22 zeros)",
          { bitOffset: pos - 1, frame });
      }
      b = pos < nbits ? reader.bit(pos) : 0;
      pos++;
      zerorun = b === 0 ? 1 : 0;
    } else if (b === 0) {
      zerorun++;
    } else {
      zerorun = 0;
    }
    return b;
  };
  let low = 0;
  let high = TOP;
  let code = 0;
  for (let i = 0; i < 16; i++) code = 2 * code + coderBit();
  const out = new Array(models.length);
  for (let i = 0; i < models.length; i++) {
    const cum = models[i];
    const n = cum.length - 1;
    const len = high - low + 1;
    const total = cum[0];
    const t = Math.floor(((code - low + 1) * total - 1) / len);
    if (t < 0 || t >= total || n < 1) {
      throw new FbaError("arithmetic code value outside the model (corrupt data)",
        { bitOffset: pos, frame });
    }
    let lo = 1;
    let hi = n;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (cum[mid] <= t) hi = mid;
      else lo = mid + 1;
    }
    const s = lo - 1;
    high = low - 1 + Math.floor((len * cum[s]) / total);
    low = low + Math.floor((len * cum[s + 1]) / total);
    for (;;) {
      if (high < Q2) {
        // nothing to subtract
      } else if (low >= Q2) {
        code -= Q2;
        low -= Q2;
        high -= Q2;
      } else if (low >= Q1 && high < Q3) {
        code -= Q1;
        low -= Q1;
        high -= Q1;
      } else {
        break;
      }
      low = 2 * low;
      high = 2 * high + 1;
      code = 2 * code + coderBit();
    }
    out[i] = s;
    if (adapt) updateModel(cum, s);
  }
  reader.pos = pos - LOOKAHEAD_BITS;
  return out;
}

// -- quantisation helpers (§4.6, §4.10: C integer division truncates toward zero) ----------

const trunc = (a, b) => Math.trunc(a / b);
const ceil60 = (v) => Math.ceil(Math.abs(v) / RANGE_DELTA) * RANGE_DELTA;

/**
 * Stateful decoder of one FBA face stream. `tables` = {qp, iDefaultMax, pDefaultMax,
 * groupBounds, dct} (arrays of 68 / 11 integers and the DCT coder's tables, as
 * /api/fap-tables serves them).
 *
 * decodeStream(bytes) decodes a whole stream (with or without the object start code);
 * decodeFrame(reader) decodes one fba_object_plane at reader.pos: its frame, whose
 * `filled` lists the frames of the slots the plane skips that its data covers (a DCT
 * segment's plane stands for the segment's frames, fap-dct.md §2; [] otherwise) — each
 * frame's `skip` counts the slots skipped after it.
 * A frame is {index, pts (ms), timeCodeMs (of the governing intra frame, or null), intra, values: Int32Array(68) (FAPU; 0 where unmasked),
 * mask: Uint8Array(68), viseme: [select1, select2, blend, def] | null,
 * expression: [select1, intensity1, select2, intensity2, init_face, def] | null, bits}.
 */
export class FbaDecoder {
  constructor(tables) {
    this.qp = Int32Array.from(tables.qp);
    this.iDefaultMax = Int32Array.from(tables.iDefaultMax);
    this.pDefaultMax = Int32Array.from(tables.pDefaultMax);
    this.groupBounds = Array.from(tables.groupBounds);
    this.iMax = new Int32Array(NUM_FAPS);
    this.iMin = new Int32Array(NUM_FAPS);
    this.pMax = new Int32Array(NUM_FAPS);
    this.pMin = new Int32Array(NUM_FAPS);
    this.veMax = [14, 14, 63, 6, 63, 6, 63];
    this.mask = new Uint8Array(NUM_FAPS);
    this.prev = new Int32Array(NUM_FAPS);
    this.prevVe = new Int32Array(7);
    this.fapQuant = 0;
    this.haveIntra = false;
    this.frameRate = DEFAULT_FRAME_RATE;
    this.isTimeCode = false;
    this.timeCodeMs = 0;
    this.nextPts = 0;
    this.frameIndex = 0;
    this.iModels = null;
    this.pModels = null;
    this.veIModels = null;
    this.vePModels = null;
    this.codingType = 0; // of the governing intra plane
    this.dct = new DctDecoder(tables.dct, this.qp);
  }

  /** Decode a whole stream. `errors: "strict"` throws the first FbaError; `"resync"` (as
   * mpeg4fa.fap.fba.decoder.decode_fba) drops the damaged frame, goes on at the next plane
   * start code that begins an intra frame and records the skipped bits in `this.lost`
   * ({frame, bitOffset, resumeBit (null: to the end), reason}). */
  decodeStream(bytes, { errors = "strict" } = {}) {
    const reader = new BitReader(bytes);
    if (reader.nbits >= 32 && FBA_OBJECT_START.includes(reader.peek(32))) reader.read(32);
    const frames = [];
    this.lost = [];
    while (reader.pos < reader.nbits) {
      if (reader.nextbitsBytealigned() === FBA_END) break;
      if (reader.nbits - reader.pos < 8 && this._onlyStuffingLeft(reader)) break;
      // no plane is shorter than a 4-bit P plane header: fewer bits left are a cut stream
      if (reader.nbits - reader.pos < 4) break;
      const start = reader.pos;
      try {
        const frame = this.decodeFrame(reader);
        frames.push(frame, ...frame.filled);
      } catch (e) {
        if (errors !== "resync" || !(e instanceof FbaError)) throw e;
        const resume = this._resync(reader, Math.max(start, e.bitOffset || 0));
        this.lost.push({ frame: this.frameIndex, bitOffset: start, resumeBit: resume,
          reason: e.reason });
        if (resume === null) break;
      }
    }
    return frames;
  }

  /** Move `reader` before the next plane start code (after bit `after`) whose plane is
   * intra; null when there is none (decoder._resync). */
  _resync(reader, after) {
    for (let search = after + 1; ;) {
      const at = reader.findStartCode(FBA_PLANE_START, search);
      if (at === null) return null;
      if (at + 33 <= reader.nbits && reader.bit(at + 32)) {
        reader.pos = at - 8; // the plane header finds the code after a (virtual) stuffing byte
        return at;
      }
      search = at + 8;
    }
  }

  _onlyStuffingLeft(reader) {
    // A stream cut right after next_start_code stuffing (0 then 1s) holds no further frame.
    for (let p = reader.pos + 1; p < reader.nbits; p++) if (!reader.bit(p)) return false;
    return reader.bit(reader.pos) === 0;
  }

  decodeFrame(reader) {
    try {
      return this._decodeFrame(reader);
    } catch (e) {
      // errors of the bit reader (data ending inside a frame) get the frame, as in Python
      if (!(e instanceof FbaError) || e.frame !== null) throw e;
      throw new FbaError(e.reason, { bitOffset: e.bitOffset, frame: this.frameIndex });
    }
  }

  _decodeFrame(reader) {
    const frame = this.frameIndex;
    const start = reader.pos;
    const at = reader.nextbitsBytealigned();
    if (at !== null && FBA_PLANE_START.includes(at)) {
      reader.pos = reader.alignedPosition() + 32;
    }
    const intra = reader.read(1) === 1;
    const paramset = reader.read(2);
    if (paramset & 2) {
      throw new FbaError("body (BAP) data is not supported by the face player",
        { bitOffset: reader.pos - 2, frame });
    }
    if (!(paramset & 1)) {
      throw new FbaError("frame carries no face data", { bitOffset: reader.pos - 2, frame });
    }
    if (intra) {
      if (reader.read(1)) {
        const rate = reader.read(8);
        const sixteenths = reader.read(4);
        const ntsc = reader.read(1);
        // §2: rate·1000/1001 when frequency_offset is set (V-DEC's integer 1000/1001 = 0
        // is a bug we do not reproduce; same choice as the Python decoder).
        this.frameRate = (rate + sixteenths / 16) * (ntsc ? 1000 / 1001 : 1);
      }
      this.isTimeCode = reader.read(1) === 1;
      if (this.isTimeCode) {
        const h = reader.read(5);
        const m = reader.read(6);
        reader.read(1); // marker bit
        const s = reader.read(6);
        this.timeCodeMs = (3600 * h + 60 * m + s) * 1000;
      }
    }
    let skip = 0;
    if (reader.read(1)) {
      let nibble;
      do {
        nibble = reader.read(4);
        skip += nibble;
      } while (nibble === 15);
    }
    const out = {
      index: frame, pts: 0, intra, skip, values: new Int32Array(NUM_FAPS),
      mask: null, viseme: null, expression: null, bits: 0, filled: [],
    };
    if (intra) {
      this._intraHeader(reader, frame);
    } else if (!this.haveIntra) {
      throw new FbaError("predictive frame before the first intra frame",
        { bitOffset: start, frame });
    }
    if (this.codingType === DCT_CODING) this._dctFace(reader, intra, frame, out);
    else this._faceData(reader, intra, frame, out);
    out.mask = this.mask.slice();
    const rate = this.frameRate > 0 ? this.frameRate : DEFAULT_FRAME_RATE;
    // Presentation times follow the frame rate and skips (as the Python decoder does); a
    // time code is wall-clock information and is reported, not used for timing.
    out.pts = this.nextPts;
    out.timeCodeMs = this.isTimeCode ? this.timeCodeMs : null;
    out.bits = reader.pos - start;
    const faces = this.codingType === DCT_CODING && skip ? this.dct.fill(skip) : [];
    if (faces.length) out.skip = 0;
    this.nextPts += ((out.skip + 1) * 1000) / rate;
    this.frameIndex++;
    faces.forEach((face, k) => {
      const last = k + 1 === faces.length;
      out.filled.push({
        index: this.frameIndex, pts: this.nextPts, timeCodeMs: out.timeCodeMs, intra: false,
        skip: last ? skip - faces.length : 0, values: face.values, mask: out.mask,
        viseme: face.viseme, expression: face.expression, bits: 0, filled: [],
      });
      this.nextPts += ((last ? skip - faces.length + 1 : 1) * 1000) / rate;
      this.frameIndex++;
    });
    return out;
  }

  _intraHeader(reader, frame) {
    const fq = reader.read(5);
    this.fapQuant = fq;
    const gb = this.groupBounds;
    for (let g = 0; g < gb.length - 1; g++) {
      if (reader.read(1) !== 1) {
        throw new FbaError(`marker bit of FAP group ${g + 1} is 0`,
          { bitOffset: reader.pos - 1, frame });
      }
      const type = reader.read(2);
      for (let i = gb[g]; i < gb[g + 1]; i++) {
        this.mask[i] = type === 3 ? 1 : type === 0 ? 0 : reader.read(1);
      }
    }
    reader.read(1); // suggested_gender
    this.codingType = reader.read(1);
    // coding_type 1: no min/max tables follow, the DCT segment does (fap-dct.md §2)
    if (this.codingType !== DCT_CODING) this._predictiveIntraHeader(reader, fq, frame);
    this.haveIntra = true;
  }

  /** The min/max tables and model resets of a predictive intra plane (§3.4, §4.5, §4.7). */
  _predictiveIntraHeader(reader, fq, frame) {
    const gb = this.groupBounds;
    const flags = [reader.read(1), reader.read(1), reader.read(1), reader.read(1)];
    const s = fq || 1;
    const scale = (v) => (fq ? trunc(v, fq) : v);
    if (this.iMax[3] === 0 && this.iMin[3] === 0) {
      // §4.7 step 1: default ranges, installed once (first intra frame).
      for (let i = 2; i < NUM_FAPS; i++) {
        this.iMax[i] = scale(ceil60(this.iDefaultMax[i]));
        this.iMin[i] = -this.iMax[i];
        this.pMax[i] = scale(ceil60(this.pDefaultMax[i]));
        this.pMin[i] = -this.pMax[i];
      }
    }
    // §3.4: tables in the order I-max, I-min, P-max, P-min, for the masked FAPs 3..68.
    const targets = [[this.iMax, 1], [this.iMin, -1], [this.pMax, 1], [this.pMin, -1]];
    for (let t = 0; t < 4; t++) {
      if (!flags[t]) continue;
      const [arr, sign] = targets[t];
      let j = 0;
      for (let i = 2; i < NUM_FAPS; i++) {
        if (gb.includes(i)) j = 0;
        if (j % 4 === 0 && reader.read(1) !== 1) {
          throw new FbaError("marker bit in a min/max table is 0",
            { bitOffset: reader.pos - 1, frame });
        }
        if (this.mask[i]) arr[i] = sign * trunc(reader.read(5) * RANGE_DELTA, s);
        j++;
      }
    }
    // §3.8: blend/intensity ranges follow the current fap_quant (V-DEC rule).
    const bmax = fq ? trunc(63 + trunc(fq, 2), fq) : 63;
    this.veMax = [14, 14, bmax, 6, bmax, 6, bmax];
    // §4.5: every model of a masked parameter is rebuilt uniform at an intra frame.
    this.iModels = new Array(NUM_FAPS).fill(null);
    this.pModels = new Array(NUM_FAPS).fill(null);
    for (let i = 2; i < NUM_FAPS; i++) {
      if (!this.mask[i]) continue;
      this.iModels[i] = makeModel(this.iMax[i] - this.iMin[i] + 1);
      this.pModels[i] = makeModel(this.pMax[i] - this.pMin[i] + 1);
    }
    this.veIModels = this.veMax.map((m) => makeModel(m + 1));
    this.vePModels = this.veMax.map((m) => makeModel(2 * m + 1));
  }

  /** DCT face data (docs/formats/fap-dct.md §2): an intra plane decodes a whole segment,
   * later planes take its frames one by one or carry the next segment. */
  /** `n` access units were lost (a dropped VRT packet): their frames of the DCT segment
   * under way are dropped too, so that the next unit gets its own frame rather than the
   * first lost one's (fap-dct.md §2: one frame per plane); inter segments after a lost
   * segment are refused until the next intra plane. Arithmetic-coded P frames
   * depend on the frames before, which are wrong until the next intra plane either way. */
  skipFrames(n) {
    if (this.codingType === DCT_CODING) {
      // more lost than the segment had left: a later segment's first unit was lost too, so
      // the context of the inter segments after it is unknown until the next intra plane
      if (n > this.dct.pending.length) this.dct.context = null;
      this.dct.pending.splice(0, n);
    }
    const rate = this.frameRate > 0 ? this.frameRate : DEFAULT_FRAME_RATE;
    this.frameIndex += n;
    this.nextPts += (n * 1000) / rate;
  }

  _dctFace(reader, intra, frame, out) {
    const face = intra ? this.dct.intra(reader, this.mask, this.fapQuant, frame)
      : this.dct.predictive(reader, frame);
    out.values = face.values;
    out.viseme = face.viseme;
    out.expression = face.expression;
  }

  _faceData(reader, intra, frame, out) {
    const fq = this.fapQuant;
    const blendStep = fq || 1;
    const ve = this.prevVe;
    const veModels = intra ? this.veIModels : this.vePModels;
    const veValue = (k, sym) => {
      const step = k === 0 || k === 1 || k === 3 || k === 5 ? 1 : blendStep;
      if (intra) return sym * step;
      return ve[k] + (sym - this.veMax[k]) * step;
    };
    if (this.mask[0]) {
      const syms = decodeSegment(reader, veModels.slice(0, 3), !intra, frame);
      for (let k = 0; k < 3; k++) ve[k] = veValue(k, syms[k]);
      out.viseme = [ve[0], ve[1], ve[2], reader.read(1)];
    }
    if (this.mask[1]) {
      const syms = decodeSegment(reader, veModels.slice(3, 7), !intra, frame);
      for (let k = 3; k < 7; k++) ve[k] = veValue(k, syms[k - 3]);
      const initFace = reader.read(1);
      out.expression = [ve[3], ve[4], ve[5], ve[6], initFace, reader.read(1)];
    }
    const faps = [];
    for (let i = 2; i < NUM_FAPS; i++) if (this.mask[i]) faps.push(i);
    const models = faps.map((i) => (intra ? this.iModels[i] : this.pModels[i]));
    const syms = decodeSegment(reader, models, !intra, frame);
    for (let k = 0; k < faps.length; k++) {
      const i = faps[k];
      const qstep = this.qp[i] * fq;
      if (intra) {
        const q = syms[k] + this.iMin[i];
        this.prev[i] = qstep ? q * qstep : q;
      } else {
        const q = syms[k] + this.pMin[i];
        this.prev[i] += qstep ? q * qstep : q;
      }
      out.values[i] = this.prev[i];
    }
  }
}
