// Streaming MP4 demuxer for talks (ISO/IEC 14496-12 boxes, 14496-14 MP4; our layout in
// docs/formats/mp4.md; the same rules as mpeg4fa/container/mp4/: boxes.py, tracks.py,
// fba.py). Bytes arrive in order; once the `moov` box is in, every sample of the FBA and
// speech tracks comes out as soon as its bytes have arrived (our muxer writes `moov` before
// `mdat`, so a talk plays while it loads). A file with its `moov` after the media is kept
// until the `moov` arrives (at most MAX_PRELOAD bytes).
//
// Every read is bounded by its box; counts are checked against the bytes that carry them, so
// a damaged file gives an Mp4Error naming the byte offset, never a huge allocation or a hang.
//
// Mp4TalkParser turns the samples into the player's events, the VrtParser's vocabulary
// (vrt.js): {type: "header", info, assets, headerBytes}, {type: "media", pts, speech, faps},
// {type: "end"}. The FBA samples are consecutive byte ranges of one .fba stream (the plane
// start codes the muxer leaves out put back), handed to the player's stream-framed FAP
// decoder; the speech samples carry their presentation times from the edit list.

import { BitReader, FBA_OBJECT_START, FBA_PLANE_START, FbaDecoder, FbaError } from "./fba.js";

export class Mp4Error extends Error {
  constructor(message, offset = null) {
    super(offset === null ? message : `byte ${offset}: ${message}`);
    this.name = "Mp4Error";
    this.offset = offset;
  }
}

/** Our choice: boxes nest at most this deep (boxes.py MAX_DEPTH). */
const MAX_DEPTH = 16;
/** Our choice: largest moov box, and most bytes kept while a moov after the media is awaited. */
export const MAX_MOOV = 16 << 20;
export const MAX_PRELOAD = 64 << 20;
/** Our choice: most samples a track may declare (a 38-hour talk at 30 samples a second). */
const MAX_SAMPLES = 1 << 22;
/** objectTypeIndication (14496-1 Table 5): Visual 14496-2, Audio 14496-3 (AAC). */
const OTI_MPEG4_VISUAL = 0x20;
const OTI_MPEG4_AUDIO = 0x40;
const FBA_PLANE_START_BYTES = [0x00, 0x00, 0x01, 0xbb];

const fourcc = (b, at) => String.fromCharCode(b[at], b[at + 1], b[at + 2], b[at + 3]);

/** Bounds-checked big-endian reads of bytes[pos, end); errors name the file offset. */
class Reader {
  constructor(bytes, base = 0, depth = 0) {
    this.b = bytes;
    this.base = base;
    this.depth = depth;
    this.pos = 0;
    this.view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  }

  get left() {
    return this.b.length - this.pos;
  }

  fail(message, at = this.pos) {
    return new Mp4Error(message, this.base + at);
  }

  need(n) {
    if (n > this.left) throw this.fail(`needs ${n} bytes, ${this.left} left in the box`);
  }

  u8() { this.need(1); return this.b[this.pos++]; }
  u16() { this.need(2); const v = this.view.getUint16(this.pos); this.pos += 2; return v; }
  u32() { this.need(4); const v = this.view.getUint32(this.pos); this.pos += 4; return v; }
  i32() { this.need(4); const v = this.view.getInt32(this.pos); this.pos += 4; return v; }

  u64() {
    const hi = this.u32();
    const lo = this.u32();
    if (hi >= 1 << 21) throw this.fail("64-bit number beyond 2^53", this.pos - 8);
    return hi * 2 ** 32 + lo;
  }

  i64() {
    const hi = this.i32();
    const lo = this.u32();
    return hi * 2 ** 32 + lo;
  }

  take(n) {
    this.need(n);
    const out = this.b.subarray(this.pos, this.pos + n);
    this.pos += n;
    return out;
  }

  /** A reader over the next n bytes, one box level deeper. */
  sub(n) {
    const at = this.pos;
    const data = this.take(n);
    if (this.depth + 1 > MAX_DEPTH) throw this.fail(`boxes nested deeper than ${MAX_DEPTH}`, at);
    return new Reader(data, this.base + at, this.depth + 1);
  }

