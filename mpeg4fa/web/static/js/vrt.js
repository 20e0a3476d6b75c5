// Streaming VRT parser (docs/formats/vrt.md; same rules as mpeg4fa/container/vrt/reader.py):
// bytes go through a bounded ring buffer; complete, CRC-checked packets come out as events
// before the stream is complete. A damaged packet (bad sync, bad CRC, impossible length) is
// skipped to the next sync that starts a good packet, and reported as a "drop" event.
//
// Events: {type: "header", info, assets: {model, texture, background, alpha}, headerBytes}
//         {type: "media", pts, speech: [{index, data}], faps: [{index, data}]}
//         {type: "asset", key, data}   (version 3: the full image replacing a header preview)
//         {type: "model", data}   (the head model, as soon as its header packet is in)
//         {type: "drop", offset, size, reason}   {type: "end", packetCount, pts}

import { RingBuffer } from "./ring.js";

const MAGIC = [0x56, 0x52, 0x54, 0x53]; // "VRTS"
const VERSIONS = [2, 3];
const FILE_HEADER_SIZE = 12;
const SYNC0 = 0x56; // "V"
const SYNC1 = 0x50; // "P"
const PACKET_HEADER_SIZE = 10;
const CRC_SIZE = 4;
const FIRST_TIMED_TYPE = 0x10;
const T_INFO = 0x01;
const T_HEAD = 0x02;
const T_TEXTURE = 0x03;
const T_BACKGROUND = 0x04;
const T_ALPHA = 0x05;
const T_MEDIA = 0x10;
const T_ASSET_PART = 0x11;
const ASSET_KEYS = { [T_TEXTURE]: "texture", [T_BACKGROUND]: "background", [T_ALPHA]: "alpha" };
const T_END = 0x7f;
// The codec ids of the VRT stream info, as the Python tables hold them (the speech ids of
// container/vrt/packets.py, the FAP codec table's): tests/test_web_tables.py.
export const SPEECH_CODECS = { 1: "g723_1", 2: "opus" };
export const FAP_CODECS = { 1: "raw", 2: "arith", 3: "dct" };
const G723_SIZES = [24, 20, 4, 1];
export const DEFAULT_CAPACITY = 1 << 20;

export class VrtError extends Error {
  constructor(message, offset = null) {
    super(offset === null ? message : `byte ${offset}: ${message}`);
    this.name = "VrtError";
    this.offset = offset;
  }
}

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

