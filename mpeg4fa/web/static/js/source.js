// Which parser reads a talk: VRT (vrt.js) or MP4 (mp4.js), by the talk's file kind (the
// server serves .vrt and .mp4 files, named so). Both give the player the same events.
//
// VRT: asked for with ?speech=opus (browsers have no G.723.1 decoder); the head travels in
// the talk's header. MP4: asked for as stored (Opus or AAC speech, both decoded with
// WebCodecs); an MP4 carries no head model, so the head the server plays it with comes from
// /api/head/NAME — a VRT stream of header packets only, read with the VRT parser.

import { Mp4TalkParser } from "./mp4.js";
import { VrtParser } from "./vrt.js";

/** "mp4" or "vrt" from the talk's URL (`/talks/NAME.mp4`, ...). */
export function talkKind(url) {
  return /\.mp4(\?|$)/i.test(url) ? "mp4" : "vrt";
}

/** The head assets {model, texture, background, alpha} the server plays talk `url` with. */
export async function fetchHeadAssets(url, signal) {
  const resp = await fetch(url.replace(/^\/talks\//, "/api/head/"), { signal });
  if (!resp.ok) throw new Error(`head of ${url}: HTTP ${resp.status}`);
  const parser = new VrtParser();
  const bytes = new Uint8Array(await resp.arrayBuffer());
  const events = [];
  for (let pos = 0; pos < bytes.length;) {
    const n = Math.min(parser.free, bytes.length - pos);
    events.push(...parser.push(bytes.subarray(pos, pos + n)));
    pos += n;
  }
  events.push(...parser.close());
  const header = events.find((e) => e.type === "header");
  if (!header || !header.assets.model) throw new Error(`head of ${url}: no head model`);
  // a version-3 head stream: the full images (asset events) replace the header's previews
  const assets = { ...header.assets };
  for (const e of events) if (e.type === "asset") assets[e.key] = e.data;
  return assets;
}

/** How to load talk `url`: the URL to fetch and a promise of its parser (`tables`: the
 * FAP tables; `signal` aborts the head's request). An MP4 talk's parser comes once its head
 * has arrived. */
export function talkSource(url, tables, signal) {
  if (talkKind(url) === "mp4") {
    const head = fetchHeadAssets(url, signal);
    head.catch(() => {}); // a failure is reported where the parser is awaited
    return { url, parser: head.then((assets) => new Mp4TalkParser({ head: assets, tables })) };
  }
  const sep = url.includes("?") ? "&" : "?";
  return { url: `${url}${sep}speech=opus`, parser: Promise.resolve(new VrtParser()) };
}