  /** A 32-bit entry count, checked against the bytes left (`entryBytes` each). */
  count(entryBytes) {
    const n = this.u32();
    if (n * entryBytes > this.left) {
      throw this.fail(`${n} entries of ${entryBytes} bytes do not fit in the ${this.left} ` +
        "bytes left", this.pos - 4);
    }
    return n;
  }

  /** Version and flags of a full box. */
  full() {
    const v = this.u32();
    return { version: v >>> 24, flags: v & 0xffffff };
  }
}

/** Size and type of the box header at `b[at]` (`available` bytes there), or null if more
 * bytes are needed; size null = to the end of the file. */
function boxHeader(b, at, available, offset) {
  if (available < 8) return null;
  const view = new DataView(b.buffer, b.byteOffset + at, available);
  let size = view.getUint32(0);
  const type = fourcc(b, at + 4);
  let header = 8;
  if (size === 1) {
    if (available < 16) return null;
    const hi = view.getUint32(8);
    if (hi >= 1 << 21) throw new Mp4Error(`box '${type}' has a size beyond 2^53`, offset);
    size = hi * 2 ** 32 + view.getUint32(12);
    header = 16;
  } else if (size === 0) {
    size = null;
  }
  if (size !== null && size < header) {
    throw new Mp4Error(`box '${type}' has size ${size}, less than its header`, offset);
  }
  return { type, size, header };
}

/** The boxes in reader `r`, back to back to its end: {type, r (over the body), offset}. */
function boxes(r) {
  const out = [];
  while (r.left) {
    const at = r.pos;
    const h = boxHeader(r.b, r.pos, r.left, r.base + at);
    if (h === null) throw r.fail(`box header needs 8 bytes, only ${r.left} left`);
    const size = h.size === null ? r.left : h.size;
    if (size > r.left) throw r.fail(`box '${h.type}' has size ${size}, ${r.left} bytes are left`);
    r.pos += h.header;
    out.push({ type: h.type, offset: r.base + at, r: r.sub(size - h.header) });
  }
  return out;
}

function child(list, type) {
  return list.find((x) => x.type === type) || null;
}

function need(list, type, where) {
  const found = child(list, type);
  if (!found) throw new Mp4Error(`${where} has no '${type}' box`);
  return found;
}

// -- 14496-1 descriptors (descriptors.py) -------------------------------------------------

function descriptor(r, tag, name) {
  const at = r.pos;
  const got = r.u8();
  let size = 0;
  let i = 0;
  for (;; i++) {
    if (i === 4) throw r.fail("descriptor size runs past 4 bytes", at);
    const b = r.u8();
    size = size * 128 + (b & 0x7f);
    if (!(b & 0x80)) break;
  }
  if (got !== tag) throw r.fail(`expected ${name} (tag ${tag}), found tag ${got}`, at);
  if (size > r.left) throw r.fail(`descriptor tag ${tag} has size ${size}, ${r.left} left`, at);
  return r.sub(size);
}

/** objectTypeIndication and DecoderSpecificInfo of an esds box (14496-1 §7.2.6.5–7). */
function esdsConfig(r) {
  r.full();
  const es = descriptor(r, 0x03, "ES_Descriptor");
  es.u16(); // ES_ID
  const flags = es.u8();
  if (flags & 0x80) es.u16(); // dependsOn_ES_ID
  if (flags & 0x40) es.take(es.u8()); // URL
  if (flags & 0x20) es.u16(); // OCR_ES_ID
  const dc = descriptor(es, 0x04, "DecoderConfigDescriptor");
  const objectType = dc.u8();
  dc.take(12); // streamType, upStream, bufferSizeDB, maxBitrate, avgBitrate
  let info = null;
  if (dc.left && dc.b[dc.pos] === 0x05) {
    const dsi = descriptor(dc, 0x05, "DecoderSpecificInfo");
    info = dsi.take(dsi.left);
  }
  return { objectType, info };
}

// -- the movie (boxes.py, tracks.py) -------------------------------------------------------

/** Bytes of a sample entry's own fields before its boxes, by entry kind (14496-12 §8.5.2.2,
 * §12.1.3, §12.2.3): none for mp4s; entries of other kinds are not looked into. */
