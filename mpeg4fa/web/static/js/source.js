// Which parser reads a talk: VRT (vrt.js) or MP4 (mp4.js), by the talk's file kind (the
// server serves .vrt and .mp4 files, named so). Both give the player the same events.
//
// VRT: asked for with ?speech=opus (browsers have no G.723.1 decoder); the head travels in
// the talk's header. MP4: asked for as stored (Opus or AAC speech, both decoded with
// WebCodecs); an MP4 carries no head model, so the head the server plays it with comes from
// /api/head/NAME — a VRT stream of the head alone, read with the VRT parser: its header
// (model and previews) before the talk, its full images once the first frame is drawn.

import { Mp4TalkParser } from "./mp4.js";
import { VrtParser } from "./vrt.js";

/** "mp4" or "vrt" from the talk's URL (`/talks/NAME.mp4`, ...). */
export function talkKind(url) {
  return /\.mp4(\?|$)/i.test(url) ? "mp4" : "vrt";
}

/** The head the server plays talk `url` with, in two requests so that the full images do
 * not share the link with the talk's first bytes: `/api/head/NAME?part=header` (head model
 * and previews of its images) at once, `?part=images` (the full images) when `loadImages()`
 * is called — both read by one VRT parser. `header`: a promise of the header's assets
 * {model, texture, background, alpha}; `onAsset(fn)`: `fn` gets every full-image "asset"
 * event; `done`: resolves when the images have been read (after `loadImages()`). */
export function fetchHead(url, signal) {
  const base = url.replace(/^\/talks\//, "/api/head/");
  const parser = new VrtParser();
  let listener = null;
  const early = [];
  let seen = false;
  const handle = (events, resolveHeader) => {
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
  const read = async (part, resolveHeader) => {
    const resp = await fetch(`${base}?part=${part}`, { signal });
    if (!resp.ok) throw new Error(`head of ${url} (${part}): HTTP ${resp.status}`);
    const reader = resp.body.getReader();
    for (;;) {
      const { done: end, value } = await reader.read();
      if (end) return;
      for (let pos = 0; pos < value.length;) {
        const n = Math.min(parser.free, value.length - pos);
        handle(parser.push(value.subarray(pos, pos + n)), resolveHeader);
        pos += n;
      }
    }
  };
  const header = new Promise((resolve, reject) => {
    read("header", resolve).then(() => {
      if (!seen) throw new Error(`head of ${url}: no head model`);
    }).catch(reject);
  });
  let start;
  const asked = new Promise((resolve) => { start = resolve; });
  const done = asked.then(() => header).then(() => read("images", () => {}))
    .then(() => handle(parser.close(), () => {}));
  return {
    header, done,
    loadImages() { start(); },
    onAsset(fn) {
      listener = fn;
      for (const e of early.splice(0)) fn(e);
    },
  };
}

/** How to load talk `url`: the URL to fetch, a promise of its parser (`tables`: the FAP
 * tables; `signal` aborts the head's request) and, for an MP4 talk, its head stream
 * (`fetchHead`). An MP4 talk's parser comes once its head's header (model and previews) has
 * arrived; the full images follow through `head.onAsset` after `head.loadImages()`. */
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
