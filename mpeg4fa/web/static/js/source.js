// Which parser reads a talk: VRT (vrt.js) or MP4 (mp4.js), by the talk's file kind (the
// server serves .vrt and .mp4 files, named so). Both give the player the same events.
//
// VRT: asked for with ?speech=opus (browsers have no G.723.1 decoder); the head travels in
// the talk's header. MP4: asked for as stored (Opus or AAC speech, both decoded with
// WebCodecs); an MP4 carries no head model, so the head the server plays it with comes from
// /api/head/NAME — a VRT stream of the head alone (header with previews, then the full
// images), read with the VRT parser as it arrives.

import { Mp4TalkParser } from "./mp4.js";
import { VrtParser } from "./vrt.js";

/** "mp4" or "vrt" from the talk's URL (`/talks/NAME.mp4`, ...). */
export function talkKind(url) {
  return /\.mp4(\?|$)/i.test(url) ? "mp4" : "vrt";
}

/** The head the server plays talk `url` with, read as it arrives (a version-3 head stream:
 * the header holds the head model and previews of its images, the full images follow).
 * `header`: a promise of the header's assets {model, texture, background, alpha};
 * `onAsset(fn)`: `fn` gets every full-image "asset" event (those already in at once);
 * `done`: resolves when the whole stream has been read. */
export function fetchHead(url, signal) {
  let listener = null;
  const early = [];
  let resolveHeader;
  let rejectHeader;
  const header = new Promise((res, rej) => { resolveHeader = res; rejectHeader = rej; });
  const done = (async () => {
    const resp = await fetch(url.replace(/^\/talks\//, "/api/head/"), { signal });
    if (!resp.ok) throw new Error(`head of ${url}: HTTP ${resp.status}`);
    const parser = new VrtParser();
    let seen = false;
    const handle = (events) => {
      for (const e of events) {
        if (e.type === "header") {
          if (!e.assets.model) throw new Error(`head of ${url}: no head model`);
          seen = true;
          resolveHeader({ ...e.assets });
        } else if (e.type === "asset") {
          if (listener) listener(e);
          else early.push(e);
        }
      }
    };
    const reader = resp.body.getReader();
    for (;;) {
      const { done: end, value } = await reader.read();
      if (end) break;
      for (let pos = 0; pos < value.length;) {
        const n = Math.min(parser.free, value.length - pos);
        handle(parser.push(value.subarray(pos, pos + n)));
        pos += n;
      }
    }
    handle(parser.close());
    if (!seen) throw new Error(`head of ${url}: no head model`);
  })();
  done.catch(rejectHeader); // a failure before the header fails the header's promise
  return {
    header, done,
    onAsset(fn) {
      listener = fn;
      for (const e of early.splice(0)) fn(e);
    },
  };
}

/** How to load talk `url`: the URL to fetch, a promise of its parser (`tables`: the FAP
 * tables; `signal` aborts the head's request) and, for an MP4 talk, its head stream
 * (`fetchHead`). An MP4 talk's parser comes once its head's header (model and previews) has
 * arrived; the full images follow through `head.onAsset`. */
export function talkSource(url, tables, signal) {
  if (talkKind(url) === "mp4") {
    const head = fetchHead(url, signal);
    head.done.catch(() => {}); // a failure is reported where the parser is awaited
    return { url, head,
      parser: head.header.then((assets) => new Mp4TalkParser({ head: assets, tables })) };
  }
  const sep = url.includes("?") ? "&" : "?";
  return { url: `${url}${sep}speech=opus`, head: null, parser: Promise.resolve(new VrtParser()) };
}
