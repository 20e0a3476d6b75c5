"""The browser player plays MP4 talks (docs/formats/mp4.md), in Debian's Chromium (headless).

The JavaScript MP4 demuxer (mp4.js) gives the samples our Python reader gives, on talks
written by ``mpeg4fa demo`` and ``mpeg4fa mux`` from third-party FAP files (arithmetic and
DCT face coding, Opus and AAC speech, the Visage reference encoder's stream, an H.264
video track beside them, the movie box after the media); the player decodes the FAP frames
the Python decoder decodes and plays with the head the server gives MP4 talks; the speech is
heard at the Python decoder's times; the mouth is seen opening with the sound within 40 ms
(mpeg4fa/web/sync.py); damaged files give an Mp4Error in the page.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from test_web_player import heard_lag
from test_web_sync import measured_run

from mpeg4fa.cli import main
from mpeg4fa.container.mp4 import boxes as b
from mpeg4fa.container.mp4.file import parse_mp4, read_mp4
from mpeg4fa.container.mp4.talk import read_talk_mp4
from mpeg4fa.errors import Mp4Error
from mpeg4fa.fap.codecs import detect_fap_stream
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.speech.audio import save_wav
from mpeg4fa.speech.silence import speech_like_signal
from mpeg4fa.web.browser import Browser
from mpeg4fa.web.server import ServerThread, mp4_head
from mpeg4fa.web.sync import RECORD_JS, SYNC_BURSTS, SYNC_SECONDS, sync_talk

#: The MP4 talks every equality test runs on.
GOOD = ("demo.mp4", "dct.mp4", "aac.mp4", "visage.mp4", "moov-last.mp4", "skips.mp4")


def moov_last(data: bytes) -> bytes:
    """The MP4 ``data`` (ftyp, moov, mdat) rewritten as ftyp, mdat, moov: the layout of a
    file written without moving its movie box to the front."""
    ftyp, moov, mdat = b.parse_file(data)
    shift = -len(moov.render())
    for trak in moov.children_of(b.Track):
        stbl = trak.child(b.Media).child(b.MediaInformation).child(b.SampleTable)
        stco = stbl.child(b.ChunkOffset)
        stco.offsets = [o + shift for o in stco.offsets]
    return ftyp.render() + mdat.render() + moov.render()


def box_at(data: bytes, kind: bytes, nth: int = 0) -> int:
    """Offset of the ``nth`` box of type ``kind`` (found by its type bytes)."""
    at = -1
    for _ in range(nth + 1):
        at = data.index(kind, at + 1)
    return at - 4


def damaged(data: bytes) -> dict[str, bytes]:
    """Damaged versions of the MP4 ``data``, by what is wrong."""
    out = {"cut-in-moov.mp4": data[:600], "junk.mp4": b"RIFF" + bytes(range(256)) * 4}
    x = bytearray(data)
    at = box_at(data, b"stz2", 1)  # the FBA track's sample sizes: count far too large
    x[at + 16:at + 20] = (0x7FFFFFF0).to_bytes(4, "big")
    out["sizes.mp4"] = bytes(x)
    x = bytearray(data)
    at = box_at(data, b"mvhd")
    x[at:at + 4] = (0xFFFF).to_bytes(4, "big")  # a box larger than its parent
    out["box-size.mp4"] = bytes(x)
    x = bytearray(data)
    at = box_at(data, b"stco", 1)  # the FBA track's last chunk offset beyond the end
    n = int.from_bytes(x[at + 12:at + 16], "big")
    last = at + 16 + 4 * (n - 1)
    x[last:last + 4] = (len(data) + 1000).to_bytes(4, "big")
    out["offset.mp4"] = bytes(x)
    return out


@pytest.fixture(scope="module")
def talks(tmp_path_factory, shared_data: Path) -> Path:
    root = tmp_path_factory.mktemp("mp4-talks")
    work = tmp_path_factory.mktemp("mp4-work")
    assert main(["demo", "-o", str(work), "--size", "64", "--quiet"]) == 0
    (work / "demo.mp4").rename(root / "demo.mp4")
    wav = work / "speech.wav"
    save_wav(wav, speech_like_signal(4.0, 16000, ((1.5, 2.5),)), 16000)
    anger = shared_data / "fap" / "xface" / "anger.fap"
    visage = shared_data / "fba" / "visage-ref" / "vreng_joy.q31.fba"
    # the demo's rate-controlled FBA stream as the VRT carries it: it skips frames (the
    # demo's MP4 codes every frame)
    assert main(["demux", str(work / "demo.vrt"), "-o", str(work / "vrt")]) == 0
    for name, faps, extra in (("dct", anger, ["--fap-codec", "dct"]),
                              ("aac", anger, ["--speech-codec", "aac"]),
                              ("visage", visage, []),
                              ("skips", work / "vrt" / "faps.fba", [])):
        assert main(["mux", "--faps", str(faps), *extra, "--speech", str(wav),
                     "-o", str(root / f"{name}.mp4")]) == 0
    (root / "moov-last.mp4").write_bytes(moov_last((root / "dct.mp4").read_bytes()))
    for name, data in damaged((root / "dct.mp4").read_bytes()).items():
        (root / "bad" / name).parent.mkdir(exist_ok=True)
        (root / "bad" / name).write_bytes(data)
    (root / "sync.mp4").write_bytes(sync_talk(SYNC_BURSTS, SYNC_SECONDS, container="mp4"))
    return root


@pytest.fixture(scope="module")
def page(talks):
    with ServerThread(talks) as server, Browser(500, 500) as browser:
        browser.driver.get(server.url + "/")
        browser.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                          "return true;")
        yield browser


def test_moov_last_file_reads_in_python_as_the_original(talks):
    """(The rewritten layout the JS demuxer is tested on is a valid MP4: our reader gives
    the original's samples.)"""
    a, z = read_mp4(talks / "dct.mp4"), read_mp4(talks / "moov-last.mp4")
    assert [t.samples for t in a.tracks] == [t.samples for t in z.tracks]
    assert (talks / "moov-last.mp4").read_bytes()[4:8] == b"ftyp"
    assert z.boxes[1].type == b"mdat"


DEMUX_JS = """
  const { Mp4Demuxer } = await import('/static/js/mp4.js');
  const data = new Uint8Array(await (await fetch(arguments[0])).arrayBuffer());
  const d = new Mp4Demuxer();
  const events = [];
  // a sample is late if it comes out after the push following the one completing it
  let late = 0;
  for (let i = 0; i < data.length; i += arguments[1]) {
    const got = d.push(data.subarray(i, i + arguments[1]));
    for (const e of got) {
      if (e.type === 'sample' && e.sample.offset + e.sample.size <= i) late++;
    }
    events.push(...got);
  }
  events.push(...d.close());
  const hex = (u) => Array.from(u, (x) => x.toString(16).padStart(2, '0')).join('');
  const movie = events.find((e) => e.type === 'movie');
  return { duration: movie.movie.durationS, moovEnd: movie.offset,
           tracks: movie.movie.tracks.map((t) => [t.id, t.handler, t.timescale, t.entry.type,
                                                  t.mediaTime]),
           samples: events.filter((e) => e.type === 'sample').map((e) => [e.track.id,
             e.number, e.sample.dts, e.sample.duration, e.sample.sync, hex(e.data)]),
           error: d.error ? String(d.error) : null, late };
"""


def media_time(track) -> int:
    elst = track.edits.child(b.EditList) if track.edits else None
    return next((t for _, t, _ in (elst.entries if elst else ()) if t >= 0), 0)


@pytest.mark.parametrize("name", GOOD)
def test_js_mp4_demuxer_equals_python_reader(page, talks, name):
    """Fed in awkward chunk sizes, the JS demuxer yields every track's samples (bytes,
    decoding time, duration, sync flag) as our Python reader does, the H.264 track of the
    demo talk too, and the movie's duration; with the movie box first, it is complete where
    the media begins and every sample comes out with the bytes that complete it
    (progressive); with the movie box last, the samples come out once it has arrived."""
    py = read_mp4(talks / name)
    want = sorted([t.track_id, k, s.dts, s.duration, s.sync, s.data.hex()]
                  for t in py.tracks for k, s in enumerate(t.samples))
    for chunk in (7, 4096):
        js = page.run_async(DEMUX_JS, f"/talks/{name}", chunk)
        assert js["error"] is None
        assert js["duration"] == pytest.approx(py.duration, abs=1e-9)
        assert js["tracks"] == [[t.track_id, t.handler.decode(), t.timescale, t.codec,
                                 media_time(t)] for t in py.tracks]
        assert sorted(js["samples"]) == want
        if name != "moov-last.mp4":
            moov = next(x for x in py.boxes if isinstance(x, b.Movie))
            assert js["moovEnd"] == len(py.boxes[0].render()) + len(moov.render())
            assert js["late"] == 0
        else:
            size = (talks / name).stat().st_size
            assert js["moovEnd"] == size
            # the samples wait for the movie box; a file within one chunk has none late
            assert (js["late"] > 0) == (chunk < size)
    if name == "demo.mp4":
        assert [t.handler for t in py.tracks] == [b"vide", b"soun", b"gesm"]


LOAD_JS = """
  const p = window.mpeg4fa.player;
  const st = await p.load(arguments[0], { autoplay: false });
  if (p.speech) await p.speech.flush();
  const frames = [];
  p.frames.forEach((f, i) => frames.push([i, Array.from(f.values), Array.from(f.mask),
    f.viseme || [0, 0, 0, 0], f.expression || [0, 0, 0, 0, 0, 0]]));
  return { frames, errors: st.errors, headerBytes: st.headerBytes,
           info: { rate: p.info.fapRate, codec: p.info.fapCodec, ms: p.info.durationMs,
                   speech: p.info.speechCodec },
           decoded: p.speech ? p.speech.decoded : 0,
           speechErrors: p.speech ? p.speech.errors : [] };
"""


@pytest.mark.parametrize("name", GOOD)
def test_player_decodes_the_fap_frames_of_the_python_decoder(page, talks, name):
    """Loaded from the server, an MP4 talk gives the player the FAP frames our Python reader
    decodes from its FBA track — same frame numbers (skipped frames left out), values,
    masks, FAP 1/2 fields — its frame rate and face coding, and every speech sample
    decodes (Opus or AAC, WebCodecs)."""
    mp4 = read_talk_mp4(talks / name)
    data = mp4.fba_bytes()
    py = decode_fba(data)
    rate = float(py.frame_rates[0])
    numbers = [round(float(t) * rate) for t in py.pts]
    js = page.run_async(LOAD_JS, f"/talks/{name}")
    assert js["errors"] == [] and js["speechErrors"] == []
    assert js["info"]["rate"] == pytest.approx(rate)
    assert js["info"]["codec"] == detect_fap_stream(data)
    assert js["info"]["ms"] == round(mp4.file.duration * 1000)
    assert js["info"]["speech"] == {"Opus": "opus", "mp4a": "aac"}[mp4.speech.codec]
    assert js["decoded"] == len(mp4.speech.samples)
    assert [f[0] for f in js["frames"]] == numbers
    seq = py.sequence
    mask = np.array([f[2] for f in js["frames"]], bool)
    assert (mask == seq.mask).all()
    values = np.array([f[1] for f in js["frames"]])
    assert (np.where(mask, values, 0) == np.where(seq.mask, seq.values, 0)).all()
    vis, exp = seq.mask[:, 0], seq.mask[:, 1]
    assert (np.array([f[3] for f in js["frames"]])[vis] == seq.viseme[vis]).all()
    assert (np.array([f[4] for f in js["frames"]])[exp] == seq.expression[exp]).all()
    if name == "skips.mp4":
        assert len(numbers) < numbers[-1] + 1  # the rate control skipped frames
    if name == "demo.mp4":
        assert len(numbers) == numbers[-1] + 1  # in an MP4 the talk codes every frame


def test_player_uses_the_servers_head_for_mp4(page, talks):
    """An MP4 carries no head: the page gets the one the server plays MP4 talks with
    (/api/head/NAME), the same model the server's rig is made from, previews first."""
    js = page.run_async("""
      const p = window.mpeg4fa.player;
      await p.load('/talks/dct.mp4', { autoplay: false });
      return { vertices: Array.from(p.head.vertices), triangles: Array.from(p.head.triangles),
               uv: Array.from(p.head.uv), photo: [p.photo.width, p.photo.height],
               refinedAt: p.stats.refinedAt,
               errors: p.stats.errors };""")
    assert js["errors"] == []
    # progressive, as a VRT talk's header: the face is set up from the head stream's
    # previews, and the full texture and alpha table are swapped in when they arrive (a
    # refinement is recorded only once the face is set up)
    assert sorted(js["refinedAt"]) == ["alpha", "texture"]
    head = mp4_head()
    assert np.array_equal(np.array(js["vertices"], np.float32).reshape(-1, 3), head.vertices)
    assert np.array_equal(np.array(js["triangles"]).reshape(-1, 3), head.triangles)
    assert np.array_equal(np.array(js["uv"], np.float32).reshape(-1, 2), head.uv)
    assert js["photo"] == [head.texture.shape[1], head.texture.shape[0]]


@pytest.mark.parametrize("name", ["demo.mp4", "aac.mp4"])
def test_mp4_talk_plays_frames_and_speech(page, talks, name):
    """Played, an MP4 talk draws its frames in order through the talk, and its speech (Opus
    or AAC) is heard at the talk times our Python reader decodes it to, within 40 ms, none
    of it late."""
    mp4 = read_talk_mp4(talks / name)
    ref, ref_rate = mp4.speech_samples()
    r = page.run_async(RECORD_JS + """
      await p.load(arguments[0], { autoplay: false });
      record();
      p.resume();
      await until(() => p.currentTime >= 3.6);
      p.pause();
      return { rec: recording(), t0: p.clock.t0, late: p.speech.late,
               drawn: p.stats.avLog.map((row) => row[1]), framesDrawn: p.stats.framesDrawn,
               errors: p.stats.errors.concat(p.speech.errors) };
    """, f"/talks/{name}")
    assert not r["errors"] and r["late"] == 0
    drawn = r["drawn"]
    # (how many of its frames get drawn depends on the machine: SwiftShader, shared cores)
    assert r["framesDrawn"] > 10 and drawn == sorted(drawn) and drawn[-1] > 3.0
    lag, corr = heard_lag(r["rec"], ref, r["t0"], 0.0, 3.4, ref_rate)
    assert corr > 0.8, corr
    assert abs(lag) <= 40, lag


def test_mp4_sync_talk_is_seen_with_the_sound(page):
    """The sync talk of mpeg4fa/web/sync.py as an MP4 (FBA and Opus tracks): from the start,
    after a pause/resume and after a seek, every tone burst heard is seen as a mouth
    opening within 40 ms (stalled events left out, as for VRT in test_web_sync.py)."""
    result, phase, _ = measured_run(page, "/talks/sync.mp4")
    kept = ~result.stalled
    assert phase.tolist() == ["start"] * 4 + ["resume"] * 3 + ["seek"] * 3, result
    assert not len(result.unheard), result
    for name in ("start", "resume", "seek"):
        ms = result.offsets[kept & (phase == name)] * 1000
        assert (np.abs(ms) <= 40).all(), (name, ms)


FATAL = ("cut-in-moov.mp4", "junk.mp4", "sizes.mp4", "box-size.mp4")


def test_damaged_mp4_gives_an_mp4_error_in_the_page(page, talks):
    """Damaged MP4s (cut inside the movie box, not an MP4, a sample count the table cannot
    hold, a box larger than its parent) make the player's load fail with an Mp4Error naming
    the byte offset — the file our Python reader refuses with an Mp4Error too; a chunk
    offset beyond the end plays what arrived and reports the missing samples. Played from
    the page, the error shows in its status line."""
    for name in (*FATAL, "offset.mp4"):
        with pytest.raises(Mp4Error):
            read_talk_mp4(talks / "bad" / name).fap_sequence()
    got = page.run_async("""
      const p = window.mpeg4fa.player;
      const out = {};
      for (const name of arguments[0]) {
        try {
          const st = await p.load('/talks/bad/' + name, { autoplay: false });
          out[name] = { errors: st.errors, frames: p.frames.length };
        } catch (e) {
          out[name] = { name: e.name, message: e.message };
        }
      }
      return out;""", [*FATAL, "offset.mp4"])
    for name in FATAL:
        assert got[name]["name"] == "Mp4Error", (name, got[name])
        assert got[name]["message"].startswith("byte "), (name, got[name])
    assert "not an MP4 file" in got["junk.mp4"]["message"]
    assert "moov" in got["cut-in-moov.mp4"]["message"]
    late = got["offset.mp4"]
    assert late["frames"] > 50 and len(late["errors"]) == 1
    assert "samples are missing" in late["errors"][0]
    status = page.run_async("""
      const sel = document.getElementById('talk');
      const opt = document.createElement('option');
      opt.value = '/talks/bad/box-size.mp4'; sel.append(opt); sel.value = opt.value;
      document.getElementById('play').click();
      const st = document.getElementById('status');
      while (!st.textContent.startsWith('error')) await new Promise((r) => setTimeout(r, 20));
      return st.textContent;""")
    assert status.startswith("error: byte ") and "mvhd" in status


FUZZ_JS = """
  const { Mp4Demuxer } = await import('/static/js/mp4.js');
  const data = new Uint8Array(await (await fetch(arguments[0])).arrayBuffer());
  const fnv = (bytes) => {
    let h = 0x811c9dc5;
    for (const x of bytes) h = Math.imul(h ^ x, 16777619) >>> 0;
    return h;
  };
  return arguments[1].map(([at, value]) => {
    const x = data.slice();
    x[at] = value;
    const d = new Mp4Demuxer();
    try {
      const ev = d.push(x).concat(d.close());
      if (d.error) return 'error ' + d.error.name;
      return ev.filter((e) => e.type === 'sample').map((e) => [e.track.id, e.number,
        e.sample.dts, e.sample.duration, e.sample.sync ? 1 : 0, fnv(e.data)].join(':'))
        .sort().join(' ');
    } catch (e) {
      return 'error ' + e.name + ' ' + e.message;
    }
  });
"""


def fnv(data: bytes) -> int:
    h = 0x811C9DC5
    for x in data:
        h = ((h ^ x) * 16777619) & 0xFFFFFFFF
    return h


def test_js_demuxer_on_damaged_movie_boxes(page, talks):
    """600 random one-byte changes in the movie box: the JS demuxer either reads the file
    or fails with an Mp4Error (no other exception, no hang), and whenever our Python reader
    reads the damaged file, the JS demuxer gives the same samples."""
    data = (talks / "dct.mp4").read_bytes()
    moov = box_at(data, b"moov")
    end = moov + int.from_bytes(data[moov:moov + 4], "big")
    rng = random.Random(21)
    changes = [(rng.randrange(moov, end), rng.randrange(256)) for _ in range(600)]
    got = page.run_async(FUZZ_JS, "/talks/dct.mp4", changes)
    agreed = 0
    for (at, value), js in zip(changes, got, strict=True):
        assert not js.startswith("error") or js.startswith("error Mp4Error"), (at, js)
        x = bytearray(data)
        x[at] = value
        try:
            py = parse_mp4(bytes(x))
        except Mp4Error:
            continue
        want = " ".join(sorted(f"{t.track_id}:{k}:{s.dts}:{s.duration}:{int(s.sync)}:"
                               f"{fnv(s.data)}" for t in py.tracks
                               for k, s in enumerate(t.samples)))
        assert js == want, (at, value, js[:200])
        agreed += 1
    assert agreed > 100  # many changes (sizes, times, flags) leave a readable file


def sample_offsets(trak: b.Box) -> list[int]:
    """File offset of every sample of ``trak`` (from its stco, stsc and sample sizes)."""
    stbl = trak.child(b.Media).child(b.MediaInformation).child(b.SampleTable)
    sizes = (stbl.child(b.SampleSize) or stbl.child(b.CompactSampleSize)).sizes
    chunks = stbl.child(b.ChunkOffset).offsets
    runs = stbl.child(b.SampleToChunk).entries
    out = []
    for i, (first, per, _) in enumerate(runs):
        last = runs[i + 1][0] - 1 if i + 1 < len(runs) else len(chunks)
        for c in range(first - 1, last):
            at = chunks[c]
            for _ in range(per):
                out.append(at)
                at += sizes[len(out) - 1]
    return out


def test_damaged_fba_sample_is_reported_and_decoding_goes_on(page, talks):
    """One predictive FBA sample of the demo talk zeroed: the player reports that unit's
    error (and those of the predictive planes after it, which depend on it), keeps every
    frame before it, and from the next intra plane on decodes the frames the Python decoder
    decodes from the undamaged file."""
    data = bytearray((talks / "demo.mp4").read_bytes())
    mp4 = read_talk_mp4(talks / "demo.mp4")
    samples = mp4.fba.samples
    k = next(i for i in range(10, len(samples)) if not samples[i].sync
             and any(s.sync for s in samples[i + 1:]))
    resume = next(i for i in range(k + 1, len(samples)) if samples[i].sync)
    moov = next(x for x in b.parse_file(bytes(data)) if isinstance(x, b.Movie))
    trak = moov.children_of(b.Track)[[t.track_id for t in mp4.file.tracks].index(
        mp4.fba.track_id)]
    at = sample_offsets(trak)[k]
    data[at:at + len(samples[k].data)] = bytes(len(samples[k].data))
    (talks / "bad" / "fba-sample.mp4").write_bytes(bytes(data))
    py = decode_fba(mp4.fba_bytes())
    rate = float(py.frame_rates[0])
    numbers = [round(float(t) * rate) for t in py.pts]
    js = page.run_async(LOAD_JS, "/talks/bad/fba-sample.mp4")
    unit = round((samples[k].dts + samples[k].duration) * rate / mp4.fba.timescale) - 1
    first_bad, first_good = samples[k].dts, samples[resume].dts
    # the lost plane's frame is missing from the adaptive models' state too, so the planes
    # after it may fail as well, up to the next intra plane (not beyond)
    units = [int(e.split(":")[0].split()[-1]) for e in js["errors"]]
    assert units[0] == unit and all(unit <= u < first_good for u in units), js["errors"][:3]
    assert all(e.split(": ", 1)[1].startswith("frame ") for e in js["errors"])  # FbaErrors
    got = {f[0]: f for f in js["frames"]}
    checked = 0
    for i, n in enumerate(numbers):
        if first_bad <= n < first_good:
            continue
        f = got[n]
        mask = py.sequence.mask[i]
        assert f[2] == mask.astype(int).tolist(), n
        assert (np.where(mask, f[1], 0) == np.where(mask, py.sequence.values[i], 0)).all(), n
        checked += 1
    assert checked > len(numbers) // 2
    assert first_bad not in got  # the damaged unit's frame is not shown