const ENTRY_FIELDS = { Opus: 20, mp4a: 20, mp4s: 0, mp4v: 70, avc1: 70 };

function sampleEntry(e) {
  const r = e.r;
  const entry = { type: e.type, offset: e.offset, boxes: [] };
  if (!(e.type in ENTRY_FIELDS)) return entry;
  r.take(6);
  r.u16(); // data_reference_index
  if (ENTRY_FIELDS[e.type] === 20) {
    r.take(8); // version, revision, vendor (0 in MP4)
    entry.channels = r.u16();
    r.take(6); // sample size, pre_defined, reserved
    entry.sampleRate = r.u32() >>> 16;
  } else {
    r.take(ENTRY_FIELDS[e.type]);
  }
  entry.boxes = boxes(r);
  const esds = child(entry.boxes, "esds");
  if (esds) Object.assign(entry, esdsConfig(esds.r));
  return entry;
}

/** Per-sample values from (count, value) runs that must cover exactly n samples. */
function runs(entries, n, what) {
  let total = 0;
  for (const [count] of entries) total += count;
  if (total !== n) throw new Mp4Error(`${what} covers ${total} samples, the track has ${n}`);
  const out = new Array(n);
  let k = 0;
  for (const [count, value] of entries) for (let i = 0; i < count; i++) out[k++] = value;
  return out;
}

function pairs(r, signed) {
  r.full();
  const n = r.count(8);
  const out = [];
  for (let i = 0; i < n; i++) out.push([r.u32(), signed ? r.i32() : r.u32()]);
  return out;
}

function sampleSizes(stbl) {
  const stsz = child(stbl, "stsz");
  if (stsz) {
    const r = stsz.r;
    r.full();
    const size = r.u32();
    const n = r.u32();
    if (size) {
      if (n > MAX_SAMPLES) throw r.fail(`${n} samples (at most ${MAX_SAMPLES})`, r.pos - 4);
      return new Array(n).fill(size);
    }
    r.pos -= 4;
    const m = r.count(4);
    return Array.from({ length: m }, () => r.u32());
  }
  const stz2 = child(stbl, "stz2");
  if (!stz2) throw new Mp4Error("stbl has no stsz or stz2");
  const r = stz2.r;
  r.full();
  r.take(3);
  const field = r.u8();
  if (field !== 4 && field !== 8 && field !== 16) {
    throw r.fail(`stz2 field size ${field} is not 4, 8 or 16`, r.pos - 1);
  }
  const n = r.u32();
  const bytes = r.take(Math.ceil((n * field) / 8));
  const out = new Array(n);
  for (let i = 0; i < n; i++) {
    if (field === 16) out[i] = (bytes[2 * i] << 8) | bytes[2 * i + 1];
    else if (field === 8) out[i] = bytes[i];
    else out[i] = i & 1 ? bytes[i >> 1] & 15 : bytes[i >> 1] >> 4;
  }
  return out;
}

