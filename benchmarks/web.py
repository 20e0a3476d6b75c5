"""Web player benchmark: time to first frame over slow links, browser frame rate, and 100
concurrent loopback clients streaming a talk.

Run: ``.venv/bin/python benchmarks/web.py [--json] [--seconds S]``. Uses Debian's Chromium
(headless, WebGL on SwiftShader) through Selenium; links are throttled by Chromium's own
network emulation (DevTools), loopback only. Also saves ``docs/img/player.png``.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import aiohttp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402

from mpeg4fa.animation.individualise import default_head  # noqa: E402
from mpeg4fa.container.payloads import fap_track, head_assets  # noqa: E402
from mpeg4fa.container.talk import Talk  # noqa: E402
from mpeg4fa.container.vrt import mux_vrt  # noqa: E402
from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.speech.audio import load_audio  # noqa: E402
from mpeg4fa.speech.codecs import encode_speech  # noqa: E402
from mpeg4fa.web.browser import Browser  # noqa: E402
from mpeg4fa.web.server import Limits, ServerThread  # noqa: E402
from mpeg4fa.web.sync import (  # noqa: E402
    SYNC_BURSTS,
    SYNC_SECONDS,
    play_sync_talk,
    sync_talk,
)

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "mpeg4fa" / "data" / "demo" / "demo.flac"
SCREENSHOT = ROOT / "docs" / "img" / "player.png"
FPS = 25.0
LINKS_KBIT = (56, 14)
LINK_LATENCY_MS = 100
#: Issue 21's targets: first animated frame (s) per link, and the full-quality face within
#: the time version 2's header needed (its first frame, docs/benchmarks.md before issue 21).
FIRST_FRAME_TARGET_S = {56: 2.0, 14: 6.0}
V2_HEADER_S = {56: 6.22, 14: 24.85}
CLIENTS = 100
CANVAS_SIZES = (256, 512)
SYNC_RUNS = 3


def make_talk(seconds: float) -> bytes:
    """A talk of ``seconds``: the demo speech (Opus) and a 9-FAP arithmetic-coded stream."""
    pcm = load_audio(DEMO, sample_rate=8000)[:int(8000 * seconds)]
    n = int(seconds * FPS)
    t = np.arange(n) / FPS
    seq = FapSequence.empty(n, FPS)
    seq.mask[:, [0, 1, 18, 19, 20, 21, 47, 48, 49]] = True
    seq.viseme[:, 0] = (np.arange(n) // 3) % 15
    seq.viseme[:, 1] = (np.arange(n) // 3 + 1) % 15
    seq.viseme[:, 2] = 42
    seq.expression[:, 0] = 1
    seq.expression[:, 1] = 30
    blink = (np.arange(n) % 60 < 3) * 1000
    for k in (18, 19, 20, 21):
        seq.values[:, k] = blink
    seq.values[:, 47] = (10000 * np.sin(0.7 * t)).astype(int)
    seq.values[:, 48] = (25000 * np.sin(0.5 * t)).astype(int)
    seq.values[:, 49] = (6000 * np.sin(0.3 * t)).astype(int)
    # The head as every muxer carries it (texture scaled to the 256-px budget).
    assets = head_assets(default_head())
    return mux_vrt(Talk(encode_speech(pcm, 8000, "opus"), fap_track(seq, "arith"), assets,
                        "benchmark talk"))


WAIT_FIRST_FRAME = """
  const p = window.mpeg4fa.player;
  const started = performance.now();
  p.load(arguments[1]).catch((e) => p.stats.errors.push(String(e)));
  const waiting = () => performance.now() - started < arguments[0] * 1000;
  while (p.stats.firstFrameAt === null && waiting()) {
    await new Promise((r) => setTimeout(r, 20));
  }
  const firstBytes = p.stats.bytes;
  while (!('texture' in p.stats.refinedAt) && !p.ended && waiting()) {
    await new Promise((r) => setTimeout(r, 20));
  }
  const s = p.stats;
  const at = (t) => (t === null || t === undefined ? null : (t - started) / 1000);
  return { first: at(s.firstFrameAt), header: at(s.headerAt), texture: at(s.refinedAt.texture),
           firstRefined: s.firstFrameRefined, firstBytes, headerBytes: s.headerBytes,
           errors: s.errors };
