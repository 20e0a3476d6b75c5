// The talking-head player: fetch a VRT or MP4 talk progressively (through the parser's bounded
// ring buffer), decode its FAP units and speech as they arrive, and draw the deformed head
// at the frame the audio clock says is audible now. Playback pauses, resumes and seeks within
// what has been received: the decoded FAP frames and speech are kept for the talk. A version-3
// talk's header carries small previews of the texture, alpha table and background: the head
// is drawn with them first and the full images are swapped in as they arrive.

import { AudioClock, SpeechPlayer } from "./audio.js";
import { FaceAnimator } from "./deform.js";
import {
  FBA_END, FBA_OBJECT_START, FBA_PLANE_START, BitReader, FbaDecoder, FbaError,
} from "./fba.js";
import { parseHeadModel } from "./headmodel.js";
import { RawFapDecoder } from "./rawfap.js";
import { Renderer } from "./renderer.js";
import { talkSource } from "./source.js";

/** Seconds of FAP frames buffered ahead before playback starts (or the stream's end). */
const START_AHEAD_S = 0.25;
/** Seconds between (re)starting the clock and the first speech: room to schedule it. */
const START_DELAY_S = 0.15;

async function image(bytes, type) {
  return createImageBitmap(new Blob([bytes], { type }), { premultiplyAlpha: "none",
    colorSpaceConversion: "none", imageOrientation: "none" });
}

/** StreamInfo FAP flag: the units are consecutive byte ranges of one FBA stream carried as
 * it was given, cut at frame ends (docs/formats/vrt.md, "a stream carried as given"). */
const FAP_FLAG_BYTE_STREAM = 0x02;

/** Decoder of a stream-framed FAP track: unit → the frames it completes, as [number,
 * frame] pairs (unit `index` = number of the last frame it completes; frames ending in an
 * earlier unit's last byte come with the next unit). The bytes are decoded as one stream.
 * A unit that fails to decode is reported (thrown) and decoding goes on with the next unit
 * (an MP4 sample holds whole planes; predictive frames after it are wrong until the next
 * intra plane, as with one unit per frame). */
function fapStreamDecoder(info, tables) {
  const dec = new FbaDecoder(tables);
  let buffer = Uint8Array.from(info.fapConfig || []);
  let pos = 0; // bit position in buffer
  let number = 0; // frame number of the next frame (frames plus skips)
  let started = false;
  return (unit) => {
    const keep = pos >> 3;
    const joined = new Uint8Array(buffer.length - keep + unit.data.length);
    joined.set(buffer.subarray(keep));
    joined.set(unit.data, buffer.length - keep);
    buffer = joined;
    const r = new BitReader(buffer);
    r.pos = pos - 8 * keep;
    if (!started && r.nbits >= 32) {
      if (FBA_OBJECT_START.includes(r.peek(32))) r.pos = 32;
      started = true;
    }
    const out = [];
    while (started && number <= unit.index && r.pos < r.nbits) {
      if (r.nextbitsBytealigned() === FBA_END) break;
      let frame;
      try {
        frame = dec.decodeFrame(r);
        // (the arithmetic decoder reads past the data as zeros: only damage gets that far)
        if (r.pos > r.nbits) {
          throw new FbaError("plane runs past the end of the data", { bitOffset: r.nbits,
            frame: frame.index });
        }
      } catch (e) {
        if (unit.index + 1 > number) dec.skipFrames(unit.index + 1 - number);
        number = unit.index + 1;
        // the next unit's plane header finds its start code after a (virtual) stuffing byte
        pos = 8 * buffer.length - 8;
        throw e;
      }
      for (const f of [frame, ...frame.filled]) {
        out.push([number, f]);
        number += 1 + f.skip;
      }
    }
    pos = r.pos;
    return out;
  };
}

/** Decoder of FAP units (VRT access units {index, data}, in order) → the frames {values,
 * mask, viseme, expression} of the unit, as [number, frame] pairs: one, or a DCT segment's
 * (its plane stands for the segment's frames, fap-dct.md §2). */