function readTrack(trak) {
  const tkhd = need(trak, "tkhd", "trak").r;
  const { version } = tkhd.full();
  tkhd.take(version === 1 ? 16 : 8);
  const id = tkhd.u32();
  const where = `track ${id}`;
  const mdia = boxes(need(trak, "mdia", where).r);
  const mdhd = need(mdia, "mdhd", where).r;
  const mv = mdhd.full().version;
  mdhd.take(mv === 1 ? 16 : 8);
  const timescale = mdhd.u32();
  if (!timescale) throw new Mp4Error(`${where} has media timescale 0`);
  const hdlr = need(mdia, "hdlr", where).r;
  hdlr.full();
  hdlr.u32();
  const handler = fourcc(hdlr.take(4), 0);
  const minf = boxes(need(mdia, "minf", where).r);
  const stbl = boxes(need(minf, "stbl", where).r);
  const stsd = need(stbl, "stsd", where).r;
  stsd.full();
  stsd.count(8);
  const entries = boxes(stsd);
  if (entries.length !== 1) {
    throw new Mp4Error(`${where} has ${entries.length} sample entries; we read tracks with one`);
  }
  const sizes = sampleSizes(stbl);
  const n = sizes.length;
  const durations = runs(pairs(need(stbl, "stts", where).r, false), n, `${where} stts`);
  const stss = child(stbl, "stss");
  const sync = new Array(n).fill(!stss);
  if (stss) {
    stss.r.full();
    for (let i = stss.r.count(4); i > 0; i--) {
      const k = stss.r.u32();
      if (k < 1 || k > n) throw new Mp4Error(`${where}: sync sample ${k} of ${n}`);
      sync[k - 1] = true;
    }
  }
  const co = child(stbl, "stco") || child(stbl, "co64");
  if (!co) throw new Mp4Error(`${where}: stbl has no stco or co64`);
  co.r.full();
  const wide = co.type === "co64";
  const offsets = Array.from({ length: co.r.count(wide ? 8 : 4) },
    () => (wide ? co.r.u64() : co.r.u32()));
  const stscR = need(stbl, "stsc", where).r;
  stscR.full();
  const stsc = Array.from({ length: stscR.count(12) }, () => [stscR.u32(), stscR.u32(),
    stscR.u32()]);
  const samples = [];
  let dts = 0;
  let k = 0;
  stsc.forEach(([first, per], i) => {
    const last = i + 1 < stsc.length ? stsc[i + 1][0] - 1 : offsets.length;
    if (first < 1 || last < first - 1 || last > offsets.length) {
      throw new Mp4Error(`${where}: stsc run ${i} (first chunk ${first}) is out of order or ` +
        `beyond the ${offsets.length} chunks`);
    }
    for (let c = first; c <= last; c++) {
      if (k + per > n) throw new Mp4Error(`${where}: chunks hold more samples than stsz lists (${n})`);
      let offset = offsets[c - 1];
      for (let j = 0; j < per; j++, k++) {
        samples.push({ offset, size: sizes[k], dts, duration: durations[k], sync: sync[k] });
        offset += sizes[k];
        dts += durations[k];
      }
    }
  });
  const chunks = stsc.length ? offsets.length - stsc[0][0] + 1 : 0;
  if (chunks !== offsets.length) {
    throw new Mp4Error(`${where}: stsc describes ${chunks} chunks, stco has ${offsets.length}`);
  }
  if (k !== n) throw new Mp4Error(`${where}: chunks hold ${k} samples, stsz lists ${n}`);
  // the edit list's first media time: where presentation time 0 is in the media
  let mediaTime = 0;
  const edts = child(trak, "edts");
  const elst = edts && child(boxes(edts.r), "elst");
  if (elst) {
    const v = elst.r.full().version;
    const count = elst.r.count(v === 1 ? 20 : 12);
    for (let i = 0; i < count; i++) {
      elst.r.take(v === 1 ? 8 : 4); // segment duration
      const t = v === 1 ? elst.r.i64() : elst.r.i32();
      elst.r.take(4); // rate
      if (t >= 0) { mediaTime = t; break; } // an empty edit (-1) delays; ours have none
    }
  }
  return { id, handler, timescale, entry: sampleEntry(entries[0]), samples, mediaTime };
}

/** The movie of a whole `moov` box body (`base`: its file offset). */
export function parseMovie(body, base = 0) {
  const top = boxes(new Reader(body, base, 1));
  const mvhd = need(top, "mvhd", "moov").r;
  const { version } = mvhd.full();
  mvhd.take(version === 1 ? 16 : 8);
  const timescale = mvhd.u32();
  const duration = version === 1 ? mvhd.u64() : mvhd.u32();
  const tracks = top.filter((x) => x.type === "trak").map((t) => readTrack(boxes(t.r)));
  return { durationS: timescale ? duration / timescale : 0, tracks };
}

// -- streaming ------------------------------------------------------------------------------

/** Incremental MP4 demuxer: push(bytes) returns events {type: "movie", movie, offset} and
 * {type: "sample", track, number, sample, data} (samples in file order) of the tracks
 * `select(movie, offset)` returns (offset: where the media starts, after the moov); close()
 * says in `error` if samples are missing. */
