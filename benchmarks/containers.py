"""Container benchmark: header size, bit rate split (speech / FAP / overhead) for a 30 s
talk, container overhead, and time to first frame through a 56 kbit/s link.

Run: ``.venv/bin/python benchmarks/containers.py [--json] [--no-video]``.
Talk: 30 s of synthetic voiced speech with five pauses (G.723.1 with silence detection, or
Opus 6 kbit/s VBR); FAPs at 25 fps arithmetic-coded one access unit per frame, either the
speech-driven set (FAP 1 visemes + FAP 3 jaw) or a full face (visemes, expression, blinks,
head rotation, jaw and lips); the default head with its texture scaled to 256 pixels.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._report import emit_json, markdown_table, print_table, update_section  # noqa: E402
from mpeg4fa._tools.dct_train import speech_like  # noqa: E402
from mpeg4fa.animation.individualise import default_head  # noqa: E402
from mpeg4fa.container.asf.demux import iter_asf, read_asf  # noqa: E402
from mpeg4fa.container.asf.mux import mux_asf  # noqa: E402
from mpeg4fa.container.asf.packets import DataPacket  # noqa: E402
from mpeg4fa.container.mp4 import boxes as mp4_boxes  # noqa: E402
from mpeg4fa.container.mp4.fba import FBA_HANDLER  # noqa: E402
from mpeg4fa.container.mp4.file import parse_mp4  # noqa: E402
from mpeg4fa.container.mp4.talk import mux_talk, speech_track  # noqa: E402
from mpeg4fa.container.payloads import (  # noqa: E402
    fap_sequence,
    fap_stream_bytes,
    fap_track,
    head_assets,
)
from mpeg4fa.container.talk import Talk  # noqa: E402
from mpeg4fa.container.vrt import PacketEvent, VrtStreamReader, mux_vrt, read_vrt  # noqa: E402
from mpeg4fa.container.vrt.packets import (  # noqa: E402
    FAP_FLAG_NO_START_CODE,
    FBA_PLANE_START_CODE,
    AssetPartPacket,
    MediaPacket,
)
from mpeg4fa.decoder.video import render_video  # noqa: E402
from mpeg4fa.fap.sequence import FapSequence  # noqa: E402
from mpeg4fa.speech.codecs import encode_speech  # noqa: E402
from mpeg4fa.speech.silence import speech_like_signal  # noqa: E402

SECONDS = 30
LINK_BPS = 56_000
PAUSES = ((4.0, 4.8), (9.5, 10.9), (15.0, 15.6), (21.0, 22.5), (26.0, 26.9))
TARGETS = {"header_kb": 30.0, "total_kbps": 8.0, "overhead": 0.05, "first_frame_s": 5.0}


def fap_motion(kind: str) -> FapSequence:
    seq = speech_like(SECONDS * 25, 25.0, seed=1)
    if kind == "visemes+jaw":
        keep = np.zeros(seq.mask.shape[1], dtype=bool)
        keep[[0, 2]] = True
        seq.mask &= keep
    return seq


def make_talk(codec: str, faps: str) -> Talk:
    audio = speech_like_signal(SECONDS, 16000, PAUSES)
    speech = encode_speech(audio, 16000, codec)
    faps = fap_track(fap_motion(faps), "arith")
    return Talk(speech, faps, head_assets(default_head()), "benchmark talk")


def vrt_first_frame(data: bytes, chunk: int = 512) -> float:
    """Seconds until the header and the first Media packet are parsed, reading ``chunk``
    bytes at a time from a link of LINK_BPS (transfer time + our parse time)."""
    reader = VrtStreamReader()
    cpu = 0.0
    for start in range(0, len(data), chunk):
        t0 = time.perf_counter()
        events = reader.feed(data[start:start + chunk])
        cpu += time.perf_counter() - t0
        if any(isinstance(e, PacketEvent) and isinstance(e.packet, MediaPacket)
               for e in events):
            return 8 * min(len(data), start + chunk) / LINK_BPS + cpu
    return float("nan")


class _Throttled:
    """A file object that counts the bytes read (the link time follows from them)."""

    def __init__(self, data: bytes) -> None:
        self.data, self.pos = data, 0

    def read(self, n: int) -> bytes:
        out = self.data[self.pos:self.pos + n]
        self.pos += len(out)
        return out

    def fileno(self) -> int:
        raise OSError("not a real file")


def asf_first_frame(data: bytes) -> float:
    src = _Throttled(data)
    t0 = time.perf_counter()
    for event in iter_asf(src):
        if hasattr(event, "packet") and isinstance(event.packet, DataPacket):
            break
    return 8 * src.pos / LINK_BPS + time.perf_counter() - t0


def mp4_first_frame(data: bytes) -> float:
    """Seconds through the link until ``moov`` and the first chunk of every track have
    arrived (the file is written moov first), plus our parse time."""
    t0 = time.perf_counter()
    f = parse_mp4(data)
    moov = f.boxes[0].render() + f.movie.render()
    ends = []
    for trak in f.movie.children_of(mp4_boxes.Track):
        stbl = trak.child(mp4_boxes.Media).child(mp4_boxes.MediaInformation).child(
            mp4_boxes.SampleTable)
        first = stbl.child(mp4_boxes.ChunkOffset).offsets[0]
        per_chunk = stbl.child(mp4_boxes.SampleToChunk).entries[0][1]
        sizes = (stbl.child(mp4_boxes.SampleSize) or stbl.child(mp4_boxes.CompactSampleSize))
        ends.append(first + sum(sizes.sizes[:per_chunk]))
    return 8 * max([len(moov), *ends]) / LINK_BPS + time.perf_counter() - t0


def measure_mp4(faps: str = "visemes+jaw", video: bool = False) -> dict:
    """The same talk as an MP4: FBA track, Opus speech coded from the same audio (no pauses
    dropped: MP4 has no untransmitted frames), optionally the rendered face (H.264, 256²)."""
    audio = speech_like_signal(SECONDS, 16000, PAUSES)
    faps_track = fap_track(fap_motion(faps), "arith")
    fba = fap_stream_bytes(faps_track)
    speech = speech_track(audio, 16000, "opus")
    tracks = render_video(fap_sequence(faps_track), default_head(), 256) if video else None
    row = measure_mp4_bytes(mux_talk(fba, speech, tracks))
    row.update({"container": "mp4" + (" + H.264 256²" if video else ""), "faps": faps})
    return row


def measure_mp4_bytes(data: bytes) -> dict:
    """The figures of one MP4 talk of SECONDS seconds."""
    f = parse_mp4(data)
    seconds = SECONDS
    by_kind = {}
    for t in f.tracks:
        kind = "fba" if t.handler == FBA_HANDLER else t.handler.decode()
        by_kind[kind] = t.payload_bytes
    payload = sum(by_kind.values())
    header = len(f.boxes[0].render()) + len(f.movie.render())
    return {
        "speech_codec": "opus", "seconds": seconds, "file_bytes": len(data), "header_bytes": header,
        "late_head_bytes": 0, "head_asset_bytes": 0, "total_kbps": 8 * len(data) / seconds / 1000,
        "media_kbps": 8 * (len(data) - header) / seconds / 1000,
        "speech_kbps": 8 * by_kind["soun"] / seconds / 1000,
        "fap_kbps": 8 * by_kind["fba"] / seconds / 1000,
        "video_kbps": 8 * by_kind.get("vide", 0) / seconds / 1000,
        "overhead_kbps": 8 * (len(data) - payload) / seconds / 1000,
        "overhead": (len(data) - payload) / payload,
        "first_frame_s": mp4_first_frame(data),
    }


def measure_talk_mp4() -> dict:
    """``mpeg4fa talk`` on 30 s of real speech (the espeak-ng sentences rp_m_170_* of
    tests/data/lipsync, 0.25 s apart) written as a FAP-only MP4: the paper's nine FAPs at 30
    fps, Opus speech."""
    import tempfile

    from mpeg4fa.pipeline import talk
    from mpeg4fa.speech.audio import load_audio, save_wav

    clips = sorted((ROOT / "tests" / "data" / "lipsync").glob("rp_m_170_*.flac"))
    gap = np.zeros(4000, np.float32)
    audio = np.concatenate([np.concatenate([load_audio(c, 16000), gap]) for c in clips])
    with tempfile.TemporaryDirectory() as tmp:
        wav, out = Path(tmp) / "talk.wav", Path(tmp) / "talk.mp4"
        save_wav(wav, audio[:SECONDS * 16000], 16000)
        talk(wav, [out], video=False)
        data = out.read_bytes()
    row = measure_mp4_bytes(data)
    row.update({"container": "mp4 (talk pipeline)", "faps": "paper nine, 30 fps"})
    return row


def measure(container: str, codec: str, faps: str = "visemes+jaw") -> dict:
    talk = make_talk(codec, faps)
    seconds = talk.duration_ms / 1000
    speech_bytes = talk.speech.payload_bytes
    fap_bytes = talk.faps.payload_bytes
    late_head = 0  # head images sent after the header (VRT 3: among the media packets)
    if container == "vrt":
        data = mux_vrt(talk)
        vrt = read_vrt(data)
        header = vrt.header_bytes
        late_head = sum(e.size for e in vrt.packets if isinstance(e.packet, AssetPartPacket))
        first = vrt_first_frame(data)
        if vrt.info.fap_flags & FAP_FLAG_NO_START_CODE:
            # The plane start codes are implied, not carried: count what is stored.
            fap_bytes -= len(FBA_PLANE_START_CODE) * len(talk.faps.units)
    else:
        data = mux_asf(talk)
        asf = read_asf(data)
        header = asf.header_bytes
        first = asf_first_frame(data)
        # In ASF the untransmitted G.723.1 slots are real 1-byte frames: payload. The FAP
        # units are stored without their plane start code (stream info FAP flags bit 0).
        speech_bytes = sum(len(o.data) for o in asf.objects if o.stream == 1)
        fap_bytes = sum(len(o.data) for o in asf.objects if o.stream == 2)
    media = len(data) - header - late_head
    payload = speech_bytes + fap_bytes
    return {
        "container": container, "speech_codec": codec, "faps": faps, "seconds": seconds,
        "file_bytes": len(data), "header_bytes": header, "late_head_bytes": late_head,
        "head_asset_bytes": talk.head.total_bytes,
        "total_kbps": 8 * len(data) / seconds / 1000,
        "media_kbps": 8 * media / seconds / 1000,
        "speech_kbps": 8 * speech_bytes / seconds / 1000,
        "fap_kbps": 8 * fap_bytes / seconds / 1000,
        "overhead_kbps": 8 * (media - payload) / seconds / 1000,
        "overhead": (media - payload) / payload,
        "first_frame_s": first,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--no-video", action="store_true",
                        help="leave out the MP4 with rendered video (minutes of rendering)")
    args = parser.parse_args()
    talk = measure_talk_mp4()
    results = [measure("vrt", "g723_1"), measure("vrt", "opus"), measure("asf", "g723_1"),
               measure_mp4(), measure("vrt", "g723_1", "full face"), measure_mp4("full face"),
               talk]
    if not args.no_video:
        results.append(measure_mp4(video=True))
    columns = ["container", "speech", "FAPs", "header KB", "head after the header KB",
               "total kbit/s (header incl.)", "media kbit/s (head excl.)", "speech kbit/s",
               "FAP kbit/s", "video kbit/s",
               "overhead kbit/s", "overhead % of payload", "first frame s @56k"]
    rows = [[r["container"], r["speech_codec"], r["faps"], r["header_bytes"] / 1000,
             r["late_head_bytes"] / 1000, r["total_kbps"], r["media_kbps"], r["speech_kbps"],
             r["fap_kbps"],
             r.get("video_kbps", 0.0), r["overhead_kbps"], 100 * r["overhead"],
             r["first_frame_s"]] for r in results]
    if args.json:
        emit_json({"targets": TARGETS, "results": results})
    else:
        print_table(f"Containers, {SECONDS} s talk", columns, rows)
    md = markdown_table(columns, rows) + (
        "\n\nTargets: header ≤ 30 KB (default head, texture scaled to 256 px), total ≤ 8 "
        "kbit/s for a 30 s talk (paper: 14), overhead ≤ 5 % of the media payload, first "
        "frame ≤ 5 s through a 56 kbit/s link. *total* counts every byte of the file over "
        "30 s, the one-off header (head model, texture, alpha table: its own target ≤ 30 KB) "
        "included; *head after the header*: VRT 3 sends a preview of the texture and alpha "
        "table in the header and the full images as AssetPart packets among the media "
        "(docs/formats/vrt.md), counted here with their framing; *media* = speech + FAP + "
        "overhead, the header and those images left out; *overhead* is "
        "framing bytes (VRT: packet headers, CRCs, run headers and length tables; ASF: "
        "packet and payload headers, sub-payload lengths, padding, Data Object header and "
        "Simple Index) over speech + FAP payload bytes, the FAP bytes being those stored "
        "(both containers leave out the 4-byte FBA plane start code of every access unit, "
        "signalled in the stream info); the first-frame time is link time for the bytes "
        "read until the header and the first media packet are parsed, plus our parse time. "
        "*mp4*: the same talk as an MP4 (FBA track, Opus 6 kbit/s VBR in 60 ms frames coded "
        "from the same audio, every frame sent: MP4 has no untransmitted frames; no head "
        "model), its *header* = ftyp + moov, its *overhead* every byte that is not a "
        "sample (ftyp, moov with the sample tables, mdat header) over the sample bytes; "
        "first frame = moov and the first chunk of each track through the link. Target "
        "for a FAP-only MP4 of a 30 s talk: ≤ 8 kbit/s with every box.")
    mp4 = next(r for r in results if r["container"] == "mp4" and r["faps"] == "visemes+jaw")
    others = ", ".join(f"{r['container']}+{r['speech_codec']} {100 * r['overhead']:.1f} %"
                       for r in results[:3])
    md += (f"\n\nVerdict: the FAP-only MP4 of the 30 s talk is {mp4['total_kbps']:.2f} kbit/s "
           f"with every box ({'meets' if mp4['total_kbps'] <= TARGETS['total_kbps'] else 'misses'}"
           f" the ≤ {TARGETS['total_kbps']:g} kbit/s target); its boxes are "
           f"{100 * mp4['overhead']:.1f} % of the samples ({others} for VRT/ASF framing); "
           f"the pipeline's own 30 s talk ({talk['faps']}) as a FAP-only MP4 is "
           f"{talk['total_kbps']:.2f} kbit/s. Like VRT and ASF, the MP4 leaves out the "
           "4-byte plane start code of every FAP access unit (docs/formats/mp4.md).")
    update_section("containers", md)


if __name__ == "__main__":
    main()
