"""Web player on MP4 talks: time to first frame over slow links and the sync measured from
what is seen and heard, for the talks of ``benchmarks/web.py`` muxed as MP4.

Run: ``.venv/bin/python benchmarks/web_mp4.py [--json] [--seconds S]``. The benchmark talk
(demo speech, 9 FAPs) is muxed into VRT and into MP4 (FBA track + Opus track, moov first,
no video: what ``mpeg4fa mux`` writes); the sync talk of ``mpeg4fa/web/sync.py`` likewise.
An MP4 carries no head model: the player fetches the server's (``/api/head/NAME``), so its
first frame waits for the same head bytes as a VRT talk's.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _report  # noqa: E402
import web  # noqa: E402

from mpeg4fa.container.mp4.talk import mux_talk, speech_track  # noqa: E402
from mpeg4fa.container.payloads import fap_stream_bytes  # noqa: E402
from mpeg4fa.container.vrt import read_vrt  # noqa: E402
from mpeg4fa.speech.audio import load_audio  # noqa: E402
from mpeg4fa.web.server import ServerThread  # noqa: E402
from mpeg4fa.web.sync import SYNC_BURSTS, SYNC_SECONDS, sync_talk  # noqa: E402


def mp4_version(vrt: bytes, seconds: float) -> bytes:
    """The benchmark talk's FAP stream and its speech (from the source audio, as ``mux``
    codes MP4 speech) as an MP4."""
    talk = read_vrt(vrt).talk
    pcm = load_audio(web.DEMO, sample_rate=16000)[:int(16000 * seconds)]
    return mux_talk(fap_stream_bytes(talk.faps), speech_track(pcm, 16000, "opus"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the test talk")
    args = ap.parse_args()
    vrt = web.make_talk(args.seconds)
    files = {"bench.vrt": vrt, "bench.mp4": mp4_version(vrt, args.seconds),
             "sync.vrt": sync_talk(SYNC_BURSTS, SYNC_SECONDS),
             "sync.mp4": sync_talk(SYNC_BURSTS, SYNC_SECONDS, container="mp4")}
    out: dict = {"bytes": {k: len(v) for k, v in files.items()}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, data in files.items():
            (Path(tmp) / name).write_bytes(data)
        with ServerThread(tmp) as server:
            for kind in ("vrt", "mp4"):
                size = len(files[f"bench.{kind}"])
                out[kind] = {"first_frame_s": {}, "header_bytes": None}
                for kbit in web.LINKS_KBIT:
                    # bounded: the talk and the head at the link's rate, plus a margin
                    r = web.time_to_first_frame(server.url, kbit,
                                                8 * (size + 30000) / (kbit * 1000) + 30,
                                                f"/talks/bench.{kind}")
                    out[kind]["first_frame_s"][str(kbit)] = r["first"]
                    out[kind]["header_bytes"] = r["headerBytes"]
                    out.setdefault("errors", []).extend(r["errors"])
                out[kind]["sync"] = web.measured_sync(server.url, f"/talks/sync.{kind}")

    def first(kind: str, kbit: int) -> str:
        s = out[kind]["first_frame_s"][str(kbit)]
        return f"{s:.2f} s" if s is not None else "timeout"

    def sync(kind: str) -> str:
        s = out[kind]["sync"]
        counts = (f"events {s['events'] - s['stalled'] - s['missed']} measured, "
                  f"{s['stalled']} stalled, {s['missed']} missed")
        if s["mean_ms"] is None or s["worst_ms"] is None:
            return f"no event measured (the browser stalled: machine busy); {counts}"
        verdict = "met" if abs(s["worst_ms"]) <= 40 else "NOT met"
        return f"{s['mean_ms']:+.1f} / {s['worst_ms']:+.1f} ms ({verdict}); {counts}"

    rows = [
        ["talk bytes (10 s) / container header bytes",
         *[f"{out['bytes'][f'bench.{k}']} / {out[k]['header_bytes']}" for k in ("vrt", "mp4")]],
        *[[f"time to first frame, {kbit} kbit/s (+{web.LINK_LATENCY_MS} ms latency)",
           first("vrt", kbit), first("mp4", kbit)] for kbit in web.LINKS_KBIT],
        ["tone burst heard → mouth opening seen: mean / worst (target |worst| ≤ 40 ms)",
         sync("vrt"), sync("mp4")],
    ]
    columns = ["measure", "VRT", "MP4"]
    if args.json:
        _report.emit_json(out)
    else:
        _report.print_table("web player, VRT and MP4 talks", columns, rows)
    _report.update_section("web-mp4", "Web player on MP4 talks (`benchmarks/web_mp4.py`, "
                           f"{args.seconds:.0f} s talk, Chromium headless), beside the same "
                           "talk as VRT:\n\n" + _report.markdown_table(columns, rows)
                           + "\n\nThe MP4 is what `mpeg4fa mux` writes (moov first, FBA and "
                           "Opus tracks, no video). Its container header (ftyp + moov) is "
                           "small, but an MP4 carries no head model: the player asks for the "
                           "header of the server's head (`/api/head/NAME?part=header`: head "
                           "model and 48-px previews, the ~4.5 KB a VRT 3 header holds) "
                           "together with the talk, so the first frame waits for those bytes, "
                           "the moov and the first chunks; the full images "
                           "(`?part=images`) are asked for once the first frame is drawn "
                           "(docs/web.md). Before that (2026-12-19) the whole head (~22 KB) "
                           "came first: 7.15 s at 56 kbit/s, 26.01 s at 14 kbit/s. The sync "
                           "rows need an idle machine: events in which the browser got no "
                           "animation frame for over 30 ms are counted as stalled and left "
                           "out. Sync: the scenario of "
                           "`mpeg4fa/web/sync.py` "
                           f"({web.SYNC_RUNS} runs each; stalled events counted apart).")
    return 0 if not out.get("errors") else 1


if __name__ == "__main__":
    sys.exit(main())