function fapDecoder(info, tables) {
  if ((info.fapCodec === "arith" || info.fapCodec === "dct")
      && info.fapFlags & FAP_FLAG_BYTE_STREAM) {
    return fapStreamDecoder(info, tables);
  }
  if (info.fapCodec === "arith" || info.fapCodec === "dct") {
    const dec = new FbaDecoder(tables);
    let next = 0; // index of the unit expected next
    return (unit) => {
      // An access unit: plane start code, one fba_object_plane, stuffing (docs/formats/fba.md).
      // A DCT unit is one plane: a segment's plane carries the whole segment and stands for
      // its frames (or, in the per-frame layout, the segment's first plane carries it and
      // the decoder hands its frames out one per plane; docs/formats/fap-dct.md §2); units
      // lost before this one take their frames with them.
      if (unit.index > next) dec.skipFrames(unit.index - next);
      const r = new BitReader(unit.data);
      if (r.nbits >= 32 && FBA_OBJECT_START.includes(r.peek(32))) r.pos = 32;
      if (r.nbits - r.pos >= 32 && FBA_PLANE_START.includes(r.peek(32))) r.pos += 32;
      const frame = dec.decodeFrame(r);
      if (!frame.filled.length) {
        next = unit.index + 1;
        return [[unit.index, frame]];
      }
      // the slots after a segment's frames that its plane skips are a gap, not lost units
      const out = [];
      next = unit.index;
      for (const f of [frame, ...frame.filled]) {
        out.push([next, f]);
        next += 1 + f.skip;
      }
      return out;
    };
  }
  if (info.fapCodec === "raw") {
    const dec = new RawFapDecoder(info.fapConfig);
    return (unit) => dec.decode(unit.data);
  }
  throw new Error(`FAP codec ${info.fapCodec || "(none)"} is not playable in the browser`);
}

export class Player {
  constructor(canvas, tables) {
    this.canvas = canvas;
    this.tables = tables;
    this.renderer = new Renderer(canvas);
    // the generic head's topology section, which head blobs may refer to
    this.genericTopology = Uint8Array.from(atob(tables.genericTopology), (c) => c.charCodeAt(0));
    this.ctx = new AudioContext({ latencyHint: "interactive" });
    this.reset();
  }

  reset() {
    if (this.abort) this.abort.abort();
    if (this.speech) {
      // silence what the previous talk still has scheduled
      this.speech.gain.disconnect();
      if (this.speech.decoder.state !== "closed") this.speech.decoder.close();
    }
    this.abort = null;
    this._prepared = null;
    // an MP4 talk's full head images (load): waiting for the header, then applied in order
    this._lateAssets = null;
    this._headImages = null;
    this._assetChain = Promise.resolve();
    // a new talk gets a new clock: speech of the next talk is scheduled from its own start
    this.clock = new AudioClock(this.ctx);
    this.info = null;
    this.frames = [];
    this.speech = null;
    this.animator = null;
    this.meshes = [];
    this.ended = false;
    this.playing = false;
    // talk time of the picture while not playing (paused, sought, finished)
    this.position = 0;
    this.expressionOverride = null;
    this.stats = { bytes: 0, headerBytes: 0, loadStart: 0, headerAt: null, firstFrameAt: null,
      refinedAt: {}, firstFrameRefined: null, framesDrawn: 0, drawMs: 0, drops: [], avLog: [], errors: [], lastIndex: -1 };
  }

