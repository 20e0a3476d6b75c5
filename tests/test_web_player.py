"""The browser player in Debian's Chromium (headless, WebGL on SwiftShader), driven by Selenium.

Checks the JavaScript ports against the Python code they mirror — FBA decoder (arithmetic
and DCT face coding), VRT parser, head-model parser, deformation — and the player itself:
frames drawn on the canvas change with the FAPs and resemble the Python rasteriser's
picture, G.723.1 talks arrive as Opus, DCT talks play, the audio the page plays is heard at
the Python decoder's times (within 40 ms), also after a pause and seeks, which the page's
controls drive. That the picture goes with the sound is measured in test_web_sync.py.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest

from mpeg4fa.animation.animator import FaceAnimator, default_camera
from mpeg4fa.animation.feather import rim_feather
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.conformance import DEFAULT_DIR
from mpeg4fa.container.payloads import fap_track
from mpeg4fa.container.talk import FapTrack, HeadAssets, Talk
from mpeg4fa.container.vrt import mux_vrt, read_vrt
from mpeg4fa.container.vrt.packets import AssetPartPacket, MediaPacket
from mpeg4fa.errors import FbaStreamError, Mpeg4faError
from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba, encode_dct_fba_packets
from mpeg4fa.fap.fapfile import read_fap
from mpeg4fa.fap.fba.decoder import FbaStreamDecoder, decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoderOptions, encode_fba, encode_fba_packets
from mpeg4fa.fap.fba.rate_control import encode_rate_controlled
from mpeg4fa.fap.raw import decode_raw
from mpeg4fa.fap.sequence import ExpressionParams, FapFrame, FapSequence, VisemeParams
from mpeg4fa.fap.synthetic import talking_head
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.packet import Packet
from mpeg4fa.render import render
from mpeg4fa.speech.audio import load_audio
from mpeg4fa.speech.codecs import decode_speech, encode_speech
from mpeg4fa.web.browser import Browser
from mpeg4fa.web.server import ServerThread
from mpeg4fa.web.sync import RECORD_JS

DEMO = Path(__file__).resolve().parents[1] / "mpeg4fa" / "data" / "demo" / "demo.flac"
FPS = 25.0

B64 = "const bytes = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0));"


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def talking_sequence(n: int) -> FapSequence:
    """A synthetic talk: visemes, an expression, jaw, lips, eyelids, eyeballs, head turns."""
    t = np.arange(n) / FPS
    seq = FapSequence.empty(n, FPS)
    seq.mask[:, [0, 1, 2, 18, 19, 22, 23, 47, 48, 49, 51, 52]] = True
    seq.viseme[:, 0] = (np.arange(n) // 3) % 15
    seq.viseme[:, 1] = (np.arange(n) // 3 + 4) % 15
    seq.viseme[:, 2] = (31 + 31 * np.sin(2 * np.pi * t)).astype(int)
    seq.expression[:, 0] = 1
    seq.expression[:, 1] = (np.arange(n) * 2) % 64
    seq.values[:, 2] = (300 + 300 * np.sin(2 * np.pi * 1.5 * t)).astype(int)  # open_jaw
    seq.values[:, 18] = seq.values[:, 19] = (np.arange(n) % 40 == 0) * 900  # blinks
    seq.values[:, 22] = seq.values[:, 23] = (20000 * np.sin(t)).astype(int)  # eyeballs
    seq.values[:, 47] = (15000 * np.sin(0.7 * t)).astype(int)  # head pitch
    seq.values[:, 48] = (30000 * np.sin(0.5 * t)).astype(int)  # yaw
    seq.values[:, 49] = (8000 * np.sin(0.3 * t)).astype(int)  # roll
    seq.values[:, 51] = (-100 * np.sin(3 * t)).astype(int)
    seq.values[:, 52] = (150 * np.sin(2 * t)).astype(int)
    return seq


@pytest.fixture(scope="module")
def head() -> HeadModel:
    return default_head()


@pytest.fixture(scope="module")
def talks(tmp_path_factory, head: HeadModel) -> dict:
    root = tmp_path_factory.mktemp("talks")
    pcm = load_audio(DEMO, sample_rate=8000)[:8000 * 4]
    seq = talking_sequence(100)
    config, packets = encode_fba_packets(seq, FbaEncoderOptions(quant=1, intra_period=25))
    faps = FapTrack("arith", FPS, [Packet(i, p) for i, p in enumerate(packets)], config)
    assets = HeadAssets(head.to_bytes(), head.texture_jpeg(), b"", head.alpha_bytes())
    out = {"root": root, "seq": seq, "head_blob": assets.model}
    for name, codec in (("opus", "opus"), ("g723", "g723_1")):
        speech = encode_speech(pcm, 8000, codec)
        data = mux_vrt(Talk(speech, faps, assets, f"test talk ({codec})"))
        (root / f"{name}.vrt").write_bytes(data)
        out[name] = data
        out[f"{name}_speech"] = speech
    # the same talk with DCT-coded FAPs (coding_type 1, one plane per access unit)
    dct = fap_track(seq, "dct")
    out["dct_track"] = dct
    out["dct"] = mux_vrt(Talk(out["opus_speech"], dct, assets, "test talk (dct)"))
    (root / "dct.vrt").write_bytes(out["dct"])
    return out


@pytest.fixture(scope="module")
def page(talks):
    with ServerThread(talks["root"]) as server, Browser(700, 700) as browser:
        browser.driver.get(server.url + "/")
        browser.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                          "return true;")
        yield browser


def js_decode(page: Browser, streams: list[bytes]) -> list[dict]:
    return page.run_async(B64 + """
      const { FbaDecoder } = await import('/static/js/fba.js');
      const tables = await (await fetch('/api/fap-tables')).json();
      return arguments[0].map((s) => {
        const frames = new FbaDecoder(tables).decodeStream(bytes(s));
        return { values: frames.map((f) => Array.from(f.values)),
                 mask: frames.map((f) => Array.from(f.mask)),
                 viseme: frames.map((f) => f.viseme || [0, 0, 0, 0]),
                 expression: frames.map((f) => f.expression || [0, 0, 0, 0, 0, 0]),
                 pts: frames.map((f) => f.pts) };
      });""", [b64(s) for s in streams])


def assert_same_sequence(js: dict, seq: FapSequence, name: str) -> None:
    mask = np.array(js["mask"], bool).reshape(-1, 68)
    values = np.array(js["values"]).reshape(-1, 68)
    assert mask.shape == seq.mask.shape, name
    assert (mask == seq.mask).all(), name
    assert (np.where(mask, values, 0) == np.where(seq.mask, seq.values, 0)).all(), name
    vis, exp = seq.mask[:, 0], seq.mask[:, 1]
    assert (np.array(js["viseme"])[vis] == seq.viseme[vis]).all(), name
    assert (np.array(js["expression"])[exp] == seq.expression[exp]).all(), name


def test_js_fba_decoder_equals_reference_decoder_output(page, shared_data: Path):
    """All 45 third-party VisageSDK streams decode in the browser to the public decoder's
    output (values, masks, FAP 1/2 fields, frame count)."""
    ref = shared_data / "fba" / "visage-ref"
    streams = sorted(ref.glob("*.fba"))
    assert len(streams) == 45
    results = js_decode(page, [p.read_bytes() for p in streams])
    for path, js in zip(streams, results, strict=True):
        assert_same_sequence(js, read_fap(path.with_name(path.stem + ".dec.fap")), path.name)


def test_js_fba_decoder_equals_python_decoder(page, shared_data: Path):
    """Our Python decoder and the JS port agree frame by frame (values and pts) on the
    third-party streams and on streams of our encoder over its options."""
    streams = [p.read_bytes() for p in sorted((shared_data / "fba" / "visage-ref")
                                                .glob("*.q8.fba"))]
    seq = talking_sequence(80)
    seq.frame_numbers = np.arange(80) + (np.arange(80) >= 40) * 3  # a skip of 3 frames
    for opts in (FbaEncoderOptions(quant=1, intra_period=0),
                 FbaEncoderOptions(quant=8, intra_period=10, time_codes=True),
                 FbaEncoderOptions(quant=31, intra_period=7, minmax="auto",
                                   explicit_mask_type=2),
                 FbaEncoderOptions(quant=0, intra_period=30, start_codes=False)):
        streams.append(encode_fba(seq, opts))
    for path in sorted((shared_data / "fap" / "xface").glob("*.fap"))[:3]:
        streams.append(encode_fba(read_fap(path), FbaEncoderOptions(quant=4)))
    # rate control (talk's default): min/max tables held table by table, the frame rate
    # only in the first intra frame, skipped frames
    streams.append(encode_rate_controlled(talking_head(300, 30.0, seed=3)).data)
    results = js_decode(page, streams)
    for k, (data, js) in enumerate(zip(streams, results, strict=True)):
        py = decode_fba(data)
        assert_same_sequence(js, py.sequence, f"stream {k}")
        np.testing.assert_allclose(np.array(js["pts"]) / 1000.0, py.pts, atol=1e-9,
                                   err_msg=f"stream {k}")


def test_js_decoders_equal_python_on_every_golden_stream(page, project_root: Path):
    """Every stream of conformance/manifest.json: the JS FBA and raw decoders give what the
    Python decoders give (and what the manifest expects), DCT streams included; the damaged
    streams are refused."""
    root = DEFAULT_DIR
    # Every entry that carries a FAP stream (the golden-frame entry carries pictures).
    entries = [e for e in json.loads((root / "manifest.json").read_text())["entries"]
               if "stream" in e]
    kinds = {e["kind"] for e in entries}
    assert {"fba-golden", "raw-golden"} <= kinds
    got = page.run_async(B64 + """
      const { FbaDecoder } = await import('/static/js/fba.js');
      const { RawFapDecoder } = await import('/static/js/rawfap.js');
      const tables = await (await fetch('/api/fap-tables')).json();
      return arguments[0].map(([kind, s]) => {
        try {
          const frames = kind === 'raw-golden' ? RawFapDecoder.decodeStream(bytes(s))
            : new FbaDecoder(tables).decodeStream(bytes(s));
          return { values: frames.map((f) => Array.from(f.values)),
                   mask: frames.map((f) => Array.from(f.mask)),
                   viseme: frames.map((f) => f.viseme || [0, 0, 0, 0]),
                   expression: frames.map((f) => f.expression || [0, 0, 0, 0, 0, 0]),
                   pts: frames.map((f) => f.pts) };
        } catch (e) { return { error: String(e) }; }
      });""", [[e["kind"], b64((root / e["stream"]).read_bytes())] for e in entries])
    assert {"dct-golden", "dct-resync"} <= kinds
    for entry, js in zip(entries, got, strict=True):
        data = (root / entry["stream"]).read_bytes()
        if entry["kind"].endswith("-resync"):
            assert "error" in js and "bit" in js["error"], entry["name"]
            with pytest.raises(Mpeg4faError):
                decode_fba(data)
            continue
        assert "error" not in js, (entry["name"], js.get("error"))
        py = decode_raw(data) if entry["kind"] == "raw-golden" else decode_fba(data).sequence
        assert len(js["values"]) == len(py), entry["name"]
        assert_same_sequence(js, py, entry["name"])
        assert_same_sequence(js, read_fap(root / entry["expected"]), entry["name"])
        np.testing.assert_allclose(np.array(js["pts"]) / 1000.0, py.timestamps, atol=1e-9,
                                   err_msg=entry["name"])


JS_DECODE_UNTIL_ERROR = B64 + """
  const { FbaDecoder } = await import('/static/js/fba.js');
  const tables = await (await fetch('/api/fap-tables')).json();
  return arguments[0].map((s) => {
    const dec = new FbaDecoder(tables);
    const frames = [];
    const decodeFrame = dec.decodeFrame.bind(dec);
    dec.decodeFrame = (r) => {
      const f = decodeFrame(r); frames.push(f, ...f.filled); return f;
    };
    let error = null;
    try { dec.decodeStream(bytes(s)); } catch (e) {
      error = { name: e.name, message: e.message, bitOffset: e.bitOffset, frame: e.frame };
    }
    return { values: frames.map((f) => Array.from(f.values)),
             mask: frames.map((f) => Array.from(f.mask)),
             viseme: frames.map((f) => f.viseme), expression: frames.map((f) => f.expression),
             skip: frames.map((f) => f.skip), intra: frames.map((f) => f.intra),
             bits: frames.map((f) => f.bits), pts: frames.map((f) => f.pts), error };
  });"""


def assert_same_frames(js: dict, py, n: int, name: str, extra: bool = False) -> None:
    """The JS decode has ``n`` frames (``n + 1`` with ``extra``) and the first ``n`` equal
    those of the Python decode result ``py``: values, masks, FAP 1/2 fields (absent where FAP
    1/2 are not masked), frame numbers, presentation times, frame types, bits per frame."""
    seq = py.sequence
    assert len(js["values"]) in ((n, n + 1) if extra else (n,)), name
    js = {key: v[:n] for key, v in js.items() if isinstance(v, list)}
    assert (np.array(js["mask"], bool).reshape(-1, 68) == seq.mask[:n]).all(), name
    assert (np.array(js["values"]).reshape(-1, 68) == seq.values[:n]).all(), name
    for k in range(n):
        for field, col, arr in (("viseme", 0, seq.viseme), ("expression", 1, seq.expression)):
            want = arr[k].tolist() if seq.mask[k, col] else None
            assert js[field][k] == want, (name, k, field)
    numbers = np.concatenate([[0], np.cumsum(np.array(js["skip"]) + 1)[:-1]])[:n]
    assert (numbers == seq.frame_numbers[:n]).all(), name
    np.testing.assert_allclose(np.array(js["pts"]) / 1000.0, py.pts[:n], atol=1e-9,
                               err_msg=name)
    assert js["intra"] == py.is_intra[:n].tolist(), name
    assert js["bits"] == py.bits[:n].tolist(), name


def test_js_dct_decoder_equals_python_decoder(page, project_root: Path):
    """Every DCT golden stream (coding_type 1, conformance/dct/): the JS decoder gives the
    Python decoder's frames — values, masks, viseme/expression fields, frame numbers, pts,
    frame types, bits per frame — and the manifest's expected values. The damaged stream
    (the JS decoder has no resync, like its arithmetic path) is refused with an FbaError at
    the Python decoder's frame and bit, after the same frames."""
    paths = sorted((DEFAULT_DIR / "dct").glob("*.fba"))
    assert len(paths) == 14
    results = page.run_async(JS_DECODE_UNTIL_ERROR, [b64(p.read_bytes()) for p in paths])
    for path, js in zip(paths, results, strict=True):
        data = path.read_bytes()
        if "damaged" in path.name:
            with pytest.raises(FbaStreamError) as err:
                decode_fba(data)
            exc = err.value
            # the damage turns an intra plane's coding_type to 0: both decoders fail in the
            # arithmetic-coded data at the same stuffing violation; the JS decoder names the
            # offending 0 bit, the Python kernel the position after the bit following it
            assert js["error"]["name"] == "FbaError", path.name
            assert js["error"]["frame"] == exc.frame, (path.name, js["error"])
            assert 0 <= exc.bit_offset - js["error"]["bitOffset"] <= 2, (path.name, js["error"])
            resync = decode_fba(data, errors="resync")
            assert resync.lost and resync.lost[0].frame == exc.frame
            assert_same_frames(js, resync, exc.frame, path.name)
            continue
        assert js["error"] is None, (path.name, js["error"])
        py = decode_fba(data)
        assert {h.coding_type for h in py.intra_headers} == {1}, path.name
        assert_same_frames(js, py, len(py), path.name)
        assert_same_sequence(js_zeroed(js), read_fap(path.with_name(path.stem + ".dec.fap")),
                             path.name)


