// The raw FAP stream (docs/formats/raw-fap.md; mpeg4fa/fap/raw.py): a 16-byte header
// ("FAPR", version 1, flags, reserved, frame rate in 1/1000 fps, frame count, big-endian) and
// per frame [u32 frame number if flag bit 0] + nine big-endian 32-bit words: FAP 1 with the
// presence mask, FAP 2, then FAPs 19–22 and 48–50 as signed integers (FAPU).

const MAGIC = "FAPR";
const HEADER_BYTES = 16;
const WORDS = 9;
/** 0-based FAP indices of words 2..8. */
const LOW_LEVEL = [18, 19, 20, 21, 47, 48, 49];
/** 0-based FAP index of each of the nine presence bits (bit 31 first). */
const PRESENT = [0, 1, ...LOW_LEVEL];

export class RawFapError extends Error {
  constructor(message, offset = null) {
    super(offset === null ? `raw FAP: ${message}` : `raw FAP: byte ${offset}: ${message}`);
    this.name = "RawFapError";
    this.offset = offset;
  }
}

export function parseRawHeader(bytes) {
  if (bytes.length < HEADER_BYTES || String.fromCharCode(...bytes.subarray(0, 4)) !== MAGIC) {
    throw new RawFapError("not a raw FAP stream (no FAPR header)", 0);
  }
  const v = new DataView(bytes.buffer, bytes.byteOffset, HEADER_BYTES);
  if (v.getUint8(4) !== 1) throw new RawFapError(`unsupported version ${v.getUint8(4)}`, 4);
  const rate = v.getUint32(8);
  if (rate === 0) throw new RawFapError("frame rate 0", 8);
  const frameNumbers = (v.getUint8(5) & 1) === 1;
  return { frameRate: rate / 1000, frameCount: v.getUint32(12), frameNumbers,
    frameBytes: 4 * WORDS + (frameNumbers ? 4 : 0) };
}

/** Decoder of raw frames; `config` is the stream header (a VRT track's fap_config). */
export class RawFapDecoder {
  constructor(config) {
    this.header = parseRawHeader(config);
    this.index = 0;
  }

  /** One frame (the frame layout of FbaDecoder.decodeFrame: values, mask, viseme, ...). */
  decode(unit, offset = 0) {
    const h = this.header;
    if (unit.length !== h.frameBytes) {
      throw new RawFapError(`frame of ${unit.length} bytes, expected ${h.frameBytes}`, offset);
    }
    const v = new DataView(unit.buffer, unit.byteOffset, unit.length);
    let at = 0;
    const number = h.frameNumbers ? v.getUint32(0) : this.index;
    if (h.frameNumbers) at = 4;
    const w0 = v.getUint32(at);
    const w1 = v.getUint32(at + 4);
    const mask = new Uint8Array(68);
    PRESENT.forEach((k, b) => { mask[k] = (w0 >>> (31 - b)) & 1; });
    const values = new Int32Array(68);
    LOW_LEVEL.forEach((k, j) => { if (mask[k]) values[k] = v.getInt32(at + 8 + 4 * j); });
    const frame = {
      index: this.index, number, pts: (number * 1000) / h.frameRate, intra: true, values, mask,
      viseme: mask[0] ? [(w0 >>> 11) & 15, (w0 >>> 7) & 15, (w0 >>> 1) & 63, w0 & 1] : null,
      expression: mask[1] ? [(w1 >>> 17) & 7, (w1 >>> 11) & 63, (w1 >>> 8) & 7, (w1 >>> 2) & 63,
        (w1 >>> 1) & 1, w1 & 1] : null,
    };
    this.index++;
    return frame;
  }

  /** Every frame of a whole raw stream (header included). */
  static decodeStream(bytes) {
    const dec = new RawFapDecoder(bytes.subarray(0, HEADER_BYTES));
    const size = dec.header.frameBytes;
    const body = bytes.length - HEADER_BYTES;
    if (body % size) {
      throw new RawFapError(`${body} bytes of frames is not a multiple of ${size}`,
        HEADER_BYTES + Math.floor(body / size) * size);
    }
    const frames = [];
    for (let at = HEADER_BYTES; at < bytes.length; at += size) {
      frames.push(dec.decode(bytes.subarray(at, at + size), at));
    }
    if (frames.length !== dec.header.frameCount) {
      throw new RawFapError(`header announces ${dec.header.frameCount} frames, stream holds `
        + `${frames.length}`, 12);
    }
    return frames;
  }
}
