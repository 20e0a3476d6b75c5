"""Audio/visual sync of the browser player, measured from what is seen and heard.

A *sync talk* is silence with 1 kHz tone bursts at known talk times and FAPs that open the
jaw (FAP 3 ``open_jaw``) on exactly the frames of those bursts. Played in the browser, the
page records (:data:`RECORD_JS`) what its Web Audio graph plays, block by block with the
context time of each block, and (:data:`WATCH_JS`) reads back every picture the player
draws: a 2D canvas copies the mouth region of the WebGL canvas right after the draw (the
only moment its drawing buffer can be read), and the picture is stamped with the start of
the next animation frame, by which it has been presented, as the context time audible at
that instant (``AudioContext.getOutputTimestamp``).
:func:`sync_offsets` pairs every sound onset in the recording with the mouth opening seen
nearest to it: offset = seen − heard (s), positive when the picture lags the sound.

Nothing here takes the player's own clock or frame choice as given: the two time series are
the recorded samples and the read-back pixels, both on the AudioContext's time line.
Used by ``tests/test_web_sync.py`` and ``benchmarks/web.py``.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mpeg4fa.container.payloads import fap_track, head_assets
from mpeg4fa.container.talk import Talk
from mpeg4fa.container.vrt import mux_vrt
from mpeg4fa.errors import ParameterError
from mpeg4fa.fap.sequence import FapSequence
from mpeg4fa.speech.codecs import encode_speech
from mpeg4fa.web.browser import BrowserError

__all__ = ["BURST_FRAMES", "BURST_HZ", "FPS", "ONSET_LEVEL", "OPEN_FRAME", "OPEN_JAW",
           "PAIR_WINDOW_S", "PLAY_JS", "QUIET_S", "RECORD_JS", "SPEECH_RATE", "STALL_LOOKBACK_S",
           "SYNC_BURSTS", "SYNC_SECONDS", "WATCH_JS", "SyncResult", "mouth_openings",
           "play_sync_talk", "sound_onsets", "sync_offsets", "sync_talk"]

if TYPE_CHECKING:
    from mpeg4fa.web.browser import Browser

FPS = 25.0
#: The sync talk of the test and the benchmark: a burst every 0.4 s, 4.4 s long; frame 10
#: (0.4 s) has the mouth open.
SYNC_BURSTS = [0.4 * k for k in range(1, 11)]
SYNC_SECONDS = 4.4
OPEN_FRAME = 10
#: Sample rate of the sync talk's speech before Opus coding (Hz).
SPEECH_RATE = 8000
#: Tone bursts: 1 kHz, amplitude 0.5, three FAP frames (120 ms) long.
BURST_HZ = 1000.0
BURST_FRAMES = 3
#: open_jaw on the burst frames (MNS units; ~1 mouth-nose separation: a wide-open mouth).
OPEN_JAW = 1000
#: A recorded sample louder than this starts a sound when the 30 ms before it were quieter.
ONSET_LEVEL = 0.05
QUIET_S = 0.030
#: A sound onset and a mouth opening further apart than this are not the same event (s).
PAIR_WINDOW_S = 0.3
#: An animation frame that comes over 30 ms after the one before marks a stall of the page
#: (on a shared machine the browser is not always scheduled); an event with a stall between
#: its sound and its picture, or up to 40 ms before its sound, is *stalled*.
STALL_LOOKBACK_S = 0.040


def sync_talk(bursts_s: list[float], seconds: float, shift_s: float = 0.0,
              title: str = "sync talk", container: str = "vrt") -> bytes:
    """A VRT talk (Opus speech, arithmetic-coded FAPs, the default head) of ``seconds``
    whose jaw opens for 120 ms at each of ``bursts_s`` (talk times, multiples of the 40 ms
    frame period) and whose speech has a 120 ms tone burst at each time − ``shift_s`` (a
    nonzero ``shift_s`` builds a talk that is out of sync on purpose). ``container="mp4"``:
    the same FAPs and speech as an MP4 talk (FBA track, Opus track; no head, no video)."""
    from mpeg4fa.animation.individualise import default_head

    n = int(round(seconds * FPS))
    seq = FapSequence.empty(n, FPS)
    seq.mask[:, 2] = True  # FAP 3 open_jaw, every frame
    pcm = np.zeros(int(round(seconds * SPEECH_RATE)))
    burst = int(round(BURST_FRAMES / FPS * SPEECH_RATE))
    tone = 0.5 * np.sin(2 * np.pi * BURST_HZ * np.arange(burst) / SPEECH_RATE)
    for t in bursts_s:
        frame = int(round(t * FPS))
        if abs(frame / FPS - t) > 1e-9:
            raise ParameterError(f"burst at {t} s is not on a frame boundary")
        seq.values[frame:frame + BURST_FRAMES, 2] = OPEN_JAW
        at = int(round((t - shift_s) * SPEECH_RATE))
        pcm[at:at + burst] = tone
    if container == "mp4":
        from mpeg4fa.container.mp4.talk import mux_talk, speech_track
        from mpeg4fa.container.payloads import fap_stream_bytes

        return mux_talk(fap_stream_bytes(fap_track(seq)), speech_track(pcm, SPEECH_RATE, "opus"))
    if container != "vrt":
        raise ParameterError(f"sync talk container must be vrt or mp4, not {container!r}")
    speech = encode_speech(pcm, SPEECH_RATE, "opus")
    return mux_vrt(Talk(speech, fap_track(seq), head_assets(default_head()), title))


#: Page script: ``record()`` taps the speech output, ``recording()`` returns what it played
#: as {start (context time of sample 0), rate, pcm (base64 float32)}; ``until(cond)``.
RECORD_JS = """
  const p = window.mpeg4fa.player;
  // the recorder's module is added once to the page's AudioContext, which tests share
  window.recorderModule = window.recorderModule || p.ctx.audioWorklet.addModule(
    URL.createObjectURL(new Blob([`class Rec extends AudioWorkletProcessor {
      process(inputs) {
        // no input channel when nothing plays (paused): a silent block keeps the timeline
        const ch = inputs[0][0] || new Float32Array(128);
        this.port.postMessage([currentTime, ch.slice(0)]); return true; } }
      registerProcessor('rec', Rec);`], { type: 'text/javascript' })));
  await window.recorderModule;
  const blocks = [];
  // record what the talk's speech output plays, with the context time of each block
  const record = () => {
    const rec = new AudioWorkletNode(p.ctx, 'rec');
    rec.port.onmessage = (e) => blocks.push(e.data);
    p.speech.output.connect(rec);
    const sink = new GainNode(p.ctx, { gain: 0 });  // keeps the recorder pulled
    rec.connect(sink).connect(p.ctx.destination);
  };
  // the blocks are contiguous from the first: sample n was played at start + n / rate
  const recording = () => {
    const pcm = new Float32Array(blocks.reduce((n, b) => n + b[1].length, 0));
    let at = 0;
    for (const b of blocks) { pcm.set(b[1], at); at += b[1].length; }
    let s = ''; const u8 = new Uint8Array(pcm.buffer);
    for (let i = 0; i < u8.length; i += 8192) {
      s += String.fromCharCode(...u8.subarray(i, i + 8192));
    }
    return { start: blocks.length ? blocks[0][0] : null, rate: p.ctx.sampleRate,
             pcm: btoa(s) };
  };
  const until = async (cond) => {
    while (!cond()) await new Promise((r) => setTimeout(r, 20));
  };