/** zlib's CRC-32 of bytes[from, to). */
export function crc32(bytes, from = 0, to = bytes.length) {
  let c = 0xffffffff;
  for (let i = from; i < to; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

/** Bounds-checked little-endian reads inside one payload; errors name the stream offset. */
class Cursor {
  constructor(bytes, base) {
    this.b = bytes;
    this.pos = 0;
    this.base = base;
    this.view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  }

  get left() {
    return this.b.length - this.pos;
  }

  need(n) {
    if (n < 0 || this.pos + n > this.b.length) {
      throw new VrtError(`needs ${n} bytes, ${this.left} left in packet`,
        this.base + this.pos);
    }
  }

  take(n) {
    this.need(n);
    const out = this.b.slice(this.pos, this.pos + n);
    this.pos += n;
    return out;
  }

  u8() { this.need(1); return this.b[this.pos++]; }
  u16() { this.need(2); const v = this.view.getUint16(this.pos, true); this.pos += 2; return v; }
  u32() { this.need(4); const v = this.view.getUint32(this.pos, true); this.pos += 4; return v; }

  leb128() {
    let value = 0;
    let scale = 1;
    for (let i = 0; i < 5; i++) {
      const byte = this.u8();
      value += (byte & 0x7f) * scale;
      if (byte < 0x80) return value;
      scale *= 128;
    }
    throw new VrtError("LEB128 number longer than 5 bytes", this.base + this.pos);
  }

  string() {
    return new TextDecoder("utf-8", { fatal: true }).decode(this.take(this.u16()));
  }
}

function parseInfo(c) {
  const info = { durationMs: c.u32() };
  const sc = c.u8();
  info.speechCodec = sc ? SPEECH_CODECS[sc] : "";
  if (sc && !info.speechCodec) throw new VrtError(`unknown speech codec id ${sc}`, c.base);
  info.speechRate = c.u32();
  info.speechFrameMs = c.u16();
  info.speechBitrate = c.u32();
  info.speechSamples = c.u32();
  info.speechConfig = c.take(c.u16());
  const fc = c.u8();
  info.fapCodec = fc ? FAP_CODECS[fc] : "";
  if (fc && !info.fapCodec) throw new VrtError(`unknown FAP codec id ${fc}`, c.base);
  info.fapFlags = c.u8();
  const num = c.u16();
  const den = c.u16();
  if (fc && (num === 0 || den === 0)) throw new VrtError("FAP frame rate is not positive", c.base);
  info.fapRate = den ? num / den : 0;
  info.fapFrames = c.u32();
  info.fapConfig = c.take(c.u32());
  info.title = c.string();
  return info;
}

/** FAP flag: every FBA unit began with the plane start code, which is not stored. */
const FAP_FLAG_NO_START_CODE = 0x01;
const FBA_PLANE_START_CODE = [0x00, 0x00, 0x01, 0xbb];

/** Largest Rice parameter of a run's length table. */
const MAX_RICE_K = 24;

/** The length table of a run of `count` units: LEB128 base, BYTE k, then each
 * length − base Rice-coded (unary quotient of 1-bits ended by a 0-bit, k low bits),
 * MSB-first, zero-padded to a byte (docs/formats/vrt.md). */
function readRiceLengths(c, count) {
  const base = c.leb128();
  const k = c.u8();
  if (k > MAX_RICE_K) throw new VrtError(`Rice parameter ${k} above ${MAX_RICE_K}`, c.base + c.pos);
  const limit = c.left;
  if (base > limit) throw new VrtError(`unit length ${base} exceeds the ${limit} bytes left`, c.base + c.pos);
  const nbits = 8 * limit;
  const bitAt = (i) => (c.b[c.pos + (i >> 3)] >> (7 - (i & 7))) & 1;
  const lengths = [];
  let bit = 0;
  let total = 0;
  for (let n = 0; n < count; n++) {
    let q = 0;
    for (;;) {
      if (bit >= nbits) throw new VrtError("length table runs past the payload", c.base + c.pos);
      if (!bitAt(bit++)) break;
      q++;
    }
    if (bit + k > nbits) throw new VrtError("length table runs past the payload", c.base + c.pos);
    let low = 0;
    for (let i = 0; i < k; i++) low = low * 2 + bitAt(bit++);
    const size = base + q * 2 ** k + low;
    total += size;
    if (total + Math.ceil(bit / 8) > limit) {
      throw new VrtError(`units of ${total} bytes exceed the ${limit} bytes left`, c.base + c.pos);
    }
    lengths.push(size);
  }
  c.pos += Math.ceil(bit / 8);
  return lengths;
}

function parseMedia(c, pts, info) {
  const speechCodec = info && info.speechCodec ? info.speechCodec : "g723_1";
  const restore = info && info.fapFlags & FAP_FLAG_NO_START_CODE;
  const out = { type: "media", pts, speech: [], faps: [] };
  while (c.left) {
    const stream = c.u8();
    const first = c.leb128();
    const count = c.leb128();
    if (stream !== 0 && stream !== 1) throw new VrtError(`unknown run stream ${stream}`, c.base);
    const selfDelimiting = stream === 0 && speechCodec === "g723_1";
    if (count === 0 || count > (selfDelimiting ? c.left : 8 * c.left)) {
      throw new VrtError(`run count ${count} impossible with ${c.left} bytes left`, c.base);
    }
    const sizes = selfDelimiting ? null : readRiceLengths(c, count);
    for (let k = 0; k < count; k++) {
      let size;
      if (selfDelimiting) {
        c.need(1);
        size = G723_SIZES[c.b[c.pos] & 3];
      } else {
        size = sizes[k];
      }
      let data = c.take(size);
      if (stream === 1 && restore) {
        const full = new Uint8Array(size + 4);
        full.set(FBA_PLANE_START_CODE);
        full.set(data, 4);
        data = full;
      }
      const unit = { index: first + k, data };
      (stream === 0 ? out.speech : out.faps).push(unit);
    }
  }
  return out;
}

/** AssetPart (type 0x11): BYTE header image type, DWORD total size, DWORD offset, bytes. */
function parseAssetPart(c) {
  const asset = c.u8();
  const total = c.u32();
  const offset = c.u32();
  if (!ASSET_KEYS[asset]) {
    throw new VrtError(`asset part of unknown header image type ${asset}`, c.base);
  }
  const data = c.take(c.left);
  if (offset + data.length > total) {
    throw new VrtError(`asset part ${offset}..${offset + data.length} runs past the image's `
      + `${total} bytes`, c.base);
  }
  return { type: "part", asset, total, offset, data };
}

/** Incremental VRT parser: push(bytes) returns events; close() the last ones. */
export class VrtParser {
  constructor(capacity = DEFAULT_CAPACITY) {
    this.ring = new RingBuffer(capacity);
    this.fileHeader = null;
    this.info = null;
    this.headerDone = false;
    this.ended = false;
    this.headerCount = 0;
    this.headerSeen = 0;
    this.headerBytes = FILE_HEADER_SIZE;
    this.assets = {};
    // header image type → {total, chunks, size} of its AssetParts; null once a part is lost
    this.parts = {};
    this.drop = null;
    this.drops = [];
    this.packets = 0;
  }

  /** Free room in the ring buffer: the fetch loop never pushes more than this. */
  get free() {
    return this.ring.free;
  }

  push(bytes, final = false) {
    const events = [];
    let pos = 0;
    do {
      pos += this.ring.write(bytes.subarray(pos));
      this._parse(final && pos >= bytes.length, events);
    } while (pos < bytes.length);
    return events;
  }

  close() {
    const events = this.push(new Uint8Array(0), true);
    if (!this.headerDone && this.fileHeader) events.push(this._headerEvent());
    if (!this.ended) {
      this.error = new VrtError(`stream ends without the End packet (${this.packets} packets)`,
        this.ring.offset);
    }
    return events;
  }

  _parse(final, events) {
    const ring = this.ring;
    if (!this.fileHeader) {
      if (ring.size < FILE_HEADER_SIZE) {
        if (final) throw new VrtError("stream shorter than the VRT file header", 0);
        return;
      }
      const h = ring.peek(FILE_HEADER_SIZE);
      if (MAGIC.some((m, i) => h[i] !== m)) throw new VrtError("bad magic, not a VRT stream", 0);
      if (!VERSIONS.includes(h[4])) throw new VrtError(`unsupported VRT version ${h[4]}`, 4);
      const view = new DataView(h.buffer);
      if (view.getUint32(8, true) !== crc32(h, 0, 8)) {
        throw new VrtError("file header CRC mismatch", 8);
      }
      this.fileHeader = { version: h[4], flags: h[5], headerPackets: view.getUint16(6, true) };
      this.headerCount = this.fileHeader.headerPackets;
      ring.consume(FILE_HEADER_SIZE);
    }
    while (ring.size) {
      if (this.ended) {
        this._startDrop(ring.offset, "bytes after the End packet");
        ring.consume(ring.size);
        break;
      }
      if (ring.size < PACKET_HEADER_SIZE && !final) break;
      let length = -1;
      if (ring.size >= PACKET_HEADER_SIZE && ring.byteAt(0) === SYNC0 && ring.byteAt(1) === SYNC1) {
        length = ring.byteAt(3) | (ring.byteAt(4) << 8) | (ring.byteAt(5) << 16);
      }
      const total = PACKET_HEADER_SIZE + length + CRC_SIZE;
      if (length < 0 || total > ring.capacity) {
        this._startDrop(ring.offset, length < 0 ? "bad sync" : "packet larger than the buffer");
        ring.consume(1);
        if (!this._skipToSync() && !final) break;
        continue;
      }
      if (ring.size < total) {
        if (!final) break;
        this._startDrop(ring.offset, "incomplete packet");
        ring.consume(1);
        this._skipToSync();
        continue;
      }
      const raw = ring.peek(total);
      const view = new DataView(raw.buffer);
      if (view.getUint32(total - CRC_SIZE, true) !== crc32(raw, 2, total - CRC_SIZE)) {
        this._startDrop(ring.offset, "CRC mismatch");
        ring.consume(1);
        this._skipToSync();
        continue;
      }
      const offset = ring.offset;
      let event;
      try {
        event = this._packet(raw, offset);
      } catch (e) {
        if (!(e instanceof VrtError)) throw e;
        this._startDrop(offset, `bad packet content: ${e.message}`);
        ring.consume(total);
        continue;
      }
      this._endDrop(offset, events);
      ring.consume(total);
      this._accept(raw[2], event, offset + total, events);
    }
  }

  _packet(raw, offset) {
    const ptype = raw[2];
    const view = new DataView(raw.buffer);
    const pts = view.getUint32(6, true);
    const c = new Cursor(raw.subarray(PACKET_HEADER_SIZE, raw.length - CRC_SIZE),
      offset + PACKET_HEADER_SIZE);
    let event;
    switch (ptype) {
      case T_INFO: event = { type: "info", info: parseInfo(c) }; break;
      case T_HEAD: event = { type: "asset", key: "model", data: c.take(c.left) }; break;
      case T_TEXTURE: event = { type: "asset", key: "texture", data: c.take(c.left) }; break;
      case T_BACKGROUND: event = { type: "asset", key: "background", data: c.take(c.left) }; break;
      case T_ALPHA: event = { type: "asset", key: "alpha", data: c.take(c.left) }; break;
      case T_MEDIA: event = parseMedia(c, pts, this.info); break;
      case T_ASSET_PART: event = parseAssetPart(c); break;
      case T_END: event = { type: "end", packetCount: c.u32(), pts }; break;
      default: event = { type: "unknown", ptype, pts }; c.take(c.left);
    }
    if (c.left) throw new VrtError(`${c.left} unexpected bytes at the end of a packet`, offset);
    return event;
  }

  _accept(ptype, event, endOffset, events) {
    const isHeader = ptype < FIRST_TIMED_TYPE;
    if (!isHeader && !this.headerDone) events.push(this._headerEvent());
    this.packets++;
    if (isHeader && !this.headerDone) {
      this.headerSeen++;
      this.headerBytes = endOffset;
      if (event.type === "info") this.info = event.info;
      else if (event.type === "asset") this.assets[event.key] = event.data;
      // a player can start building the head while the rest of the header arrives
      if (event.key === "model") events.push({ type: "model", data: event.data });
      if (this.headerSeen === this.headerCount) events.push(this._headerEvent());
    } else if (event.type === "media" || event.type === "end") {
      events.push(event);
    } else if (event.type === "part") {
      this._assetPart(event, events);
    }
    if (event.type === "end") this.ended = true;
  }

  /** Gather the parts of a header image (in order); a gap or a disagreeing size leaves it
   * incomplete (the preview stays). */
  _assetPart(part, events) {
    let state = this.parts[part.asset];
    if (state === null) return;
    if (state === undefined) state = { total: part.total, chunks: [], size: 0 };
    if (part.total !== state.total || part.offset !== state.size) {
      this.parts[part.asset] = null;
      return;
    }
    state.chunks.push(part.data);
    state.size += part.data.length;
    this.parts[part.asset] = state;
    if (state.size < state.total) return;
    delete this.parts[part.asset];
    const data = new Uint8Array(state.total);
    let at = 0;
    for (const chunk of state.chunks) { data.set(chunk, at); at += chunk.length; }
    events.push({ type: "asset", key: ASSET_KEYS[part.asset], data });
  }

  _headerEvent() {
    this.headerDone = true;
    return { type: "header", info: this.info, assets: this.assets, headerBytes: this.headerBytes };
  }

  _skipToSync() {
    const i = this.ring.find2(SYNC0, SYNC1);
    if (i < 0) {
      const keep = this.ring.size && this.ring.byteAt(this.ring.size - 1) === SYNC0 ? 1 : 0;
      this.ring.consume(this.ring.size - keep);
      return false;
    }
    this.ring.consume(i);
    return true;
  }

  _startDrop(offset, reason) {
    if (!this.drop) this.drop = { offset, reason };
  }

  _endDrop(offset, events) {
    if (!this.drop) return;
    const d = { type: "drop", offset: this.drop.offset, size: offset - this.drop.offset,
      reason: this.drop.reason };
    this.drop = null;
    this.drops.push(d);
    events.push(d);
  }
}