"""


#: The page is open (its talk list filled): what it loaded, bytes on the wire.
PAGE_READY = """
  while (!window.mpeg4fa || !document.getElementById('talk').options.length) {
    await new Promise((r) => setTimeout(r, 50));
  }
  const nav = performance.getEntriesByType('navigation')[0];
  const res = performance.getEntriesByType('resource');
  return { bytes: nav.transferSize + res.reduce((n, e) => n + e.transferSize, 0),
           files: res.length + 1 };
"""


def time_to_first_frame(url: str, kbit: int, timeout_s: float,
                        talk: str = "/talks/bench.vrt") -> dict:
    """Open the player (unthrottled: the page is loaded once, before a talk is chosen), then
    over a link of ``kbit`` kbit/s time the first drawn frame of ``talk``."""
    with Browser(640, 640) as b:
        b.driver.get(url + "/")
        page = b.run_async(PAGE_READY)
        b.driver.set_network_conditions(offline=False, latency=LINK_LATENCY_MS,
                                        download_throughput=kbit * 1000 // 8,
                                        upload_throughput=kbit * 1000 // 8)
        return {**b.run_async(WAIT_FIRST_FRAME, timeout_s, talk), "page": page}


PLAY_FOR = """
  const p = window.mpeg4fa.player;
  p.canvas.width = p.canvas.height = arguments[1];
  await p.load('/talks/bench.vrt');
  while (!p.playing) await new Promise((r) => setTimeout(r, 20));
  const t0 = p.clock.now();
  const n0 = p.stats.framesDrawn;
  const k0 = p.stats.avLog.length;
  const w0 = performance.now();
  while (p.clock.now() - t0 < arguments[0]) await new Promise((r) => setTimeout(r, 100));
  const frames = p.stats.framesDrawn - n0;
  const ticks = p.stats.avLog.length - k0;
  const wall = (performance.now() - w0) / 1000;
  let t = performance.now();
  for (let i = 0; i < 50; i++) p.animator.meshes(p.frames[i % p.frames.length]);
  const meshMs = (performance.now() - t) / 50;
  t = performance.now();
  for (let i = 0; i < 50; i++) { p.renderer.draw(p.meshes); p.renderer.gl.finish(); }
  const drawMs = (performance.now() - t) / 50;
  return { fps: frames / wall, tickRate: ticks / wall, meshMs, drawMs, errors: p.stats.errors,
           capacityFps: 1000 / (meshMs + drawMs) };
"""


SCREENSHOT_SETTINGS = """
  for (const [id, value] of [['background', '#2d6a9f'], ['expression', '1']]) {
    const el = document.getElementById(id);
    el.value = value;
    el.dispatchEvent(new Event('change'));
  }
  await new Promise((r) => setTimeout(r, 500));
  return true;