"""

#: Page script (after RECORD_JS and a loaded sync talk): ``watch()`` finds the mouth region
#: (pixels differing between a closed and an open frame) and its *level* (mean difference
#: from the closed still, per channel: 0 closed) in the closed and the open still,
#: and starts reading back every picture drawn; ``seen()`` returns
#: {box, closed, open, samples: [[context time audible when presented (the next animation
#: frame's start), level, context time audible when drawn], ...], stalls: [[context time,
#: ms], ...] (animation frames that came over STALL_MS after the one before),
#: frameMs: mean animation frame interval}. ``arguments[0]`` = an open frame's index.
WATCH_JS = """
  const STALL_MS = 30;
  const grab = document.createElement('canvas');
  const g = grab.getContext('2d', { willReadFrequently: true });
  const still = (i) => {
    const m = p.animator.meshes(p.frames[i], null);
    p.renderer.updateVertices(p.planeMesh, m.plane);
    p.renderer.updateVertices(p.cavityMesh, m.cavity);
    p.renderer.updateVertices(p.maskMesh, m.mask);
    if (p.rigidMesh) p.renderer.updateVertices(p.rigidMesh, m.rigid);
    p.renderer.draw(p.meshes);
    return p.renderer.pixels();
  };
  const W = p.canvas.width, H = p.canvas.height;
  const shut = still(0), wide = still(arguments[0]);
  let x0 = W, y0 = H, x1 = -1, y1 = -1;
  for (let y = 0; y < H; y++) for (let x = 0; x < W; x++) {
    const k = 4 * (y * W + x);
    if (Math.abs(shut[k] - wide[k]) + Math.abs(shut[k + 1] - wide[k + 1]) > 80) {
      x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
    }
  }
  const box = [x0, y0, x1 - x0 + 1, y1 - y0 + 1];
  grab.width = box[2]; grab.height = box[3];
  // how far the mouth region of what the canvas shows is from the closed mouth: mean
  // absolute difference per channel from the closed still (0 = closed)
  let ref = null;
  const level = () => {
    g.drawImage(p.canvas, box[0], box[1], box[2], box[3], 0, 0, box[2], box[3]);
    const d = g.getImageData(0, 0, box[2], box[3]).data;
    if (ref === null) ref = d.slice();
    let s = 0;
    for (let k = 0; k < d.length; k += 4) {
      s += Math.abs(d[k] - ref[k]) + Math.abs(d[k + 1] - ref[k + 1])
        + Math.abs(d[k + 2] - ref[k + 2]);
    }
    return s / (3 * box[2] * box[3]);
  };
  still(0);
  const closed = level();
  still(arguments[0]);
  const open = level();
  still(0);
  const samples = [];
  const stalls = [];
  let ticks = 0;
  let first = null;
  let last = null;
  let watching = true;
  let pending = null;
  const watch = () => {
    // The drawing buffer can be read only in the task that drew it (preserveDrawingBuffer
    // is false): every draw of the player is read back at once, and is stamped with the
    // start of the next animation frame, by which the compositor has presented it.
    const audible = () => {
      const ts = p.ctx.getOutputTimestamp();
      return ts.contextTime + (performance.now() - ts.performanceTime) / 1000;
    };
    const draw = p.renderer.draw.bind(p.renderer);
    p.renderer.draw = (meshes) => {
      draw(meshes);
      if (watching) pending = [level(), audible()];
    };
    const tick = () => {
      if (!watching) return;
      const now = performance.now();
      if (pending !== null) {
        samples.push([audible(), pending[0], pending[1]]);
        pending = null;
      }
      if (first === null) first = now;
      // the page got no animation frame for a while (the machine was busy elsewhere)
      if (last !== null && now - last > STALL_MS) stalls.push([audible(), now - last]);
      last = now;
      ticks++;
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  };
  const seen = () => {
    watching = false;
    const frameMs = ticks > 1 ? (performance.now() - first) / (ticks - 1) : null;
    return { box, closed, open, samples, frameMs, stalls };
  };
"""


@dataclass
class SyncResult:
    """Offsets (s, seen − heard) of the events paired in one run, and what was found."""

    offsets: np.ndarray  # one per sound onset, in the order heard (NaN: no picture paired)
    heard: np.ndarray  # context times of the sound onsets
    seen: np.ndarray  # context times of the mouth openings
    frame_ms: float  # mean animation frame interval of the run
    stalled: np.ndarray  # per event: the page had no animation frame for over 30 ms in it
    unheard: np.ndarray  # context times of mouth openings paired with no sound

    @property
    def mean_ms(self) -> float:
        return float(self.offsets.mean() * 1000)

    @property
    def worst_ms(self) -> float:
        """The offset of largest magnitude (signed), ms."""
        return float(self.offsets[np.abs(self.offsets).argmax()] * 1000)

    def unstalled(self) -> SyncResult:
        """The events during which the page had its animation frames."""
        keep = ~self.stalled
        return SyncResult(self.offsets[keep], self.heard[keep], self.seen[keep],
                          self.frame_ms, self.stalled[keep], self.unheard)


def sound_onsets(rec: dict) -> np.ndarray:
    """Context times (s) at which the recording ``rec`` (of RECORD_JS) goes from 30 ms of
    quiet to a sample above ONSET_LEVEL."""
    pcm = np.abs(np.frombuffer(base64.b64decode(rec["pcm"]), np.float32))
    loud = np.flatnonzero(pcm > ONSET_LEVEL)
    if not len(loud):
        return np.zeros(0)
    quiet = int(QUIET_S * rec["rate"])
    starts = loud[np.concatenate([[True], np.diff(loud) > quiet])]
    return rec["start"] + starts / rec["rate"]


def mouth_openings(seen: dict) -> np.ndarray:
    """Context times (s) of the presented pictures in which the mouth region turns
    from closed to open (its level crosses halfway between the closed and open stills)."""
    samples = np.array(seen["samples"]).reshape(-1, 3)
    half = (seen["closed"] + seen["open"]) / 2
    is_open = samples[:, 1] > half
    turns = np.flatnonzero(is_open[1:] & ~is_open[:-1]) + 1
    return samples[turns, 0]


def sync_offsets(rec: dict, seen: dict) -> SyncResult:
    """Pair each sound onset with the nearest mouth opening within PAIR_WINDOW_S (each
    opening used once); an onset without one has offset NaN. An event is *stalled* when an
    animation frame came late between its sound and its picture, or up to
    STALL_LOOKBACK_S before its sound (a late frame delays the picture due then)."""
    heard, opened = sound_onsets(rec), mouth_openings(seen)
    paired = np.full(len(heard), np.nan)
    free = np.ones(len(opened), bool)
    for k, t in enumerate(heard):
        near = np.flatnonzero(free & (np.abs(opened - t) <= PAIR_WINDOW_S))
        if len(near):
            j = near[np.abs(opened[near] - t).argmin()]
            paired[k], free[j] = opened[j], False
    stalls = np.array([t for t, _ in seen["stalls"]])
    ends = np.where(np.isnan(paired), heard + PAIR_WINDOW_S, np.fmax(paired, heard))
    starts = np.fmin(np.nan_to_num(paired, nan=np.inf), heard) - STALL_LOOKBACK_S
    stalled = np.array([((stalls > a) & (stalls <= b)).any() for a, b in zip(starts, ends,
                                                                             strict=True)],
                       bool)
    return SyncResult(paired - heard, heard, paired, float(seen["frameMs"] or 0), stalled,
                      opened[free])


#: Page script: play the sync talk ``arguments[1]`` from 0, pause at 1.75 s for 0.4 s,
#: resume to 2.96 s, seek to 0.2 s, play to 1.4 s.
PLAY_JS = RECORD_JS + """
  p.canvas.width = 256; p.canvas.height = 256;
  await p.load(arguments[1], { autoplay: false });
  await p.speech.flush();
""" + WATCH_JS + """
  record();
  watch();
  const marks = {};
  p.resume();
  await until(() => p.currentTime >= 1.75);
  p.pause();
  marks.paused = p.ctx.currentTime;
  await new Promise((r) => setTimeout(r, 400));
  p.resume();
  marks.resumed = p.ctx.currentTime;
  await until(() => p.currentTime >= 2.96);
  p.seek(0.2);
  marks.sought = p.ctx.currentTime;
  await until(() => p.currentTime >= 1.4);
  p.pause();
  return { rec: recording(), seen: seen(), marks,
           errors: p.stats.errors.concat(p.speech.errors) };
"""


def play_sync_talk(page: Browser, url: str) -> tuple[SyncResult, np.ndarray, dict]:
    """Play the sync talk at ``url`` (:func:`sync_talk` of SYNC_BURSTS) in ``page`` from 0,
    pause at 1.75 s for 0.4 s, resume to 2.96 s, seek to 0.2 s, play to 1.4 s; return the
    sync result, each event's phase (start, resume, seek) and the context times of the
    pause, the resume and the seek."""
    r = page.run_async(PLAY_JS, OPEN_FRAME, url)
    if r["errors"] or not r["seen"]["open"] > 20:  # the open mouth must be a visible change
        raise BrowserError(f"sync run failed: {r['errors']}, open level {r['seen']['open']}")
    seen = r["seen"]
    result = sync_offsets(r["rec"], seen)
    marks = r["marks"]
    phase = np.select([result.heard < marks["paused"], result.heard < marks["sought"]],
                      ["start", "resume"], "seek")
    if (result.heard < marks["resumed"]).sum() != (phase == "start").sum():
        raise BrowserError("sync run: a sound was heard while paused")
    return result, phase, marks