export class Mp4Demuxer {
  constructor(select = (movie) => movie.tracks) {
    this.select = select;
    this.buf = new Uint8Array(0);
    this.bufStart = 0; // file offset of buf[0]
    this.bufLen = 0;
    this.at = 0; // file offset of the next top-level box
    this.seenFtyp = false;
    this.movie = null;
    this.pending = []; // [offset, size, track, number, sample], file order
    this.next = 0;
    this.mdatStart = null; // first media byte when the movie is not known yet
  }

  /** The demuxer takes any amount: what it keeps is bounded by the box being read. */
  get free() {
    return Infinity;
  }

  get end() {
    return this.bufStart + this.bufLen;
  }

  push(bytes) {
    this._append(bytes);
    const events = [];
    this._parse(events);
    this._samples(events);
    this._trim();
    return events;
  }

  close() {
    const events = this.push(new Uint8Array(0));
    if (!this.seenFtyp) throw new Mp4Error("not an MP4 file: no ftyp box", 0);
    if (!this.movie) throw new Mp4Error(`no moov box in the ${this.end} bytes`, this.end);
    if (this.next < this.pending.length) {
      const [offset, size, track, number] = this.pending[this.next];
      this.error = new Mp4Error(`the file ends at byte ${this.end}, before sample ` +
        `${number + 1} of track ${track.id} (${size} bytes at ${offset}); ` +
        `${this.pending.length - this.next} samples are missing`, this.end);
    }
    return events;
  }

  _append(bytes) {
    if (!bytes.length) return;
    if (this.bufLen + bytes.length > this.buf.length) {
      const grown = new Uint8Array(Math.max(2 * this.buf.length, this.bufLen + bytes.length));
      grown.set(this.buf.subarray(0, this.bufLen));
      this.buf = grown;
    }
    this.buf.set(bytes, this.bufLen);
    this.bufLen += bytes.length;
  }

  _parse(events) {
    while (this.at < Infinity && this.at >= this.bufStart) {
      const rel = this.at - this.bufStart;
      const h = boxHeader(this.buf, rel, this.bufLen - rel, this.at);
      if (h === null) return;
      if (!this.seenFtyp) {
        if (h.type !== "ftyp") {
          throw new Mp4Error(`not an MP4 file: it starts with '${h.type}', not an ftyp box`, 0);
        }
        this.seenFtyp = true;
      }
      if (h.type === "mdat") {
        if (!this.movie && this.mdatStart === null) this.mdatStart = this.at + h.header;
        this.at = h.size === null ? Infinity : this.at + h.size;
        continue;
      }
      if (h.type === "moov") {
        if (this.movie) throw new Mp4Error("a second moov box (an MP4 file has one)", this.at);
        const size = h.size === null ? Infinity : h.size;
        if (size > MAX_MOOV) {
          throw new Mp4Error(`moov box of ${size} bytes (we read at most ${MAX_MOOV})`, this.at);
        }
        if (this.bufLen - rel < size) return; // the whole movie box is needed
        const body = this.buf.slice(rel + h.header, rel + size);
        this._movie(parseMovie(body, this.at + h.header), this.at + size, events);
      }
      if (h.size === null) {
        this.at = Infinity;
        return;
      }
      this.at += h.size;
    }
  }

  _movie(movie, offset, events) {
    this.movie = movie;
    const pending = [];
    for (const track of this.select(movie, offset)) {
      track.samples.forEach((s, i) => pending.push([s.offset, s.size, track, i, s]));
    }
    pending.sort((a, b) => a[0] - b[0]);
    this.pending = pending;
    if (this.mdatStart !== null && pending.length && pending[0][0] < this.bufStart) {
      throw new Mp4Error("moov after the media, whose first bytes were not kept", this.at);
    }
    events.push({ type: "movie", movie, offset });
  }

  _samples(events) {
    while (this.next < this.pending.length) {
      const [offset, size, track, number, sample] = this.pending[this.next];
      if (offset + size > this.end) return;
      if (offset < this.bufStart) {
        throw new Mp4Error(`sample ${number + 1} of track ${track.id} at byte ${offset} ` +
          "overlaps an earlier sample or box", offset);
      }
      const rel = offset - this.bufStart;
      events.push({ type: "sample", track, number, sample,
        data: this.buf.slice(rel, rel + size) });
      this.next++;
    }
  }