  /** Load and play the talk at `url`; resolves when the whole stream has been read. */
  async load(url, { autoplay = true } = {}) {
    this.reset();
    // A newer load supersedes this one: its loop stops at the next chunk.
    const generation = (this.generation = (this.generation || 0) + 1);
    this.stats.loadStart = performance.now();
    this.abort = new AbortController();
    // VRT or MP4, by the talk's kind (source.js): what to fetch and which parser reads it.
    const source = talkSource(url, this.tables, this.abort.signal);
    // The animation rig of the talk's head (mpeg4fa/web/rig.py), fetched alongside.
    this.rig = fetch(url.replace(/^\/talks\//, "/api/rig/"), { signal: this.abort.signal })
      .then((r) => {
        if (!r.ok) throw new Error(`rig of ${url}: HTTP ${r.status}`);
        return r.json();
      });
    this.rig.catch(() => {}); // a failure is reported where the header awaits it
    // the parser first: an MP4 talk's head's header is fetched before the talk, which would
    // otherwise share the link with it (both are needed for the first frame; measured: at 14
    // kbit/s asking for both at once drew the first frame later, 8.4 s against 7.3 s)
    const parser = await source.parser;
    const resp = await fetch(source.url, { signal: this.abort.signal });
    if (!resp.ok) throw new Error(`${url}: HTTP ${resp.status}`);
    this.parser = parser;
    if (source.head) {
      // an MP4 talk's full head images arrive on their own request, while the talk plays
      // (the first frame is drawn with the previews); any in before the header wait
      this._lateAssets = [];
      // the full images are asked for once the first frame is drawn (_drawAt), so that
      // they do not share the link with the talk's first samples
      this._headImages = () => source.head.loadImages();
      source.head.onAsset((ev) => {
        if (generation !== this.generation) return;
        if (this._lateAssets) this._lateAssets.push(ev);
        else this._queueAsset(ev);
      });
    }
    const reader = resp.body.getReader();
    this.autoplay = autoplay;
    for (;;) {
      const { done, value } = await reader.read();
      if (generation !== this.generation) {
        reader.cancel();
        throw new Error(`loading ${url} was superseded by another load`);
      }
      if (done) break;
      this.stats.bytes += value.length;
      for (let pos = 0; pos < value.length;) {
        const n = Math.min(parser.free, value.length - pos);
        const events = parser.push(value.subarray(pos, pos + n));
        pos += n;
        for (const ev of events) {
          await this._event(ev);
          if (generation !== this.generation) return this.stats;
        }
      }
    }
    for (const ev of parser.close()) await this._event(ev);
    if (source.head) {
      source.head.loadImages(); // if no frame was drawn yet
      await source.head.done;
      await this._assetChain;
    }
    this.ended = true;
    if (this.speech) await this.speech.flush();
    if (parser.error) this.stats.errors.push(parser.error.message);
    this._maybeStart();
    return this.stats;
  }

  async _event(ev) {
    if (ev.type === "model") {
      this._prepared = this._prepare(ev.data);
      this._prepared.catch(() => {}); // a failure is reported where the header awaits it
    }
    else if (ev.type === "header") await this._header(ev);
    else if (ev.type === "media") this._media(ev);
    else if (ev.type === "asset") await this._asset(ev);
    else if (ev.type === "drop") this.stats.drops.push(ev);
  }

  /** The head and its animator from the head-model blob: started when the HeadModel packet
   * is in, so that the animator's set-up (RBF influence matrices) overlaps the rest of the
   * header's bytes. */
  async _prepare(model) {
    const head = await parseHeadModel(model, this.genericTopology);
    return { head, animator: new FaceAnimator(head, await this.rig, this.tables) };
  }

  async _header(ev) {
    this.info = ev.info;
    this.stats.headerBytes = ev.headerBytes;
    this.stats.headerAt = performance.now();
    const a = ev.assets;
    if (!a.model) throw new Error("the talk carries no head model");
    const prepared = await (this._prepared || this._prepare(a.model));
    const head = prepared.head;
    this.head = head;
    const r = this.renderer;
    const photo = await image(a.texture, "image/jpeg");
    const alpha = a.alpha && a.alpha.length ? await image(a.alpha, "image/png") : null;
    this.photo = photo;
    this.talkBackground = a.background && a.background.length
      ? await image(a.background, "image/jpeg") : null;
    const colour = r.texture(photo);
    const alphaTex = alpha ? r.texture(alpha) : null;
    this.alphaTexture = alphaTex;
    this.alphaImage = alpha;
    this.animator = prepared.animator;
    const anim = this.animator;
    const neutral = anim.meshes(null);
    // the interior's atlas and the mask's photo are made from the portrait's pixels (the
    // previews first: _refine makes them again from the full images)
    this.portrait = anim.portrait(photo, alpha);
    // Draw order of FaceAnimator.meshes: image plane (with the alpha table), face mask
    // (photo texture, without the eye openings, its rim fading in), interior (mouth and
    // eyeballs).
    this.planeMesh = r.mesh({ vertices: neutral.plane, triangles: anim.planeTriangles,
      uv: anim.planeUv, colour, alpha: alphaTex, dynamic: true });
    this.cavityMesh = r.mesh({ vertices: neutral.cavity, triangles: anim.cavityTriangles,
      uv: anim.cavityUv, colour: r.texture(anim.cavityImage(this.portrait.rgb,
        this.portrait.alpha)), dynamic: true });
    const maskPhoto = anim.maskPhoto(this.portrait.rgb);
    // the mask fades into the image plane over a band inside its rim (alpha table)
    const maskAlpha = anim.maskAlpha();
    this.maskMesh = r.mesh({ vertices: neutral.mask, triangles: anim.maskTriangles, uv: head.uv,
      colour: maskPhoto ? r.texture(maskPhoto) : colour,
      alpha: maskAlpha ? r.texture(maskAlpha) : null, dynamic: true });
    this.meshes = [this.planeMesh, this.maskMesh, this.cavityMesh];
    // the rigid accessories' overlay (glasses), drawn last: it blends over the mask
    this.rigidMesh = null;
    if (neutral.rigid) {
      this.rigidMesh = r.mesh({ vertices: neutral.rigid, triangles: anim.rigidTriangles,
        uv: anim.rigidUv, colour, alpha: r.texture(anim.rigidAlpha()), dynamic: true });
      this.meshes.push(this.rigidMesh);
    }
    const cam = this.animator.rig.camera;
    r.setCamera({ ...cam, near: 1 });
    if (!this.backgroundChoice) r.setBackground(this.talkBackground || [128, 128, 128]);
    else this.setBackground(this.backgroundChoice);
    this.decodeFap = this.info.fapCodec ? fapDecoder(this.info, this.tables) : null;
    this.fapStream = Boolean(this.info.fapFlags & FAP_FLAG_BYTE_STREAM);
    if (this.info.speechCodec) {
      this.speech = new SpeechPlayer(this.ctx, this.clock, this.info);
    }
    const late = this._lateAssets;
    this._lateAssets = null;
    for (const e of late || []) this._queueAsset(e);
  }

  /** Apply a full head image that came on its own request (an MP4 talk's head), after the
   * ones before it. */
  _queueAsset(ev) {
    this._assetChain = this._assetChain.then(() => this._asset(ev))
      .catch((e) => this.stats.errors.push(`${ev.key}: ${e.message}`));
  }

  /** A full header image replaces its preview (version 3): the textures are swapped, the
   * interior's atlas and the mask's photo made again from it, and the picture redrawn. */
  async _asset(ev) {
    if (!this.animator) return;
    const r = this.renderer;
    const anim = this.animator;
    const bitmap = await image(ev.data, ev.key === "alpha" ? "image/png" : "image/jpeg");
    if (ev.key === "texture" || ev.key === "alpha") {
      const oldPhoto = this.planeMesh.colour;
      const oldMask = this.maskMesh.colour;
      if (ev.key === "texture") {
        const colour = r.texture(bitmap);
        this.planeMesh.colour = colour;
        if (this.rigidMesh) this.rigidMesh.colour = colour;
        this.photo = bitmap;
        if (this.backgroundChoice === "photo") r.setBackground(bitmap);
      } else {
        const old = this.alphaTexture;
        this.alphaTexture = r.texture(bitmap);
        this.alphaImage = bitmap;
        if (this.planeMesh.alpha) this.planeMesh.alpha = this.alphaTexture;
        if (old) r.gl.deleteTexture(old);
      }
      // the interior's colours come from the portrait and its alpha table, the mask's
      // photo under the accessories from the portrait
      this.portrait = anim.portrait(this.photo, this.alphaImage);
      const oldCavity = this.cavityMesh.colour;
      this.cavityMesh.colour = r.texture(anim.cavityImage(this.portrait.rgb,
        this.portrait.alpha));
      r.gl.deleteTexture(oldCavity);
      if (ev.key === "texture") {
        const maskPhoto = anim.maskPhoto(this.portrait.rgb);
        this.maskMesh.colour = maskPhoto ? r.texture(maskPhoto) : this.planeMesh.colour;
        if (oldMask !== oldPhoto) r.gl.deleteTexture(oldMask);
        r.gl.deleteTexture(oldPhoto);
      }
    } else if (ev.key === "background") {
      this.talkBackground = bitmap;
      if (!this.backgroundChoice || this.backgroundChoice === "talk") r.setBackground(bitmap);
    }
    this.stats.refinedAt[ev.key] = performance.now();
    // the picture on screen, if there is one yet, gets the full image
    if (this.stats.lastIndex >= 0) this._redraw();
  }

  _media(ev) {
    if (this.speech && ev.speech.length) this.speech.push(ev.speech);
    for (const unit of ev.faps) {
      try {
        const decoded = this.decodeFap(unit);
        if (Array.isArray(decoded)) {
          for (const [number, frame] of decoded) this.frames[number] = frame;
        } else {
          this.frames[unit.index] = decoded;
        }
      } catch (e) {
        this.stats.errors.push(`FAP unit ${unit.index}: ${e.message}`);
      }
    }
    this._maybeStart();
  }

  _maybeStart() {
    // autoplay starts a talk once: a later pause is the user's
    if (!this.autoplay || this.clock.started || !this.info) return;
    if (this.receivedS >= START_AHEAD_S || this.ended) this.resume();
  }

  /** Seconds of talk received so far: the decoded FAP frames' span, the whole talk at the
   * stream's end. Playback and seeking stay within it. */
  get receivedS() {
    if (!this.info) return 0;
    const framesS = this.frames.length / (this.info.fapRate || 25);
    return this.ended ? Math.max(framesS, (this.info.durationMs || 0) / 1000) : framesS;
  }

  /** Talk time (s) of the picture: the audio clock's while playing (the run's start point
   * until its speech begins), where playback stopped otherwise. */
  get currentTime() {
    return this.playing ? Math.max(this.clock.now(), this.clock.from) : this.position;
  }

  /** Play from the current position; at the end of a fully received talk, from its start. */
  resume() {
    if (this.playing || !this.info) return;
    const end = this.ended && this.position >= this.receivedS;
    this._run(end ? 0 : this.position);
  }

  /** Stop sound and picture at the current time (resume() goes on from there). */
  pause() {
    if (!this.playing) return;
    this.position = Math.min(this.currentTime, this.receivedS);
    this._halt();
    this._drawAt(this.position);
  }

  /** Go to talk time `t` (s), clamped to [0, what has been received]; playing goes on from
   * there, paused shows its frame. Returns the time gone to. */
  seek(t) {
    if (!this.info) return 0;
    const to = Math.min(Math.max(Number(t) || 0, 0), this.receivedS);
    if (this.playing) {
      this._run(to);
    } else {
      this.position = to;
      this._drawAt(to);
    }
    return to;
  }

  /** Start the clock, the speech and the drawing loop at talk time `from`. */
  _run(from) {
    this.playing = true;
    this.stats.finished = false;
    if (this.ctx.state === "suspended") this.ctx.resume();
    this.clock.start(START_DELAY_S, from);
    if (this.speech) this.speech.start();
    // the new time's picture at once, not after the start delay
    this._drawAt(from);
    // one loop at a time: a loop of an earlier run ends at its next tick
    const loop = (this._loop = {});
    const tick = () => {
      if (!this.playing || this._loop !== loop) return;
      this.drawNow();
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  /** End the run: the loop stops at its next tick, the speech now; the picture stays. */
  _halt() {
    this.playing = false;
    if (this.speech) this.speech.stop();
  }

  /** The decoded frame to show at talk time t (s): the last one at or before t. */
  frameAt(t) {
    let i = Math.min(Math.floor(t * (this.info.fapRate || 25) + 1e-9), this.frames.length - 1);
    while (i >= 0 && !this.frames[i]) i--;
    return i;
  }

  /** Draw the frame that is audible now; records the audio time and the frame's pts. */
  drawNow() {
    const t = this.clock.now();
    // before the run's speech begins, its start frame (drawn by _run) stays
    if (t === null || t < this.clock.from) return;
    const durationS = (this.info.durationMs || 0) / 1000;
    if (this.ended && t > durationS + 0.25) {
      // the talk is over: stop the loop, keep the last picture
      this.position = this.receivedS;
      this._halt();
      this.stats.finished = true;
      return;
    }
    if (!this._drawAt(t)) return;
    // what is on screen against what is heard, at every animation tick
    if (this.stats.avLog.length < 100000) {
      this.stats.avLog.push([t, this.stats.lastIndex / (this.info.fapRate || 25),
        performance.now()]);
    }
  }

  /** Show the frame of talk time t; false when there is none yet. */
  _drawAt(t) {
    const i = this.frameAt(t);
    if (i < 0) return false;
    // Draw only when the picture changes (a new FAP frame, a new control setting): the
    // compositor then has at most the FAP rate of new frames to show.
    if (i !== this.stats.lastIndex || this._dirty) {
      const t1 = performance.now();
      const m = this.animator.meshes(this.frames[i], this.expressionOverride);
      this.renderer.updateVertices(this.planeMesh, m.plane);
      this.renderer.updateVertices(this.cavityMesh, m.cavity);
      this.renderer.updateVertices(this.maskMesh, m.mask);
      if (this.rigidMesh) this.renderer.updateVertices(this.rigidMesh, m.rigid);
      this._dirty = false;
      this.renderer.draw(this.meshes);
      this.stats.drawMs += performance.now() - t1;
      this.stats.framesDrawn++;
      this.stats.lastIndex = i;
      if (this.stats.firstFrameAt === null) {
        this.stats.firstFrameAt = performance.now();
        // whether the first picture already had the full texture (false: its preview)
        this.stats.firstFrameRefined = "texture" in this.stats.refinedAt;
        if (this._headImages) this._headImages();
      }
    }
    return true;
  }

  /** A control changed the picture: while playing the loop redraws, otherwise draw now. */
  _redraw() {
    this._dirty = true;
    if (!this.playing && this.animator) this._drawAt(this.position);
  }

  /** The paper's emotion slider (Fig. 6): expression 0..6 at intensity 0..63 over the talk's
   * own FAP 2; null gives the talk's expression back. */
  setExpression(select, intensity) {
    this.expressionOverride = select === null ? null : { select, intensity };
    this._redraw();
  }

  /** Background: "talk" (the talk's own, if any), "photo" (no replacement), an RGB array,
   * or an ImageBitmap. */
  setBackground(choice) {
    this.backgroundChoice = choice;
    if (!this.photo) return;
    const r = this.renderer;
    if (choice === "photo") {
      r.setBackground(this.photo);
      this.planeMesh.alpha = null;
    } else {
      this.planeMesh.alpha = this.alphaTexture;
      if (choice === "talk") r.setBackground(this.talkBackground || [128, 128, 128]);
      else r.setBackground(choice);
    }
    this._redraw();
  }
}