"""


def browser_frame_rate(url: str, seconds: float) -> dict[int, dict]:
    """Play the talk on canvases of 256² and 512² pixels; then a screenshot of the page."""
    results = {}
    with Browser(900, 760) as b:
        b.driver.get(url + "/")
        b.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                    "return true;")
        for size in CANVAS_SIZES:
            results[size] = b.run_async(PLAY_FOR, seconds, size)
        b.run_async(SCREENSHOT_SETTINGS)
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        b.driver.save_screenshot(str(SCREENSHOT))
    return results


def measured_sync(url: str, talk: str = "/talks/sync.vrt") -> dict:
    """Offsets between each tone burst heard and the mouth opening seen (mpeg4fa/web/sync.py)
    over SYNC_RUNS runs of the sync scenario (start, pause/resume, seek) on ``talk``, in ms."""
    offsets, stalled, frame_ms = [], [], []
    with Browser(400, 400) as b:
        b.driver.get(url + "/")
        b.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                    "return true;")
        for _ in range(SYNC_RUNS):
            result, _, _ = play_sync_talk(b, talk)
            offsets += (result.offsets * 1000).tolist()
            stalled += result.stalled.tolist()
            frame_ms.append(result.frame_ms)
    ms, stalled = np.array(offsets), np.array(stalled)
    kept = ms[~stalled & np.isfinite(ms)]
    return {"events": len(ms), "stalled": int(stalled.sum()),
            "missed": int((~stalled & ~np.isfinite(ms)).sum()),
            "mean_ms": float(kept.mean()) if len(kept) else None,
            "worst_ms": float(kept[np.abs(kept).argmax()]) if len(kept) else None,
            "all_finite_worst_ms": float(np.nanmax(np.abs(ms))),
            "frame_ms": float(np.mean(frame_ms))}


async def _concurrent(url: str, expected: bytes, clients: int) -> dict:
    errors: list[str] = []
    sizes: list[int] = []

    async def one(session: aiohttp.ClientSession, k: int) -> None:
        headers = {"Range": f"bytes={k * 97}-"} if k % 4 == 3 else {}
        want = expected[k * 97:] if headers else expected
        try:
            async with session.get(url + "/talks/bench.vrt", headers=headers) as r:
                body = await r.read()
                if r.status not in (200, 206) or body != want:
                    errors.append(f"client {k}: status {r.status}, {len(body)} bytes")
                sizes.append(len(body))
        except aiohttp.ClientError as exc:
            errors.append(f"client {k}: {exc}")

    connector = aiohttp.TCPConnector(limit=clients)
    started = time.perf_counter()
    async with aiohttp.ClientSession(connector=connector) as session:
        await asyncio.gather(*(one(session, k) for k in range(clients)))
    seconds = time.perf_counter() - started
    return {"clients": clients, "errors": len(errors), "error_messages": errors[:5],
            "seconds": seconds, "mbyte_per_s": sum(sizes) / seconds / 1e6}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the test talk")
    args = ap.parse_args()
    data = make_talk(args.seconds)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "bench.vrt").write_bytes(data)
        (Path(tmp) / "sync.vrt").write_bytes(sync_talk(SYNC_BURSTS, SYNC_SECONDS))
        with ServerThread(tmp, Limits(max_requests=2 * CLIENTS)) as server:
            # The server builds a talk's animation rig at its first request and caches it:
            # timed here once, the first-frame runs then see a server that has served the
            # talk before.
            t0 = time.perf_counter()
            with urllib.request.urlopen(server.url + "/api/rig/bench.vrt") as r:
                r.read()
            rig_build_s = time.perf_counter() - t0
            req = urllib.request.Request(server.url + "/api/rig/bench.vrt",
                                         headers={"Accept-Encoding": "gzip"})
            with urllib.request.urlopen(req) as r:
                rig_bytes = len(r.read())
            ttff = {}
            for kbit in LINKS_KBIT:
                # bounded: the whole talk at the link's rate, plus a margin
                ttff[kbit] = time_to_first_frame(server.url, kbit,
                                                 8 * len(data) / (kbit * 1000) + 30)
            rates = browser_frame_rate(server.url, min(4.0, args.seconds - 1))
            sync = measured_sync(server.url)
            conc = asyncio.run(_concurrent(server.url, data, CLIENTS))
    header_bytes = ttff[LINKS_KBIT[0]]["headerBytes"]
    fps = rates[CANVAS_SIZES[-1]]
    out = {
        "talk_bytes": len(data), "header_bytes": header_bytes, "talk_seconds": args.seconds,
        "time_to_first_frame_s": {str(k): v["first"] for k, v in ttff.items()},
        "time_to_header_s": {str(k): v["header"] for k, v in ttff.items()},
        "time_to_full_texture_s": {str(k): v["texture"] for k, v in ttff.items()},
        "rig_bytes": rig_bytes, "rig_build_s": rig_build_s,
        "browser_fps": {str(k): v["fps"] for k, v in rates.items()},
        "animation_ticks_per_s": {str(k): v["tickRate"] for k, v in rates.items()},
        "mesh_ms_per_frame": fps["meshMs"],
        "draw_ms_per_frame": fps["drawMs"], "capacity_fps": fps["capacityFps"],
        "sync": sync,
        "concurrent": conc,
        "errors": [e for v in (*ttff.values(), *rates.values()) for e in v["errors"]],
    }
    def secs(v: float | None) -> str:
        return f"{v:.2f} s" if v is not None else "timeout"

    def verdict(v: float | None, target: float) -> str:
        return "met" if v is not None and v <= target else "NOT met"

    rows = []
    for k, v in ttff.items():
        first_target, texture_target = FIRST_FRAME_TARGET_S[k], V2_HEADER_S[k]
        rows.append([f"time to first animated frame, {k} kbit/s (+{LINK_LATENCY_MS} ms "
                     f"latency; target ≤ {first_target:g} s)",
                     f"{secs(v['first'])} ({verdict(v['first'], first_target)}; drawn with "
                     f"the {'full' if v['firstRefined'] else 'preview'} texture, "
                     f"{v['firstBytes']} talk bytes in)"])
        rows.append([f"full texture swapped in, {k} kbit/s (target ≤ {texture_target:g} s, "
                     "version 2's first frame)",
                     f"{secs(v['texture'])} ({verdict(v['texture'], texture_target)})"])
    page = ttff[LINKS_KBIT[0]]["page"]
    rows += [
        ["talk / header bytes (VRT 3: head model + 48-px previews)",
         f"{len(data)} / {header_bytes}"],
        ["animation rig on the wire (gzip) / built on the server at its first request",
         f"{rig_bytes} B / {rig_build_s:.2f} s (cached afterwards; not in the times above)"],
        ["the player page (HTML, CSS, JS modules, /api/fap-tables, talk list), loaded "
         "before a talk is chosen, unthrottled (not in the times above)",
         f"{page['bytes'] / 1000:.1f} KB in {page['files']} files"],
        *[[f"frames drawn per second, {k}² canvas (talk at 25 fps; ticks/s)",
           f"{v['fps']:.1f} ({v['tickRate']:.0f})"] for k, v in rates.items()],
        ["frame rate the per-frame work allows", f"{fps['capacityFps']:.0f} fps"],
        ["deformation per frame (JS)", f"{fps['meshMs']:.2f} ms"],
        ["WebGL draw per frame", f"{fps['drawMs']:.2f} ms"],
        ["tone burst heard → mouth opening seen: mean / worst (target |worst| ≤ 40 ms)",
         f"{sync['mean_ms']:+.1f} / {sync['worst_ms']:+.1f} ms "
         f"({'met' if abs(sync['worst_ms']) <= 40 else 'NOT met'})"],
        ["sync events: measured / stalled browser / picture missed",
         f"{sync['events'] - sync['stalled'] - sync['missed']} / {sync['stalled']} / "
         f"{sync['missed']} (worst incl. stalled: {sync['all_finite_worst_ms']:.1f} ms)"],
        [f"{CLIENTS} concurrent loopback clients", f"{conc['errors']} errors, "
         f"{conc['seconds']:.2f} s, {conc['mbyte_per_s']:.1f} MB/s"],
    ]
    if args.json:
        _report.emit_json(out)
    else:
        _report.print_table("web player", ["measure", "value"], rows)
    _report.update_section("web", "Web player (`benchmarks/web.py`, "
                           f"{args.seconds:.0f} s talk, Chromium headless):\n\n"
                           + _report.markdown_table(["measure", "value"], rows)
                           + "\n\nChromium runs headless with WebGL on SwiftShader (software) "
                           "on a 2-core machine shared with other jobs, so the frames drawn "
                           "per second are bound by software compositing of the canvas; the "
                           "per-frame work itself (deformation + draw calls) allows the rate "
                           "in the table. The first frame waits for the VRT header (head model "
                           "and 48-px previews of the texture and alpha table, version 3), the "
                           "first Media packet and the animation rig, which share the link; "
                           "the full texture and alpha table follow among the media "
                           "(docs/formats/vrt.md) and are swapped in as they arrive. With the "
                           "default head that is ~5.2 KB before the first frame — header "
                           "4.5 KB (head model 2.7 KB; previews 0.9 + 0.5 KB), first Media "
                           "packet 0.5 KB, rig 0.2 KB (version 5: the browser rebuilds the "
                           "linear FAP map, the fields, the interior with its atlas and the "
                           "glasses from the head model and the portrait, docs/web.md; "
                           "version 4 was 49.9 KB, ~7 s of a 56 kbit/s link) — plus HTTP "
                           "headers and two requests sent at the link's rate; Chromium's "
                           "throttle delivers ~1.5 KB at a time, so a talk's first bytes "
                           "arrive ~2.5 s after the request at 14 kbit/s. Before issue 21 "
                           "(VRT 2, 22.3 KB header, rig 16.6 KB) the first frame took 6.22 s "
                           "and 24.85 s.\n\n"
                           "Sync is measured from what is seen and heard "
                           "(`mpeg4fa/web/sync.py`): a talk with a 1 kHz tone burst every "
                           "0.4 s and the jaw (FAP 3) open on exactly those frames, played "
                           f"{SYNC_RUNS} times from the start, after a pause/resume and after "
                           "a backward seek; the page's audio output is recorded and every "
                           "picture drawn is read back from the canvas and stamped with the "
                           "animation frame by which it is presented, both on the "
                           "AudioContext's time line. Offset = seen − heard (positive: the "
                           "picture lags). Events in which the browser got no animation "
                           "frame for over 30 ms (the shared machine did not run it) are "
                           "counted apart.")
    return 0 if not out["errors"] and conc["errors"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