  /** Drop the bytes nothing needs any more: before the next box and the next sample, or,
   * before the movie is known, before the first media byte (bounded by MAX_PRELOAD). */
  _trim() {
    let keep = this.at;
    if (this.movie && this.next < this.pending.length) {
      keep = Math.min(keep, this.pending[this.next][0]);
    }
    if (!this.movie && this.mdatStart !== null) {
      keep = Math.min(keep, this.mdatStart);
      if (this.end - keep > MAX_PRELOAD) {
        throw new Mp4Error(`no moov in the first ${MAX_PRELOAD} bytes of media (moov after ` +
          "the media: we keep at most that much waiting for it)", this.end);
      }
    }
    keep = Math.min(Math.max(keep, this.bufStart), this.end);
    const drop = keep - this.bufStart;
    if (!drop) return;
    this.buf.copyWithin(0, drop, this.bufLen);
    this.bufLen -= drop;
    this.bufStart = keep;
  }
}

// -- talks: the FBA and speech tracks as the player's events ---------------------------------

function startCodeAt(bytes, at) {
  if (at + 4 > bytes.length) return null;
  return ((bytes[at] << 24) | (bytes[at + 1] << 16) | (bytes[at + 2] << 8) | bytes[at + 3]) >>> 0;
}

/** The FBA stream's own configuration (from its fba_object start code on) in the
 * DecoderSpecificInfo of a track, or null for any other track (fba.py stream_config). */
export function fbaConfig(track) {
  const { objectType, info } = track.entry;
  if (objectType !== OTI_MPEG4_VISUAL || !info) return null;
  for (let at = 0; at + 4 <= info.length; at++) {
    if (FBA_OBJECT_START.includes(startCodeAt(info, at))) return info.slice(at);
  }
  return null;
}

/** WebCodecs AudioDecoder configuration of a speech track (Opus with dOps, AAC with its
 * AudioSpecificConfig), or null if we do not play its codec. */
function speechDecoderConfig(track) {
  const e = track.entry;
  if (e.type === "Opus") {
    return { codec: "opus", sampleRate: 48000, numberOfChannels: e.channels || 1 };
  }
  if (e.type === "mp4a" && e.objectType === OTI_MPEG4_AUDIO && e.info && e.info.length >= 2) {
    const aot = e.info[0] >> 3; // audioObjectType (14496-3 §1.6.2.1); 2 = AAC-LC
    return { codec: `mp4a.40.${aot}`, sampleRate: e.sampleRate,
      numberOfChannels: e.channels || 1, description: e.info };
  }
  return null;
}

/** Playing an MP4 talk: its FBA track and speech track as VRT-like events (see top).
 * `head`: the head assets {model, texture, background, alpha} the talk is played with (an
 * MP4 carries none: the server's /api/head/NAME, docs/web.md); `tables`: /api/fap-tables. */
export class Mp4TalkParser {
  constructor({ head, tables }) {
    this.head = head;
    this.tables = tables;
    this.fba = null;
    this.speech = null;
    this.info = null;
    this.queue = { speech: [], faps: [] };
    this.demuxer = new Mp4Demuxer((movie, offset) => this._movie(movie, offset));
    this.error = null;
  }

  get free() {
    return this.demuxer.free;
  }

  push(bytes) {
    return this._events(this.demuxer.push(bytes));
  }

  close() {
    const events = this._events(this.demuxer.close());
    this.error = this.demuxer.error || null;
    if (!this.info) {
      throw this.error || new Mp4Error(`no sample of FBA track ${this.fba.id} arrived`);
    }
    if (!this.error) events.push({ type: "end", packetCount: 0, pts: 0 });
    return events;
  }

  _events(raw) {
    const out = [];
    for (const ev of raw) if (ev.type === "sample") this._sample(ev, out);
    if (this.info && (this.queue.speech.length || this.queue.faps.length)) {
      out.push({ type: "media", pts: 0, ...this.queue });
      this.queue = { speech: [], faps: [] };
    }
    return out;
  }

