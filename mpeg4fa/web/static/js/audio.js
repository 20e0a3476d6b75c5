// Speech through Web Audio, and the audio clock the animation follows.
//
// Opus frames (VRT speech packets, one per slot of `frameMs`) are decoded with WebCodecs'
// AudioDecoder and scheduled as AudioBufferSourceNodes at their slot times on the
// AudioContext clock. Slot i starts at i·frameMs − pre-skip (the OpusHead pre-skip, 48 kHz
// samples): the timing mpeg4fa.speech.codecs.decode_speech uses. Slots missing from the stream
// (silence dropped by the encoder) are silent. G.723.1 talks are asked from the server as Opus
// (`?speech=opus`): browsers have no G.723.1 decoder.
//
// MP4 talks (mp4.js) give each frame its own presentation time and duration (the edit
// list's, in seconds) and the decoder configuration (`info.speechDecoder`: Opus, or AAC with
// its AudioSpecificConfig); frames are then placed at those times instead of their slots.
//
// Every decoded frame is kept for the talk (48 kHz float samples, ~11.5 MB a minute), so
// that playback can start again at any talk time after a pause or a seek without decoding
// anew; the sources scheduled for the current run are kept too, to silence them.

const OPUS_RATE = 48000;

function opusPreskip(config) {
  const magic = String.fromCharCode(...config.subarray(0, 8));
  return config.length >= 12 && magic === "OpusHead" ? config[10] | (config[11] << 8) : 0;
}

/** The talk clock: seconds of talk time, from the AudioContext's output timestamp. */
export class AudioClock {
  constructor(ctx) {
    this.ctx = ctx;
    this.t0 = null;
    this.from = 0;
  }

  /** Start talk time `from` (s) `delay` seconds from now; returns the context time of talk
   * time 0. */
  start(delay = 0.15, from = 0) {
    this.t0 = this.ctx.currentTime + delay - from;
    // what plays is from here on: speech before it is not heard in this run
    this.from = from;
    return this.t0;
  }

  get started() {
    return this.t0 !== null;
  }

  /** Talk time (s) of the sample leaving the speakers now (null before start). */
  now() {
    if (this.t0 === null) return null;
    const ts = this.ctx.getOutputTimestamp ? this.ctx.getOutputTimestamp() : null;
    let t = this.ctx.currentTime;
    if (ts && ts.contextTime !== undefined && ts.performanceTime > 0) {
      // contextTime is what is audible at performanceTime; move it on to now
      t = ts.contextTime + (performance.now() - ts.performanceTime) / 1000;
    }
    return t - this.t0;
  }
}

export class SpeechPlayer {
  /** `info`: the VRT StreamInfo (speechCodec, speechFrameMs, speechConfig), or an MP4
   * talk's (with speechDecoder). */
  constructor(ctx, clock, info) {
    if (info.speechCodec !== "opus" && !info.speechDecoder) {
      throw new Error(`speech codec ${info.speechCodec} cannot be played; ask for ?speech=opus`);
    }
    this.ctx = ctx;
    this.clock = clock;
    this.frameS = info.speechFrameMs / 1000;
    this.offsetS = -opusPreskip(info.speechConfig) / OPUS_RATE;
    this.chunks = [];
    this.sources = new Set();
    this.running = false;
    // Talk times and lengths (s) of the frames handed to the decoder, in order: Opus (and
    // AAC) give one output per packet, and Chromium stamps outputs by its own sample count,
    // which ignores the gaps of dropped silent frames, so outputs are matched to inputs by
    // order instead.
    this.slots = [];
    this.decoded = 0;
    this.scheduled = 0;
    this.late = 0;
    this.errors = [];
    this.gain = ctx.createGain();
    this.gain.connect(ctx.destination);
    this.output = this.gain;
    this.decoder = new AudioDecoder({
      output: (data) => this._output(data),
      error: (e) => this.errors.push(String(e)),
    });
    this.decoder.configure(info.speechDecoder
      || { codec: "opus", sampleRate: OPUS_RATE, numberOfChannels: 1 });
  }

  static async supported() {
    if (typeof AudioDecoder === "undefined") return false;
    const r = await AudioDecoder.isConfigSupported({ codec: "opus", sampleRate: OPUS_RATE,
      numberOfChannels: 1 });
    return r.supported;
  }

  /** Frames {index, data} (slot `index`), or {index, data, time, duration} (seconds). */
  push(frames) {
    for (const f of frames) {
      const when = f.time === undefined ? f.index * this.frameS + this.offsetS : f.time;
      this.slots.push({ when, length: f.duration === undefined ? this.frameS : f.duration });
      this.decoder.decode(new EncodedAudioChunk({ type: "key",
        timestamp: Math.round(when * 1e6), data: f.data }));
    }
  }

  async flush() {
    await this.decoder.flush();
  }

  _output(data) {
    const slot = this.slots.shift();
    const rate = data.sampleRate;
    const pcm = new Float32Array(data.numberOfFrames);
    data.copyTo(pcm, { planeIndex: 0, format: "f32-planar" });
    data.close();
    if (slot === undefined) return;
    // like mpeg4fa.speech.codecs: a frame's samples fill its own slot and no more
    const n = Math.min(pcm.length, Math.round(rate * slot.length));
    if (n === 0) return;
    const when = slot.when;
    this.decoded++;
    const buffer = new AudioBuffer({ length: n, numberOfChannels: 1, sampleRate: rate });
    buffer.copyToChannel(pcm.subarray(0, n), 0);
    const chunk = { when, buffer };
    this.chunks.push(chunk);
    if (this.running) this._schedule(chunk);
  }

  /** Schedule a decoded chunk on the context clock, for the run started at clock.from. */
  _schedule({ when, buffer }) {
    // a chunk straddling the run's start plays from there, one before it not at all
    let skip = Math.max(0, this.clock.from - when);
    if (skip >= buffer.duration) return;
    let at = this.clock.t0 + when + skip;
    const late = this.ctx.currentTime - at;
    if (late > 0) {
      // arrived too late for its slot: play what is still ahead
      this.late++;
      skip += late;
      at = this.ctx.currentTime;
    }
    if (skip >= buffer.duration) return;
    const src = new AudioBufferSourceNode(this.ctx, { buffer });
    src.connect(this.gain);
    src.onended = () => this.sources.delete(src);
    src.start(at, skip);
    this.sources.add(src);
    this.scheduled++;
  }

  /** Play the speech from clock.from on (after clock.start): the chunks decoded so far, and
   * those decoded later as they come. */
  start() {
    this.stop();
    this.running = true;
    for (const chunk of this.chunks) this._schedule(chunk);
  }

  /** Silence what is scheduled; decoded chunks are kept for the next start. */
  stop() {
    this.running = false;
    for (const src of this.sources) src.stop();
    this.sources.clear();
  }
}