def js_zeroed(js: dict) -> dict:
    """``js`` with absent FAP 1/2 fields as zeros (the form assert_same_sequence takes)."""
    return {**js, "viseme": [v or [0] * 4 for v in js["viseme"]],
            "expression": [e or [0] * 6 for e in js["expression"]]}


def damaged_dct_streams() -> list[bytes]:
    """A DCT stream (intra and inter segments, FAP 1/2 events) with one bit flipped, for
    every fifth bit after the object start code, and cut short every 61 bits. Plain
    rounding (no rate–distortion choice): more AC levels, so the flips reach every check."""
    data = encode_dct_fba(talking_sequence(60), DctEncoderOptions(
        quant=2, intra_period=32, rd_lambda=0, rd_lambda_high=0))
    out = []
    for bit in range(32, 8 * len(data) - 32, 5):
        damaged = bytearray(data)
        damaged[bit // 8] ^= 0x80 >> (bit % 8)
        out.append(bytes(damaged))
    out += [data[:nbits // 8] for nbits in range(64, 8 * len(data), 61)]
    return out


def test_js_dct_decoder_errors_equal_python(page):
    """Damaged and truncated DCT streams: where the Python decoder (strict) stops, the JS
    decoder stops with an FbaError at the same frame and bit, after the same frames; where
    the damage still parses, both decode the same frames. The errors cover the DCT
    segment's checks (§6 of docs/formats/fap-dct.md)."""
    streams = damaged_dct_streams()
    results = page.run_async(JS_DECODE_UNTIL_ERROR, [b64(s) for s in streams])
    reasons = set()
    for k, (data, js) in enumerate(zip(streams, results, strict=True)):
        try:
            py = decode_fba(data)
        except FbaStreamError as exc:
            if exc.reason == "stream ends without the end code":
                # cut between frames: FbaDecoder.decodeStream takes what is there, and a
                # 4-bit plane header in the last byte for a frame (Python: for stuffing)
                assert js["error"] is None, (k, js["error"])
                assert_same_frames(js, decode_fba(data, errors="resync"), exc.frame,
                                   f"cut {k}", extra=True)
                continue
            assert js["error"] is not None and js["error"]["name"] == "FbaError", k
            assert (js["error"]["frame"], js["error"]["bitOffset"]) == \
                (exc.frame, exc.bit_offset), (k, js["error"], str(exc))
            assert_same_frames(js, decode_fba(data, errors="resync"), exc.frame, f"stream {k}")
            reasons.add(exc.reason.split(" ")[2] if exc.reason.startswith("DCT") else "other")
            continue
        assert js["error"] is None, (k, js["error"])
        assert_same_frames(js, py, len(py), f"stream {k}")
    # truncation, categorical values, event frames and deltas, AC runs, escapes, stuffing
    assert {"data", "categorical", "event", "AC", "escaped", "marker-bit"} <= reasons, reasons


JS_DECODE_RESYNC = B64 + """
  const { FbaDecoder } = await import('/static/js/fba.js');
  const tables = await (await fetch('/api/fap-tables')).json();
  return arguments[0].map((s) => {
    const dec = new FbaDecoder(tables);
    const frames = dec.decodeStream(bytes(s), { errors: 'resync' });
    return { values: frames.map((f) => Array.from(f.values)),
             mask: frames.map((f) => Array.from(f.mask)),
             viseme: frames.map((f) => f.viseme), expression: frames.map((f) => f.expression),
             skip: frames.map((f) => f.skip), intra: frames.map((f) => f.intra),
             bits: frames.map((f) => f.bits), pts: frames.map((f) => f.pts),
             lost: dec.lost.map((l) => [l.frame, l.resumeBit]) };
  });"""


def assert_same_resync(js: dict, data: bytes, name: str) -> None:
    """The JS decoder's resync mode gives decode_fba(errors="resync")'s frames, and loses
    the same frames resuming at the same start codes (a cut inside the last frame, which the
    Python decoder also reports as a lost end, aside)."""
    py = decode_fba(data, errors="resync")
    # a cut between frames: the JS decoder takes a 4-bit plane header in the last byte for a
    # frame (Python: for stuffing), as in strict mode
    cut = [lost for lost in py.lost if "stream ends without the end code" in lost.reason]
    assert_same_frames(js, py, len(py), name, extra=bool(cut))
    want = [[lost.frame, lost.resume_bit] for lost in py.lost if lost not in cut]
    assert js["lost"] == want, (name, js["lost"], [str(x) for x in py.lost])


def test_js_resync_equals_python(page):
    """Damaged streams in the browser: on the damaged conformance streams (arithmetic and
    DCT, `-resync` entries) and on the damaged and cut DCT streams above, the JS decoder's
    resync mode drops what the Python decoder drops and resumes at the same intra plane,
    with the same frames before and after."""
    root = DEFAULT_DIR
    entries = [e for e in json.loads((root / "manifest.json").read_text())["entries"]
               if e["kind"].endswith("-resync")]
    assert {e["kind"] for e in entries} == {"fba-resync", "dct-resync"}
    streams = [(root / e["stream"]).read_bytes() for e in entries]
    names = [e["name"] for e in entries]
    damaged = damaged_dct_streams()
    streams += damaged
    names += [f"damaged {k}" for k in range(len(damaged))]
    results = page.run_async(JS_DECODE_RESYNC, [b64(s) for s in streams])
    resumed = 0
    for name, data, js in zip(names, streams, results, strict=True):
        assert_same_resync(js, data, name)
        resumed += any(r is not None for _, r in js["lost"])
    assert resumed > 10  # the damage is followed by decoded intra planes


JS_PARSE = B64 + """
  const { VrtParser } = await import('/static/js/vrt.js');
  const data = bytes(arguments[0]);
  const p = new VrtParser(1 << 17);
  const events = [];
  for (let i = 0; i < data.length; i += arguments[1]) {
    events.push(...p.push(data.subarray(i, i + arguments[1])));
  }
  events.push(...p.close());
  const hex = (u) => Array.from(u, (b) => b.toString(16).padStart(2, '0')).join('');
  const media = events.filter((e) => e.type === 'media');
  const header = events.find((e) => e.type === 'header');
  return { headerBytes: header.headerBytes, title: header.info.title,
           header: Object.fromEntries(Object.entries(header.assets).map(([k, v]) => [k, hex(v)])),
           assets: events.filter((e) => e.type === 'asset').map((e) => [e.key, hex(e.data)]),
           speech: media.flatMap((m) => m.speech.map((u) => [u.index, hex(u.data)])),
           faps: media.flatMap((m) => m.faps.map((u) => [u.index, hex(u.data)])),
           drops: events.filter((e) => e.type === 'drop').map((d) => [d.offset, d.size]),
           ended: p.ended };
"""


def assert_js_parser_equals_python(page: Browser, data: bytes) -> None:
    """Fed in awkward chunk sizes, the JS parser yields what the Python reader yields: header
    size and images (a version-3 header: the previews), the full images of AssetParts, every
    speech frame and FAP unit, the same drops."""
    py = read_vrt(data)
    talk = py.talk
    names = ("model", "texture", "background", "alpha")
    header = {k: getattr(talk.head, k) for k in names if getattr(talk.head, k)}
    header.update(py.previews)
    for chunk in (7, 4096):
        js = page.run_async(JS_PARSE, b64(data), chunk)
        assert js["headerBytes"] == py.header_bytes
        assert js["title"] == talk.title
        assert js["header"] == {k: v.hex() for k, v in header.items()}
        assert js["assets"] == [[k, getattr(talk.head, k).hex()] for k in py.previews]
        assert js["speech"] == [[f.index, f.data.hex()] for f in talk.speech.frames]
        assert js["faps"] == [[u.index, u.data.hex()] for u in talk.faps.units]
        assert js["drops"] == [[d.offset, d.size] for d in py.drops]
        assert js["ended"]


def test_js_vrt_parser_equals_python_reader(page, talks, project_root: Path):
    """Python reader and JS parser agree on a version-3 talk (previews, then the full
    images among the media), with a Media packet damaged, with an AssetPart damaged (the
    texture stays the preview: no asset event, the Python head marks it), and on the
    committed version-2 file."""
    py = read_vrt(talks["opus"])
    assert set(py.previews) == {"texture", "alpha"}
    assert_js_parser_equals_python(page, talks["opus"])
    for kind in (MediaPacket, AssetPartPacket):
        data = bytearray(talks["opus"])
        victims = [e for e in py.packets if isinstance(e.packet, kind)]
        data[victims[len(victims) // 2].offset + 14] ^= 0xFF  # a payload byte: bad CRC
        damaged = read_vrt(bytes(data))
        assert len(damaged.drops) == 1
        if kind is AssetPartPacket:
            assert damaged.incomplete == ("texture",) and "texture" not in damaged.previews
            assert damaged.talk.head.previews == ("texture",)
            assert damaged.talk.head.texture == py.previews["texture"]
        assert_js_parser_equals_python(page, bytes(data))
    old = (project_root / "tests" / "data" / "vrt-v2" / "talk-v2.vrt").read_bytes()
    assert old[4] == 2 and not read_vrt(old).previews
    assert_js_parser_equals_python(page, old)


def test_js_vrt_parser_equals_python_reader_on_every_talk(page, talks, shared_data: Path,
                                                          tmp_path: Path):
    """The same on every other kind of VRT file: G.723.1 and DCT talks, what ``mpeg4fa talk``
    writes, what ``mpeg4fa mux`` writes from a third-party .fap, a talk with a background
    photo (its preview and AssetParts too) and the version-2 file, each also with ten
    packets damaged at once (bytes flipped in the pts, payloads and CRCs of Media and
    AssetPart packets: the same drops, the same units and images kept)."""
    import dataclasses
    import io

    from PIL import Image

    from mpeg4fa.cli import main
    from mpeg4fa.container.payloads import head_assets
    from mpeg4fa.speech.audio import save_wav
    from mpeg4fa.speech.silence import speech_like_signal

    save_wav(tmp_path / "s.wav", speech_like_signal(3.0, 16000, ((0.3, 2.5),)), 16000)
    photo = io.BytesIO()
    Image.fromarray((np.indices((360, 480)).sum(axis=0) % 251).astype(np.uint8)).convert(
        "RGB").save(photo, "JPEG", quality=90)
    assets = dataclasses.replace(head_assets(default_head()), background=photo.getvalue())
    with_bg = mux_vrt(Talk(talks["opus_speech"], talks["dct_track"], assets, "background"))
    out = tmp_path / "talk.vrt"
    assert main(["talk", str(tmp_path / "s.wav"), "-o", str(out)]) == 0
    mux = tmp_path / "mux.vrt"
    assert main(["mux", "--faps", str(shared_data / "fap" / "xface" / "anger.fap"),
                 "--speech", str(tmp_path / "s.wav"), "-o", str(mux)]) == 0
    v2 = Path(__file__).parent / "data" / "vrt-v2" / "talk-v2.vrt"
    files = [talks["g723"], talks["dct"], out.read_bytes(), mux.read_bytes(), with_bg,
             v2.read_bytes()]
    assert set(read_vrt(with_bg).previews) == {"texture", "alpha", "background"}
    rng = np.random.default_rng(21)
    for data in files:
        assert_js_parser_equals_python(page, data)
        # timed packets (not the End packet: a stream without one is cut short, an error)
        timed = [e for e in read_vrt(data).packets
                 if isinstance(e.packet, (MediaPacket, AssetPartPacket))]
        damaged = bytearray(data)
        for e in rng.choice(len(timed), size=min(10, len(timed) - 1), replace=False):
            entry = timed[int(e)]
            damaged[entry.offset + int(rng.integers(6, entry.size))] ^= 0x5A
        assert read_vrt(bytes(damaged)).drops
        assert_js_parser_equals_python(page, bytes(damaged))


def test_js_head_model_parser_equals_python(page, talks):
    """Both blob forms of the default head: uv mode 1 (uv = the front projection) and, for
    the head as the muxers carry it (256-px texture), uv mode 2 — both version 3 (the
    glasses) naming the generic head's topology (flag 1) — and a head of another topology
    (stored, version 3 without the flag)."""
    import dataclasses

    from mpeg4fa.container.payloads import head_assets

    carried = head_assets(default_head()).model
    other = dataclasses.replace(default_head(), triangles=default_head().triangles[::-1])
    own = other.to_bytes()
    assert tuple(talks["head_blob"][4:6]) == (3, 1) and tuple(carried[4:6]) == (3, 1)
    assert tuple(own[4:6]) == (3, 0) and len(own) > len(talks["head_blob"]) + 2000
    for blob in (talks["head_blob"], carried, own):
        py = HeadModel.from_bytes(blob)
        js = page.run_async(B64 + """
          const { parseHeadModel } = await import('/static/js/headmodel.js');
          const tables = await (await fetch('/api/fap-tables')).json();
          const generic = Uint8Array.from(atob(tables.genericTopology), (c) => c.charCodeAt(0));
          const h = await parseHeadModel(bytes(arguments[0]), generic);
          return { vertices: Array.from(h.vertices), triangles: Array.from(h.triangles),
                   uv: Array.from(h.uv), regions: Array.from(h.regions),
                   static: Array.from(h.static), fp: Object.fromEntries(h.featurePoints),
                   neck: h.neckJoint, pixelMm: h.pixelMm, origin: h.imageOrigin,
                   planeZ: h.planeZ, size: h.textureSize,
                   rigid: Object.fromEntries([...h.rigid].map(([k, p]) => [k, Array.from(p)])) };
        """, b64(blob))
        assert py.rigid  # the default head's glasses
        assert {k: np.array(p, np.float32).reshape(-1, 2).tolist()
                for k, p in js["rigid"].items()} == {k: p.tolist() for k, p in py.rigid.items()}
        assert np.array_equal(np.array(js["vertices"], np.float32).reshape(-1, 3), py.vertices)
        assert np.array_equal(np.array(js["triangles"]).reshape(-1, 3), py.triangles)
        assert np.array_equal(np.array(js["uv"], np.float32).reshape(-1, 2), py.uv)
        assert np.array_equal(js["regions"], py.regions)
        assert np.array_equal(np.array(js["static"], bool), py.static)
        assert js["fp"] == py.feature_points
        assert np.array_equal(np.array(js["neck"], np.float32), py.neck_joint)
        assert js["planeZ"] == py.plane_z and js["pixelMm"] == py.pixel_mm


def frame_json(frame: FapFrame) -> dict:
    return {"values": frame.values.tolist(), "mask": frame.mask.astype(int).tolist(),
            "viseme": list(frame.viseme.as_tuple()) if frame.viseme else None,
            "expression": list(frame.expression.as_tuple()) if frame.expression else None}


def assert_js_meshes_equal_python(page: Browser, head: HeadModel, frames: list[FapFrame]
                                  ) -> None:
    """The browser's plane, interior, mask and rigid-overlay vertices for ``frames`` (on the
    opus talk's head and rig) equal FaceAnimator.meshes within 1e-4 mm (identical in
    practice)."""
    js = page.run_async("""
      const { FaceAnimator } = await import('/static/js/deform.js');
      const { parseHeadModel } = await import('/static/js/headmodel.js');
      const talk = await (await fetch('/talks/opus.vrt')).arrayBuffer();
      const { VrtParser } = await import('/static/js/vrt.js');
      const header = new VrtParser().push(new Uint8Array(talk)).find((e) => e.type === 'header');
      const tables = await (await fetch('/api/fap-tables')).json();
      const generic = Uint8Array.from(atob(tables.genericTopology), (c) => c.charCodeAt(0));
      const head = await parseHeadModel(header.assets.model, generic);
      const rig = await (await fetch('/api/rig/opus.vrt')).json();
      const anim = new FaceAnimator(head, rig, tables);
      return arguments[0].map((f) => {
        const m = anim.meshes(f);
        return [Array.from(m.plane), Array.from(m.mask), Array.from(m.cavity),
          ...(m.rigid ? [Array.from(m.rigid)] : [])];
      });
    """, [frame_json(f) for f in frames])
    anim = FaceAnimator(head)
    for k, (got, frame) in enumerate(zip(js, frames, strict=True)):
        want = anim.meshes(frame)
        for part, mesh in zip(got, want, strict=True):
            err = np.abs(np.array(part).reshape(-1, 3) - mesh.vertices).max()
            assert err <= 1e-4, (k, err)  # identical in practice: float32 of the same sums


def test_js_deformation_equals_python_animator(page, talks, head):
    """The browser's vertices equal FaceAnimator.meshes for frames mixing visemes,
    expressions, jaw, lids, eyeballs and head rotation."""
    seq = talks["seq"]
    extra = FapFrame.from_dict({3: 800, 19: 1000, 20: -300, 24: -40000, 26: 25000,
                                48: -20000, 49: 45000, 50: -12000, 31: 200, 60: -90},
                               viseme=VisemeParams(9, 3, 20),
                               expression=ExpressionParams(6, 63, 2, 30))
    assert_js_meshes_equal_python(page, head, [seq[i] for i in (0, 7, 13, 33, 58, 77, 99)]
                                  + [extra])


JS_BUILT = B64 + """
  const { parseHeadModel } = await import('/static/js/headmodel.js');
  const { FaceAnimator } = await import('/static/js/deform.js');
  const tables = await (await fetch('/api/fap-tables')).json();
  const generic = Uint8Array.from(atob(tables.genericTopology), (c) => c.charCodeAt(0));
  const head = await parseHeadModel(bytes(arguments[0]), generic);
  const anim = new FaceAnimator(head, arguments[1], tables);
  const rgb = bytes(arguments[2]);
  const alpha = bytes(arguments[3]);
  const L = anim.rigidLayer;
  return { points: Array.from(anim.cavityNeutral), triangles: Array.from(anim.cavityTriangles),
    uv: Array.from(anim.cavityUv), linear: anim.cavityLinear,
    eyeballs: anim.eyeballs.map((e) => Array.from(e)),
    atlas: b64(anim.cavityImage(rgb, alpha).data), mask: b64(anim.maskPhoto(rgb).data),
    rim: anim.maskRim, maskAlpha: b64(anim.maskAlpha().data),
    rigid: { points: Array.from(L.points), triangles: Array.from(L.triangles),
             uv: Array.from(L.uv), alpha: b64(L.alpha) } };
"""


def rgba_bytes(text: str, shape: tuple[int, ...]) -> np.ndarray:
    """RGB of base64 RGBA bytes, (H, W, 3)."""
    return np.frombuffer(base64.b64decode(text), np.uint8).reshape(*shape, 4)[..., :3]


def test_js_interior_and_accessories_equal_python(page, head):
    """What the browser builds instead of receiving it in the rig (issue 21), from the head
    model and the portrait's pixels, equals the Python animator's: the interior's points,
    triangles, uv, linear motion and eyeballs, its texture atlas (stated tolerance: 1 level
    per channel for libm differences between JS and numpy; measured: identical), the rigid
    accessories' overlay and alpha table, the mask's photo filled under them and the mask's
    rim and the alpha table it fades in with (issue 22; stated tolerance: 1 level where
    Math.hypot and numpy's hypot differ in the last bit; measured: identical) — for the
    default head and for the head as the containers carry it (256-px texture)."""
    from mpeg4fa.container.payloads import head_assets, head_from_assets
    from mpeg4fa.web.rig import animation_rig

    page.run_async("window.b64 = (u) => { let s = ''; for (let i = 0; i < u.length; i += 8192)"
                   " s += String.fromCharCode(...u.subarray(i, i + 8192)); return btoa(s); };"
                   "return true;")
    for h in (head, head_from_assets(head_assets(head))):
        anim = FaceAnimator(h)
        rig = anim.rig()
        _, mask, cavity, overlay = anim.meshes(None)
        js = page.run_async(JS_BUILT, b64(h.to_bytes()), animation_rig(h),
                            b64(h.texture.tobytes()), b64(h.alpha.tobytes()))
        assert np.abs(np.array(js["points"]).reshape(-1, 3) - rig.cavity_points).max() <= 1e-9
        assert np.array_equal(np.array(js["triangles"]).reshape(-1, 3), cavity.triangles)
        assert np.array_equal(np.array(js["uv"], np.float32).reshape(-1, 2), cavity.uv)
        dense = np.zeros((len(rig.cavity_points), 3, 68))
        for k, p, *d in js["linear"]:
            dense[p, :, k] = d
        assert np.abs(dense.reshape(-1, 68) - rig.cavity_linear).max() <= 1e-12
        assert [list(e) for e in rig.eyeballs] == js["eyeballs"]
        atlas = rgba_bytes(js["atlas"], cavity.texture.shape[:2]).astype(int)
        assert np.abs(atlas - cavity.texture).max() <= 1
        photo = rgba_bytes(js["mask"], mask.texture.shape[:2])
        assert np.array_equal(photo, mask.texture) and not np.array_equal(photo, h.texture)
        r = js["rigid"]
        assert np.abs(np.array(r["points"]).reshape(-1, 3) - rig.rigid_points).max() <= 1e-9
        assert np.array_equal(np.array(r["triangles"]).reshape(-1, 3), overlay.triangles)
        assert np.array_equal(np.array(r["uv"], np.float32).reshape(-1, 2), overlay.uv)
        alpha = np.frombuffer(base64.b64decode(r["alpha"]), np.uint8).reshape(overlay.alpha.shape)
        assert np.array_equal(alpha, overlay.alpha) and alpha.max() == 255
        feather = rim_feather(h, rig.mask_triangles)
        assert feather is not None and np.array_equal(np.array(js["rim"]), feather.rim)
        fade = rgba_bytes(js["maskAlpha"], mask.alpha.shape)[..., 0].astype(int)
        assert np.abs(fade - mask.alpha).max() <= 1 and (fade == 0).any()


def test_js_eyelids_past_closure_equal_python_animator(page, head):
    """Lid values beyond closure (the lids overlap; 1024 IRISD = the opening): the middle
    row is clamped onto the lid line as in FaceAnimator.control_displacements, not carried
    on by the linear map (which differs there by ~0.3 mm at s = 1.5)."""
    frames = [FapFrame.from_dict({19: top, 20: top, 21: bottom, 22: bottom, 23: yaw, 25: pitch})
              for top, bottom, yaw, pitch in ((900, 600, 0, 0), (1500, 1500, 30000, -20000),
                                              (2500, -200, -45000, 45000), (400, 2000, 0, 0))]
    assert_js_meshes_equal_python(page, head, frames)


def canvas_pixels(page: Browser, script: str) -> np.ndarray:
    """Run ``script`` (with ``p`` = the player) and return the canvas as (H, W, 3) uint8."""
    out = page.run_async("const p = window.mpeg4fa.player;" + script + """
      const px = p.renderer.pixels();
      let s = ''; for (let i = 0; i < px.length; i += 8192)
        s += String.fromCharCode(...px.subarray(i, i + 8192));
      return [btoa(s), p.canvas.width, p.canvas.height];""")
    raw = np.frombuffer(base64.b64decode(out[0]), np.uint8)
    return raw.reshape(out[2], out[1], 4)[..., :3]


def assert_same_face(webgl: np.ndarray, ref: np.ndarray) -> None:
    """The stated tolerance between the browser's picture and the reference decoder's
    (docs/conformance.md, web section): correlation above 0.99, per-pixel difference
    (max over R, G, B) below 1.5 on average and at most 10 at the 99th percentile. Measured
    with WebGL antialiasing on (SwiftShader): 0.9997, 0.74, 6."""
    corr = np.corrcoef(ref.reshape(-1).astype(float), webgl.reshape(-1).astype(float))[0, 1]
    diff = np.abs(ref.astype(int) - webgl.astype(int)).max(axis=2)
    assert corr > 0.99, corr
    assert diff.mean() < 1.5 and np.percentile(diff, 99) <= 10, (diff.mean(),
                                                                 np.percentile(diff, 99))


SHOW = """
  const m = p.animator.meshes(p.frames[arguments[0]], p.expressionOverride);
  p.renderer.updateVertices(p.planeMesh, m.plane);
  p.renderer.updateVertices(p.cavityMesh, m.cavity);
  p.renderer.updateVertices(p.maskMesh, m.mask);
  if (p.rigidMesh) p.renderer.updateVertices(p.rigidMesh, m.rigid);
  p.renderer.draw(p.meshes);
"""


def test_player_draws_frames_that_follow_the_faps(page, talks, head):
    """Load a talk; the canvas shows the head (like the Python rasteriser's picture), and
    frames with different FAPs draw different mouths and head poses."""
    stats = page.run_async("""
      const p = window.mpeg4fa.player;
      p.canvas.width = 256; p.canvas.height = 256;
      return await p.load('/talks/opus.vrt', { autoplay: false });""")
    assert not stats["errors"]
    assert stats["headerBytes"] == read_vrt(talks["opus"]).header_bytes

    def shot(i: int) -> np.ndarray:
        return page.run_async("const p = window.mpeg4fa.player;" + SHOW + """
          const px = p.renderer.pixels();
          let s = ''; for (let i = 0; i < px.length; i += 8192)
            s += String.fromCharCode(...px.subarray(i, i + 8192));
          return btoa(s);""", i)

    def pixels(i: int) -> np.ndarray:
        raw = np.frombuffer(base64.b64decode(shot(i)), np.uint8)
        return raw.reshape(256, 256, 4)[..., :3]

    frame0 = pixels(0)
    for i in (20, 60):
        changed = np.abs(pixels(i).astype(int) - frame0.astype(int)).max(axis=2) > 40
        assert changed.mean() > 0.002, i
    assert np.array_equal(pixels(0), frame0)  # same FAPs, same picture
    # the browser's picture resembles the reference rasteriser's
    anim = FaceAnimator(head)
    ref = render(anim.meshes(talks["seq"][0]), default_camera(head), 256, 256,
                 background=(128, 128, 128))
    assert_same_face(frame0, ref)


PROGRESSIVE = B64 + """
  const p = window.mpeg4fa.player;
  p.canvas.width = 256; p.canvas.height = 256;
  const read = () => {
    const px = p.renderer.pixels();
    let s = ''; for (let i = 0; i < px.length; i += 8192)
      s += String.fromCharCode(...px.subarray(i, i + 8192));
    return btoa(s);
  };
  const show0 = () => {""" + SHOW.replace("arguments[0]", "0") + """};
  let failed = null;
  const loading = p.load('/talks/progressive.vrt').catch((e) => { failed = String(e); });
  while (p.stats.firstFrameAt === null && !failed) await new Promise((r) => setTimeout(r, 5));
  if (failed) return { errors: [failed] };
  // the moment the first picture is up: what had arrived, and frame 0 as drawn then
  const first = { refined: Object.keys(p.stats.refinedAt), bytes: p.stats.bytes,
                  firstFrameRefined: p.stats.firstFrameRefined };
  p.pause();
  show0();
  first.pixels = read();
  // the interior's atlas as the player made it from the previews, then from the full images
  const atlas = () => { const a = p.animator.cavityImage(p.portrait.rgb, p.portrait.alpha).data;
    let s = ''; for (let i = 0; i < a.length; i += 8192)
      s += String.fromCharCode(...a.subarray(i, i + 8192));
    return btoa(s); };
  first.atlas = atlas();
  await loading;
  show0();
  const stats = p.stats;
  return { first, refined: Object.keys(stats.refinedAt).sort(),
           errors: failed ? [failed] : stats.errors,
           pixels: read(), atlas: atlas() };
"""


def test_player_draws_the_preview_first_then_the_full_texture(talks, tmp_path):
    """Over a 56 kbit/s link (+100 ms, Chromium's network emulation) the player draws the
    first animated frame with the header's 48-px previews — before the bytes of the full
    texture have arrived — and swaps in the full texture and alpha table when their last
    AssetPart is in: frame 0 drawn then resembles the reference rasteriser's picture of
    the carried head more closely than the preview's."""
    from mpeg4fa.container.payloads import head_assets, head_from_assets

    assets = head_assets(default_head())
    seq = talks["seq"]
    data = mux_vrt(Talk(talks["opus_speech"], fap_track(seq, "arith"), assets, "progressive"))
    (tmp_path / "progressive.vrt").write_bytes(data)
    vrt = read_vrt(data)
    assert any(isinstance(e.packet, AssetPartPacket) for e in vrt.packets)
    with ServerThread(tmp_path) as server, Browser(400, 400) as b:
        b.driver.get(server.url + "/")
        b.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                    "return true;")
        b.driver.set_network_conditions(offline=False, latency=100,
                                        download_throughput=56000 // 8,
                                        upload_throughput=56000 // 8)
        got = b.run_async(PROGRESSIVE)
    assert not got["errors"]
    first = got["first"]
    # the frame was up before the player had handled the texture's last AssetPart (the
    # bytes read by then may run further: they come in chunks)
    assert first["refined"] == [] and first["firstFrameRefined"] is False
    assert first["bytes"] > vrt.header_bytes
    assert got["refined"] == ["alpha", "texture"]

    def picture(b64text: str) -> np.ndarray:
        return np.frombuffer(base64.b64decode(b64text), np.uint8).reshape(256, 256, 4)[..., :3]

    preview, full = picture(first["pixels"]), picture(got["pixels"])
    head = head_from_assets(assets)
    ref = render(FaceAnimator(head).meshes(seq[0]), default_camera(head), 256, 256,
                 background=(128, 128, 128)).astype(float)

    def corr(a: np.ndarray) -> float:
        return float(np.corrcoef(ref.reshape(-1), a.reshape(-1).astype(float))[0, 1])

    assert not np.array_equal(preview, full)
    assert corr(preview) > 0.8  # the same face, blurred
    assert corr(full) > corr(preview) and corr(full) > 0.9
    # the interior's atlas, made in the browser from the portrait, is made again from the
    # full images: then it is the Python animator's (from the same JPEG and PNG, decoded by
    # Pillow there and by Chromium here: within 2 levels), from the previews it is not
    want = FaceAnimator(head).meshes(None)[2].texture.astype(int)
    shape = want.shape[:2]
    got_first = np.abs(rgba_bytes(got["first"]["atlas"], shape).astype(int) - want)
    got_full = np.abs(rgba_bytes(got["atlas"], shape).astype(int) - want)
    assert got_full.max() <= 2 < got_first.max()


def test_player_plays_a_dct_talk(page, talks, head):
    """A talk with DCT-coded FAPs plays: every access unit gives its frame, equal to the
    Python packet decoder's (values, mask, FAP 1/2 fields, presentation time), the meshes
    drawn for them equal FaceAnimator.meshes of the Python frames, the pictures change with
    the FAPs, and played, its frames are drawn in order through the talk."""
    track = talks["dct_track"]
    py_dec = FbaStreamDecoder()
    assert py_dec.decode_packet_frames(track.config) == []
    py = [f for u in track.units for f in py_dec.decode_packet_frames(u.data)]
    assert len(py) == len(talks["seq"]) == 100
    # one unit per segment (a plane standing for its frames): 0, 16, 32, 48 (intra), ...
    assert [u.index for u in track.units] == [0, 16, 32, 48, 64, 80, 96]
    picked = [0, 1, 7, 15, 16, 17, 33, 58, 77, 99]  # segment starts and frames they fill
    got = page.run_async("""
      const p = window.mpeg4fa.player;
      p.canvas.width = 256; p.canvas.height = 256;
      const stats = await p.load('/talks/dct.vrt', { autoplay: false });
      const frames = p.frames.map((f) => ({ values: Array.from(f.values),
        mask: Array.from(f.mask), viseme: f.viseme, expression: f.expression, pts: f.pts,
        index: f.index }));
      const meshes = arguments[0].map((i) => {
        const m = p.animator.meshes(p.frames[i]);
        return [Array.from(m.plane), Array.from(m.mask), Array.from(m.cavity),
          ...(m.rigid ? [Array.from(m.rigid)] : [])];
      });
      return { errors: stats.errors, codec: p.info.fapCodec, frames, meshes,
               count: p.frames.length };""", picked)
    assert got["errors"] == [] and got["codec"] == "dct"
    assert got["count"] == 100
    for k, (js, want) in enumerate(zip(got["frames"], py, strict=True)):
        assert js["index"] == k
        assert js["mask"] == want.mask.astype(int).tolist(), k
        assert js["values"] == want.values.tolist(), k
        assert js["viseme"] == (list(want.viseme.as_tuple()) if want.viseme else None), k
        assert js["expression"] == (list(want.expression.as_tuple()) if want.expression
                                    else None), k
        assert js["pts"] / 1000.0 == pytest.approx(want.frame_number / FPS, abs=1e-9), k
    anim = FaceAnimator(head)
    for i, parts in zip(picked, got["meshes"], strict=True):
        for part, mesh in zip(parts, anim.meshes(py[i]), strict=True):
            assert np.abs(np.array(part).reshape(-1, 3) - mesh.vertices).max() <= 1e-4, i

    def pixels(i: int) -> np.ndarray:
        b = page.run_async("const p = window.mpeg4fa.player;" + SHOW + """
          const px = p.renderer.pixels();
          let s = ''; for (let i = 0; i < px.length; i += 8192)
            s += String.fromCharCode(...px.subarray(i, i + 8192));
          return btoa(s);""", i)
        return np.frombuffer(base64.b64decode(b), np.uint8).reshape(256, 256, 4)[..., :3]

    frame0 = pixels(0)
    for i in (20, 60):
        assert (np.abs(pixels(i).astype(int) - frame0).max(axis=2) > 40).mean() > 0.002, i
    ref = render(anim.meshes(py[0]), default_camera(head), 256, 256,
                 background=(128, 128, 128))
    assert_same_face(frame0, ref)
    played = page.run_async("""
      const p = window.mpeg4fa.player;
      p.resume();
      while (p.clock.now() === null || p.clock.now() < 1.5) {
        await new Promise((r) => setTimeout(r, 50));
      }
      p.playing = false;
      return { log: p.stats.avLog, drawn: p.stats.framesDrawn, errors: p.stats.errors };""")
    assert played["errors"] == [] and played["drawn"] > 10
    shown = np.array(played["log"])[:, 1]  # talk time of each drawn frame
    assert (np.diff(shown) >= 0).all() and shown.max() >= 1.4


@pytest.mark.parametrize("per_frame", [False, True])
def test_player_dct_talk_with_lost_units(page, talks, head, per_frame):
    """A DCT talk with lost units: every frame the player keeps is the Python packet
    decoder's frame of that unit on the whole track — the units after a gap get their own
    frames, not shifted by it. One plane per segment (the default): unit 16 (a whole inter
    segment) lost takes its 16 frames and the inter segment after it (its DC prediction is
    gone) until the intra plane at 48. One plane per frame: units 5–8 (inside the first
    16-frame segment) and 20 (after the second segment's first unit) lose their frames
    only."""
    if per_frame:
        config, units = encode_dct_fba_packets(talks["seq"],
                                               DctEncoderOptions(plane_per_frame=True))
        track = FapTrack("dct", FPS, units, config)
        lost, gone = [5, 6, 7, 8, 20], {5, 6, 7, 8, 20}
    else:
        track, lost, gone = talks["dct_track"], [16], set(range(16, 48))
    starts = {u.index for u in track.units if len(u.data) > 8}  # units carrying a segment
    assert {0, 16, 32} <= starts
    assert bool(set(lost) & starts) != per_frame
    kept = FapTrack("dct", FPS, [u for u in track.units if u.index not in lost], track.config)
    assets = HeadAssets(head.to_bytes(), head.texture_jpeg(), b"", head.alpha_bytes())
    (talks["root"] / "dct-lost.vrt").write_bytes(
        mux_vrt(Talk(talks["opus_speech"], kept, assets, "test talk (dct, units lost)")))
    try:
        got = page.run_async("""
          const p = window.mpeg4fa.player;
          await p.load('/talks/dct-lost.vrt', { autoplay: false });
          return Array.from({ length: 100 }, (_, i) => p.frames[i]
            ? { values: Array.from(p.frames[i].values), mask: Array.from(p.frames[i].mask) }
            : null);""")
    finally:
        (talks["root"] / "dct-lost.vrt").unlink()
    dec = FbaStreamDecoder()
    dec.decode_packet_frames(track.config)
    py = [f for u in track.units for f in dec.decode_packet_frames(u.data)]
    shown = [i for i in range(100) if got[i] is not None]
    assert shown == sorted(set(range(100)) - gone)
    for i in shown:
        assert got[i]["values"] == py[i].values.tolist(), i
        assert got[i]["mask"] == py[i].mask.astype(int).tolist(), i


def envelope(x: np.ndarray, sr: float) -> np.ndarray:
    """RMS in 10 ms windows."""
    w = int(round(sr / 100))
    n = len(x) // w
    return np.sqrt((x[:n * w].astype(np.float64) ** 2).reshape(n, w).mean(axis=1))


def heard_lag(rec: dict, ref: np.ndarray, t0: float, t_from: float, t_until: float,
              ref_rate: float = 8000) -> tuple[int, float]:
    """Where the recording ``rec`` (of RECORD_JS) of a run whose talk time 0 is context time
    ``t0`` lines up with the Python decoder's speech ``ref`` (``ref_rate`` Hz) from talk time
    ``t_from`` to ``t_until``: the best lag in ms (10 ms steps, ±100 ms) and its
    correlation of 10 ms envelopes."""
    heard = np.frombuffer(base64.b64decode(rec["pcm"]), np.float32)
    e_ref, e_heard = envelope(ref, ref_rate), envelope(heard, rec["rate"])
    # window w of the recording starts at context time start + w·10 ms
    shift = int(round((t0 + t_from - rec["start"]) * 100))
    assert shift >= 0  # the recorder ran before the run's start
    first, n = int(round(t_from * 100)), int(round((t_until - t_from) * 100))

    def score(lag: int) -> float:
        seg = e_heard[shift + lag:shift + lag + n]
        return float(np.corrcoef(seg, e_ref[first:first + len(seg)])[0, 1])

    best = max(range(-10, 11), key=score)
    return best * 10, score(best)


def test_speech_is_heard_at_the_decoders_times(page, talks):
    """Play a talk while recording what Web Audio plays (with its context time): the speech
    is heard at the talk times the Python decoder gives it, within 40 ms, none of it late.
    (That the picture goes with it is measured from the drawn canvas in test_web_sync.py.)"""
    result = page.run_async(RECORD_JS + """
      await p.load('/talks/opus.vrt', { autoplay: false });
      record();
      p.resume();
      while (p.clock.now() < 4.1) await new Promise((r) => setTimeout(r, 100));
      p.playing = false;
      return { rec: recording(), t0: p.clock.t0, late: p.speech.late,
               scheduled: p.speech.scheduled, errors: p.stats.errors.concat(p.speech.errors) };
    """)
    assert not result["errors"]
    assert result["scheduled"] > 50 and result["late"] == 0
    # audio: the recorded output lines up with the Python decoder's speech
    lag, corr = heard_lag(result["rec"], decode_speech(talks["opus_speech"]), result["t0"],
                          0.0, 3.0)
    assert corr > 0.8, corr
    assert abs(lag) <= 40, lag


def test_pause_stops_and_resume_continues(page, talks):
    """Paused, the clock, the drawn frame, the slider and the sound stand still; resumed
    (with the page's button), the talk goes on from the paused time, its speech heard at the
    Python decoder's times, within 40 ms."""
    r = page.run_async(RECORD_JS + """
      await p.load('/talks/opus.vrt', { autoplay: false });
      record();
      p.resume();
      await until(() => p.currentTime >= 1.2);
      p.pause();
      const paused = { t: p.currentTime, index: p.stats.lastIndex, pausedAt: p.ctx.currentTime };
      await new Promise((r) => requestAnimationFrame(r));  // the page's controls catch up
      const still = [];
      for (const end = performance.now() + 400; performance.now() < end;) {
        still.push([p.currentTime, p.stats.lastIndex, p.stats.framesDrawn, p.playing,
                    Number(document.getElementById('seek').value),
                    document.getElementById('pause').textContent]);
        await new Promise((r) => setTimeout(r, 40));
      }
      const resumedAt = p.ctx.currentTime;
      document.getElementById('pause').click();
      const resumed = { t: p.currentTime, t0: p.clock.t0, index: p.stats.lastIndex };
      await until(() => p.currentTime >= paused.t + 1.2);
      p.pause();
      return { paused, still, resumed, resumedAt, rec: recording(),
               late: p.speech.late, errors: p.stats.errors.concat(p.speech.errors) };
    """)
    assert not r["errors"] and r["late"] == 0
    paused = r["paused"]
    assert 1.2 <= paused["t"] < 1.4
    assert paused["index"] == int(paused["t"] * FPS)  # the frame of the paused time
    assert len(r["still"]) >= 5 and all(row == r["still"][0] for row in r["still"])
    t, index, _, playing, slider, button = r["still"][0]
    assert (t, index, playing, button) == (paused["t"], paused["index"], False, "Resume")
    assert slider == pytest.approx(paused["t"], abs=0.01)
    # silence while paused (after the render quantum under way when pause() was called)
    rec = r["rec"]
    heard = np.frombuffer(base64.b64decode(rec["pcm"]), np.float32)
    a, b = (int((t - rec["start"]) * rec["rate"]) for t in (paused["pausedAt"] + 0.05,
                                                            r["resumedAt"]))
    assert b - a > rec["rate"] * 0.3 and np.abs(heard[a:b]).max() == 0
    # resumed at the paused time and frame, speech from there on where it belongs
    assert r["resumed"]["t"] == paused["t"] and r["resumed"]["index"] == paused["index"]
    lag, corr = heard_lag(rec, decode_speech(talks["opus_speech"]), r["resumed"]["t0"],
                          paused["t"], paused["t"] + 1.1)
    assert corr > 0.8 and abs(lag) <= 40, (corr, lag)


def test_seek_keeps_speech_and_animation_locked(page, talks):
    """Seeks while playing — forward, backward, to 0, past the received end (clamped to it)
    — show the frame of the new time at once and on the slider; then the speech is heard
    from that time at the Python decoder's times, within 40 ms. Once over, the talk stays at
    its end."""
    r = page.run_async(RECORD_JS + """
      await p.load('/talks/opus.vrt', { autoplay: false });
      record();
      p.resume();
      const seeks = [];
      for (const [at, to, until_] of arguments[0]) {
        await until(() => p.currentTime >= at);
        const issued = p.ctx.currentTime;
        const got = p.seek(to);
        const shown = { got, t: p.currentTime, index: p.stats.lastIndex, t0: p.clock.t0 };
        await new Promise((r) => requestAnimationFrame(r));
        shown.slider = Number(document.getElementById('seek').value);
        shown.max = Number(document.getElementById('seek').max);
        // the time by the frame the slider was updated in (a loaded machine may skip frames)
        shown.later = p.currentTime;
        seeks.push({ issued, ...shown });
        if (until_ !== null) await until(() => p.currentTime >= until_);
      }
      await until(() => p.stats.finished);
      seeks.push({ issued: p.ctx.currentTime });
      return { seeks, rec: recording(), end: p.currentTime,
               index: p.stats.lastIndex, playing: p.playing, late: p.speech.late,
               errors: p.stats.errors.concat(p.speech.errors) };
    """, [[0.5, 2.0, 3.2], [0, 0.6, 1.8], [0, 0.0, 1.2], [0, 99, None]])
    assert not r["errors"] and r["late"] == 0
    ref = decode_speech(talks["opus_speech"])
    end_s = len(talks["seq"]) / FPS
    for k, (to, seek) in enumerate(zip((2.0, 0.6, 0.0, end_s), r["seeks"], strict=False)):
        assert seek["got"] == seek["t"] == pytest.approx(to, abs=1e-9), k
        assert seek["index"] == min(int(round(to * FPS)), len(talks["seq"]) - 1), k
        # the slider shows the new time (or, after a late frame, the time played since)
        assert to - 0.005 <= seek["slider"] <= seek["later"] + 0.005, k
        assert seek["max"] == end_s, k
        if to < end_s:
            until_s = r["seeks"][k + 1]["issued"] - seek["t0"] - 0.02
            lag, corr = heard_lag(r["rec"], ref, seek["t0"], to, until_s)
            assert corr > 0.8 and abs(lag) <= 40, (k, corr, lag)
    assert r["end"] == end_s and r["index"] == len(talks["seq"]) - 1 and not r["playing"]


def test_seek_while_paused_updates_picture(page, talks):
    """Paused, a seek (by the page's slider too) draws the frame of the new time — the
    picture that frame gives — and moves the slider; the emotion slider redraws the paused
    picture; a seek past what has been received stops at its end."""
    paused = page.run_async("""
      const p = window.mpeg4fa.player;
      p.canvas.width = 256; p.canvas.height = 256;
      await p.load('/talks/opus.vrt', { autoplay: false });
      p.resume();
      while (p.currentTime < 0.3) await new Promise((r) => setTimeout(r, 20));
      p.pause();
      return p.stats.lastIndex;""")
    sought = canvas_pixels(page, "p.seek(2.0);")
    before = canvas_pixels(page, SHOW.replace("arguments[0]", str(paused)))
    state = page.run_async("""
      const p = window.mpeg4fa.player;
      await new Promise((r) => requestAnimationFrame(r));
      return [p.playing, p.currentTime, p.stats.lastIndex,
              Number(document.getElementById('seek').value),
              document.getElementById('time').textContent];""")
    assert state == [False, 2.0, 50, 2.0, "2.00 s of 4.00 s"]
    # the frames differ around the mouth; with anti-aliased edges (WebGL multisampling)
    # many of those pixels change by less than 40, hence 20
    assert (np.abs(sought.astype(int) - before).max(axis=2) > 20).mean() > 0.002
    assert np.array_equal(canvas_pixels(page, SHOW.replace("arguments[0]", "50")), sought)
    # the page's slider seeks the paused talk
    slid = canvas_pixels(page, """
      const seek = document.getElementById('seek');
      seek.value = '3.2'; seek.dispatchEvent(new Event('input'));""")
    assert page.run_async("const p = window.mpeg4fa.player;"
                          "return [p.playing, p.currentTime, p.stats.lastIndex];") == \
        [False, 3.2, 80]
    assert np.array_equal(canvas_pixels(page, SHOW.replace("arguments[0]", "80")), slid)
    joy = canvas_pixels(page, """
      const ex = document.getElementById('expression');
      ex.value = '1'; ex.dispatchEvent(new Event('change'));""")
    assert (np.abs(joy.astype(int) - slid).max(axis=2) > 20).mean() > 0.002
    page.run_async("""
      const ex = document.getElementById('expression');
      ex.value = ''; ex.dispatchEvent(new Event('change')); return true;""")
    end = page.run_async("const p = window.mpeg4fa.player;"
                         "return [p.seek(1e6), p.seek(-3), p.seek(1e6), p.stats.lastIndex];")
    assert end == [4.0, 0.0, 4.0, 99]


def test_g723_talk_plays_as_opus(page, talks):
    """Browsers have no G.723.1 decoder: the player asks for ?speech=opus and the server
    transcodes; the FAPs are untouched."""
    got = page.run_async("""
      const p = window.mpeg4fa.player;
      await p.load('/talks/g723.vrt', { autoplay: false });
      await p.speech.flush();
      return { codec: p.info.speechCodec, decoded: p.speech.decoded, frames: p.frames.length,
               errors: p.stats.errors };
    """)
    assert got == {"codec": "opus", "decoded": got["decoded"], "frames": 100, "errors": []}
    assert got["decoded"] > 50


def test_emotion_slider_and_background_picker(page):
    """The paper's emotion slider changes the face; a new background changes what is
    outside the person and leaves the face alone; the page's controls drive both."""
    def pixels(script: str) -> np.ndarray:
        b = page.run_async("const p = window.mpeg4fa.player;" + script + SHOW + """
          const px = p.renderer.pixels();
          let s = ''; for (let i = 0; i < px.length; i += 8192)
            s += String.fromCharCode(...px.subarray(i, i + 8192));
          return btoa(s);""", 0)
        return np.frombuffer(base64.b64decode(b), np.uint8).reshape(256, 256, 4)[..., :3]

    base = pixels("p.canvas.width = 256; p.canvas.height = 256;"
                  "await p.load('/talks/opus.vrt', { autoplay: false });")
    joy = pixels("p.expressionOverride = { select: 1, intensity: 63 };")
    assert (np.abs(joy.astype(int) - base).max(axis=2) > 40).mean() > 0.002
    page.run_async("""
      const sel = document.getElementById('background');
      sel.value = '#2d6a9f'; sel.dispatchEvent(new Event('change'));
      const ex = document.getElementById('expression');
      ex.value = ''; ex.dispatchEvent(new Event('change')); return true;""")
    blue = pixels("")
    changed = np.abs(blue.astype(int) - base).max(axis=2) > 20
    assert np.array_equal(blue[2, 2], [0x2d, 0x6a, 0x9f])  # a corner: background
    assert changed[:, :20].mean() > 0.5  # the edges of the view are background
    assert not changed[100:160, 100:156].any()  # the face is untouched


def test_index_lists_the_talks(page):
    index = page.run_async("return await (await fetch('/api/talks')).json();")
    assert [t["name"] for t in index["talks"]] == ["dct.vrt", "g723.vrt", "opus.vrt"]
    dct, g723, opus = index["talks"]
    assert g723["duration"] == pytest.approx(4.0, abs=0.05)
    assert [s["codec"] for s in g723["streams"]] == ["g723_1", "arith"]
    assert [s["codec"] for s in opus["streams"]] == ["opus", "arith"]
    assert [s["codec"] for s in dct["streams"]] == ["opus", "dct"]