  /** The tracks played: the FBA track and the first speech track. */
  _movie(movie, offset) {
    const tracks = movie.tracks;
    this.movie = movie;
    this.headerBytes = offset;
    this.fba = tracks.find((t) => fbaConfig(t) !== null) || null;
    if (!this.fba) throw new Mp4Error("the MP4 file has no FBA track (no FAPs to play)");
    if (!this.fba.samples.length) throw new Mp4Error(`FBA track ${this.fba.id} has no samples`);
    this.speech = tracks.find((t) => t.handler === "soun") || null;
    if (this.speech && !speechDecoderConfig(this.speech)) {
      throw new Mp4Error(`speech track ${this.speech.id}: sample entry ` +
        `'${this.speech.entry.type}' is not one the player decodes (Opus, AAC)`);
    }
    this.config = fbaConfig(this.fba);
    // The muxer leaves each sample's plane start code out when the configuration ends in
    // stuffing; a first sample without one then says so (fba.py fba_stream).
    this.restore = null;
    return this.speech ? [this.fba, this.speech] : [this.fba];
  }

  _sample(ev, out) {
    const { track, number, sample } = ev;
    let data = ev.data;
    const t = track.timescale;
    if (track === this.speech) {
      this.queue.speech.push({ index: number, data, time: (sample.dts - track.mediaTime) / t,
        duration: sample.duration / t });
      return;
    }
    if (this.restore === null) {
      this.restore = this.config.length > 4 && !FBA_PLANE_START.includes(startCodeAt(data, 0));
    }
    if (this.restore) {
      const full = new Uint8Array(data.length + 4);
      full.set(FBA_PLANE_START_BYTES);
      full.set(data, 4);
      data = full;
    }
    if (!this.info) out.push(this._header(data));
    // unit index: the last frame the sample completes (its decoding time is its first
    // frame's number, its duration its frames, skipped ones counted: docs/formats/mp4.md)
    const last = Math.round(((sample.dts + sample.duration) * this.info.fapRate) / t) - 1;
    this.queue.faps.push({ index: Math.max(last, 0), data });
  }

  /** The header event, once the first FBA sample is in: its intra plane gives the frame
   * rate and the face coding (arith or DCT). */
  _header(first) {
    const dec = new FbaDecoder(this.tables);
    const r = new BitReader(Uint8Array.from([...this.config, ...first]));
    if (FBA_OBJECT_START.includes(startCodeAt(r.bytes, 0))) r.pos = 32;
    let codec = "arith";
    let rate = 0;
    try {
      dec.decodeFrame(r);
      codec = dec.codingType === 1 ? "dct" : "arith";
      rate = dec.frameRate;
    } catch (e) {
      // a damaged first plane: the decoder reports it when it gets there; the rate then
      // comes from the track's timing (one tick per frame in our files)
      if (!(e instanceof FbaError)) throw e;
    }
    const fba = this.fba;
    if (!(rate > 0)) {
      const tick = fba.samples.reduce((m, s) => Math.min(m, s.duration), Infinity);
      rate = fba.timescale / Math.max(1, tick);
    }
    const last = fba.samples[fba.samples.length - 1];
    const info = {
      durationMs: Math.round(this.movie.durationS * 1000),
      // FAP flag 0x02: units are consecutive byte ranges of one stream (docs/formats/vrt.md)
      fapCodec: codec, fapFlags: 0x02, fapRate: rate, fapConfig: this.config,
      fapFrames: Math.round(((last.dts + last.duration) * rate) / fba.timescale),
      speechCodec: "", speechFrameMs: 0, speechConfig: new Uint8Array(0),
      container: "mp4", title: "",
    };
    const sp = this.speech;
    if (sp) {
      info.speechDecoder = speechDecoderConfig(sp);
      info.speechCodec = info.speechDecoder.codec === "opus" ? "opus" : "aac";
      info.speechRate = sp.entry.sampleRate;
      info.speechFrameMs = sp.samples.length ? (1000 * sp.samples[0].duration) / sp.timescale : 0;
    }
    this.info = info;
    return { type: "header", info, assets: this.head, headerBytes: this.headerBytes };
  }
}
