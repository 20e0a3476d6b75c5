"""The aiohttp server of ``mpeg4fa serve``: index, progressive and ranged talks, limits, safety."""

from __future__ import annotations

import asyncio
import gzip
import json
import logging
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import aiohttp
import pytest
from aiohttp.test_utils import TestClient, TestServer

from mpeg4fa.cli import main
from mpeg4fa.errors import ServeError
from mpeg4fa.web import server
from mpeg4fa.web.rig import RIG_VERSION
from mpeg4fa.web.server import (
    STATIC_DIR,
    Limits,
    TalkLibrary,
    bound_port,
    handler_args,
    make_app,
    parse_range,
    start,
)


@pytest.fixture()
def talks(tmp_path: Path) -> Path:
    root = tmp_path / "talks"
    (root / "sub").mkdir(parents=True)
    (root / "a.vrt").write_bytes(bytes(range(256)) * 100)  # 25600 bytes
    (root / "sub" / "b.vrt").write_bytes(b"VRT" + os.urandom(1000))
    (root / "notes.txt").write_text("not a talk")
    (root / ".hidden.vrt").write_bytes(b"x")
    (tmp_path / "secret.vrt").write_bytes(b"outside the root")
    (root / "link.vrt").symlink_to(tmp_path / "secret.vrt")
    return root


def run_client(app, coro_fn, **server_kwargs):
    async def go():
        async with TestClient(TestServer(app, **server_kwargs)) as client:
            return await coro_fn(client)
    return asyncio.run(go())


def test_parse_range():
    assert parse_range("bytes=0-9", 100).content_range() == "bytes 0-9/100"
    assert parse_range("bytes=90-", 100).length == 10
    assert parse_range("bytes=-5", 100).first == 95
    assert parse_range("bytes=50-1000", 100).last == 99
    assert parse_range("bytes=0-1,5-6", 100) is None  # multi-range: whole file
    assert parse_range("items=0-1", 100) is None
    with pytest.raises(ValueError):
        parse_range("bytes=100-", 100)
    with pytest.raises(ValueError):
        parse_range("bytes=-0", 100)


def test_library_lists_only_talks_inside_root(talks: Path):
    lib = TalkLibrary(talks)
    assert lib.names() == ["a.vrt", "sub/b.vrt"]
    assert lib.resolve("a.vrt") == (talks / "a.vrt").resolve()
    for bad in ["../secret.vrt", "sub/../../secret.vrt", "/etc/passwd", "link.vrt",
                "notes.txt", ".hidden.vrt", "sub//b.vrt", "a.vrt\x00", "sub\\b.vrt", ""]:
        assert lib.resolve(bad) is None, bad
    one = TalkLibrary(talks / "sub" / "b.vrt")
    assert one.names() == ["b.vrt"]
    assert one.resolve("b.vrt") is not None
    assert TalkLibrary(talks / "a.vrt").resolve("sub/b.vrt") is None
    with pytest.raises(ServeError):
        TalkLibrary(talks / "notes.txt")
    with pytest.raises(ServeError):
        TalkLibrary(talks / "missing")


def test_index_page_and_static(talks: Path):
    async def go(client: TestClient):
        r = await client.get("/api/talks")
        assert r.status == 200
        index = await r.json()
        names = [t["name"] for t in index["talks"]]
        assert names == ["a.vrt", "sub/b.vrt"]
        assert index["talks"][0]["size"] == 25600
        assert index["talks"][0]["url"] == "/talks/a.vrt"
        page = await client.get("/")
        assert page.status == 200
        assert '<script type="module"' in await page.text()
        for js in sorted((STATIC_DIR / "js").glob("*.js")):
            r = await client.get(f"/static/js/{js.name}")
            assert r.status == 200, js.name
            assert "javascript" in r.content_type
            assert await r.read() == js.read_bytes()
        r = await client.get("/static/../server.py")
        assert r.status in (403, 404)
    run_client(make_app(talks), go)


def test_player_files_are_sent_compressed_and_revalidated(talks: Path, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch):
    js = STATIC_DIR / "js" / "deform.js"
    raw = js.read_bytes()

    async def go(client: TestClient):
        r = await client.get("/static/js/deform.js", headers={"Accept-Encoding": "gzip"},
                             auto_decompress=False)
        assert r.status == 200
        assert r.headers["Content-Encoding"] == "gzip"
        body = await r.read()
        assert gzip.decompress(body) == raw
        assert len(body) < len(raw) / 2
        etag = r.headers["ETag"]
        again = await client.get("/static/js/deform.js", headers={"If-None-Match": etag})
        assert again.status == 304
        assert await again.read() == b""
        plain = await client.get("/static/js/deform.js", headers={"Accept-Encoding": "identity"},
                                 auto_decompress=False)
        assert "Content-Encoding" not in plain.headers
        assert await plain.read() == raw
        # the tables loaded with the page (~24 KB of JSON) too
        tables = await client.get("/api/fap-tables", headers={"Accept-Encoding": "gzip"},
                                  auto_decompress=False)
        assert tables.headers["Content-Encoding"] == "gzip"
        assert "qp" in json.loads(gzip.decompress(await tables.read()))
        # a symlink under the player's folder is not followed (as for talks)
        r = await client.get("/static/link.py")
        assert r.status == 404
    # a copy of the player folder with a symlink leading out of it
    static = tmp_path / "static"
    shutil.copytree(STATIC_DIR, static)
    (static / "link.py").symlink_to(Path(__file__))
    monkeypatch.setattr(server, "STATIC_DIR", static)
    run_client(make_app(talks), go)


def test_progressive_chunked_stream(talks: Path):
    data = (talks / "a.vrt").read_bytes()

    async def go(client: TestClient):
        r = await client.get("/talks/a.vrt")
        assert r.status == 200
        assert r.headers["Transfer-Encoding"] == "chunked"
        assert r.headers["Accept-Ranges"] == "bytes"
        chunks = [c async for c, _ in r.content.iter_chunks()]
        assert b"".join(chunks) == data
        assert len(chunks) > 1
        head = await client.head("/talks/sub/b.vrt")
        assert head.status == 200
    run_client(make_app(talks, Limits(chunk_bytes=1000)), go)


def test_range_requests(talks: Path):
    data = (talks / "a.vrt").read_bytes()

    async def go(client: TestClient):
        r = await client.get("/talks/a.vrt", headers={"Range": "bytes=100-199"})
        assert r.status == 206
        assert r.headers["Content-Range"] == "bytes 100-199/25600"
        assert r.headers["Content-Length"] == "100"
        assert await r.read() == data[100:200]
        r = await client.get("/talks/a.vrt", headers={"Range": "bytes=-10"})
        assert await r.read() == data[-10:]
        r = await client.get("/talks/a.vrt", headers={"Range": "bytes=25000-"})
        assert await r.read() == data[25000:]
        r = await client.get("/talks/a.vrt", headers={"Range": "bytes=30000-"})
        assert r.status == 416
        assert r.headers["Content-Range"] == "bytes */25600"
        r = await client.get("/talks/a.vrt", headers={"Range": "bytes=0-1,4-5"})
        assert r.status == 200
        assert await r.read() == data
    run_client(make_app(talks), go)


def test_path_escapes_are_refused(talks: Path):
    async def go(client: TestClient):
        for bad in ["/talks/..%2Fsecret.vrt", "/talks/sub/..%2F..%2Fsecret.vrt",
                    "/talks/link.vrt", "/talks/notes.txt", "/talks/%2Fetc%2Fpasswd",
                    "/talks/.hidden.vrt", "/talks/missing.vrt"]:
            r = await client.get(bad)
            assert r.status == 404, bad
            assert b"outside" not in await r.read()
    run_client(make_app(talks), go)


def test_methods_and_request_size(talks: Path):
    async def go(client: TestClient):
        r = await client.post("/talks/a.vrt", data=b"x")
        assert r.status == 405
        r = await client.get("/api/talks", headers={"X-Long": "y" * 9000})
        assert r.status == 400
    run_client(make_app(talks), go, **handler_args(Limits()))


def test_request_limit_gives_503(talks: Path):
    limits = Limits(max_requests=2, chunk_bytes=256)

    async def go(client: TestClient):
        # Two streams held open (not read to the end) fill the limit.
        held = [await client.get("/talks/a.vrt") for _ in range(2)]
        r = await client.get("/api/talks")
        assert r.status == 503
        assert r.headers["Retry-After"] == "1"
        for h in held:
            await h.read()
        r = await client.get("/api/talks")
        assert r.status == 200
    run_client(make_app(talks, limits), go)


def test_idle_connection_is_closed(talks: Path):
    async def go():
        runner = await start(talks, "127.0.0.1", 0, Limits(idle_timeout=0.3))
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", bound_port(runner))
            # Send nothing: the server must hang up after the idle timeout.
            data = await asyncio.wait_for(reader.read(), 10)
            assert data == b""
            writer.close()
        finally:
            await runner.cleanup()
    asyncio.run(go())


def test_stalled_reader_is_cut_off(tmp_path: Path, caplog):
    """A client that stops reading has its stream aborted after the stall timeout."""
    (tmp_path / "big.vrt").write_bytes(os.urandom(16 << 20))

    async def go():
        runner = await start(tmp_path, "127.0.0.1", 0,
                             Limits(stall_timeout=0.5, chunk_bytes=1 << 16))
        try:
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.setblocking(False)
            await asyncio.get_running_loop().sock_connect(sock, ("127.0.0.1",
                                                                 bound_port(runner)))
            reader, writer = await asyncio.open_connection(sock=sock)
            writer.write(b"GET /talks/big.vrt HTTP/1.1\r\nHost: test\r\n\r\n")
            await writer.drain()
            for _ in range(100):  # never read; wait (bounded) for the server to give up
                await asyncio.sleep(0.1)
                if any("stalled" in r.getMessage() for r in caplog.records):
                    break
            writer.close()
        finally:
            await runner.cleanup()

    with caplog.at_level(logging.INFO, logger="mpeg4fa.web"):
        asyncio.run(go())
    assert any("stalled" in r.getMessage() for r in caplog.records)


def test_serve_cli_serves_until_interrupted(talks: Path):
    """``mpeg4fa serve DIR --port 0`` logs its URL, serves, and stops on SIGINT."""
    proc = subprocess.Popen([sys.executable, "-m", "mpeg4fa", "serve", str(talks), "--port",
                             "0"], stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for _ in range(200):
            line = proc.stderr.readline()
            m = re.search(r"serving .* at (http://127\.0\.0\.1:\d+/)", line)
            if m:
                url = m.group(1)
                break
        assert url, "no 'serving ... at URL' log line"

        async def get():
            async with aiohttp.ClientSession() as session, \
                    session.get(url + "api/talks") as r:
                return await r.json()
        index = asyncio.run(get())
        assert [t["name"] for t in index["talks"]] == ["a.vrt", "sub/b.vrt"]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_serve_cli_rejects_bad_path(tmp_path: Path, capsys):
    assert main(["serve", str(tmp_path / "nope")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_server_over_tcp_with_aiohttp_client(talks: Path):
    async def go():
        runner = await start(talks, "127.0.0.1", 0)
        try:
            url = f"http://127.0.0.1:{bound_port(runner)}"
            async with aiohttp.ClientSession() as session, \
                    session.get(url + "/talks/sub/b.vrt") as r:
                assert await r.read() == (talks / "sub" / "b.vrt").read_bytes()
        finally:
            await runner.cleanup()
    asyncio.run(go())


def test_mp4_talks_are_sent_as_stored_with_the_head_apart(tmp_path: Path, shared_data: Path):
    """An MP4 talk (written by ``mpeg4fa mux`` from a third-party .fap) goes out byte for
    byte (``?speech=opus`` changes nothing: its speech is Opus), ranges included;
    /api/head/NAME gives the head it is played with as a VRT stream of header packets only
    — the default head for MP4, a VRT talk's own head for a VRT talk — and /api/rig/NAME
    its rig."""
    from mpeg4fa.container.vrt import read_vrt
    from mpeg4fa.speech.audio import save_wav
    from mpeg4fa.speech.silence import speech_like_signal
    from mpeg4fa.web.server import mp4_head_assets

    root = tmp_path / "talks"
    root.mkdir()
    save_wav(tmp_path / "s.wav", speech_like_signal(2.0, 16000, ((0.5, 1.0),)), 16000)
    fap = shared_data / "fap" / "xface" / "anger.fap"
    for name in ("t.mp4", "t.vrt"):
        assert main(["mux", "--faps", str(fap), "--speech", str(tmp_path / "s.wav"),
                     "-o", str(root / name)]) == 0
    data = (root / "t.mp4").read_bytes()
    vrt_head = read_vrt(root / "t.vrt").talk.head

    async def go(client: TestClient):
        index = await (await client.get("/api/talks")).json()
        assert [(t["name"], t["format"]) for t in index["talks"]] == [("t.mp4", "mp4"),
                                                                      ("t.vrt", "vrt")]
        for url in ("/talks/t.mp4", "/talks/t.mp4?speech=opus"):
            r = await client.get(url)
            assert r.status == 200 and r.content_type == "video/mp4"
            assert await r.read() == data
        r = await client.get("/talks/t.mp4", headers={"Range": "bytes=100-199"})
        assert r.status == 206 and await r.read() == data[100:200]
        heads = {}
        for name in ("t.mp4", "t.vrt"):
            r = await client.get(f"/api/head/{name}")
            assert r.status == 200 and r.content_type == "application/x-mpeg4fa-vrt"
            heads[name] = read_vrt(await r.read())
            rig = await client.get(f"/api/rig/{name}")
            assert rig.status == 200 and (await rig.json())["version"] == RIG_VERSION
        for name, want in (("t.mp4", mp4_head_assets()), ("t.vrt", vrt_head)):
            got = heads[name].talk
            assert got.head == want and got.speech is None and got.faps is None
        # in two parts (the player asks for the full images after its first frame): the
        # header (head model and previews) and the rest, which together are the whole
        whole = await (await client.get("/api/head/t.mp4")).read()
        header = await (await client.get("/api/head/t.mp4?part=header")).read()
        images = await (await client.get("/api/head/t.mp4?part=images")).read()
        assert header + images == whole
        assert len(header) == heads["t.mp4"].header_bytes < 6000 < len(images)
        r = await client.get("/api/head/t.mp4?part=texture")
        assert r.status == 400 and "part must be one of header, images" in await r.text()
        assert (await client.get("/api/head/../t.mp4")).status == 404
        assert (await client.get("/api/head/missing.mp4")).status == 404
    run_client(make_app(root), go)


#: Issue 21: bytes the player may need before it draws the first animated frame. Over the
#: 14 kbit/s link of benchmarks/web.py (1750 B/s, +100 ms latency) Chromium's first talk
#: bytes arrive ~2.5 s after the request (latency, requests sent at 14 kbit/s, its
#: throttle's ~1.5 KB delivery steps); 6 s then leaves ~3.5 s, 6.1 KB. Measured with this
#: budget met: 5.1 s at 14 kbit/s, 1.4 s at 56 kbit/s (docs/benchmarks.md).
FIRST_FRAME_BYTES = 6000


def test_first_frame_byte_budget(tmp_path: Path, shared_data: Path):
    """What the first frame of a talk made by ``mpeg4fa mux`` (third-party FAPs, the default
    head) waits for — the talk as the player fetches it (``?speech=opus``) up to the end of
    its first Media packet (file header, stream info, head model, 48-px previews, 0.25 s of
    speech and FAPs) and the rig, gzip-compressed as served — fits FIRST_FRAME_BYTES; the full
    texture and alpha table follow in AssetParts after it."""
    from mpeg4fa.container.vrt import read_vrt
    from mpeg4fa.container.vrt.packets import AssetPartPacket, MediaPacket
    from mpeg4fa.container.vrt.reader import PacketEvent, iter_vrt
    from mpeg4fa.speech.audio import save_wav
    from mpeg4fa.speech.silence import speech_like_signal

    root = tmp_path / "talks"
    root.mkdir()
    save_wav(tmp_path / "s.wav", speech_like_signal(4.0, 16000, ((0.2, 3.5),)), 16000)
    fap = shared_data / "fap" / "xface" / "anger.fap"
    assert main(["mux", "--faps", str(fap), "--speech", str(tmp_path / "s.wav"),
                 "-o", str(root / "t.vrt")]) == 0

    async def go():
        async with TestClient(TestServer(make_app(root)), auto_decompress=False) as client:
            talk = await (await client.get("/talks/t.vrt?speech=opus")).read()
            r = await client.get("/api/rig/t.vrt", headers={"Accept-Encoding": "gzip"})
            assert r.headers["Content-Encoding"] == "gzip"
            return talk, await r.read()

    talk, rig = asyncio.run(go())
    vrt = read_vrt(talk)
    assert vrt.talk.speech.codec == "opus" and set(vrt.previews) == {"texture", "alpha"}
    packets = [e for e in iter_vrt([talk]) if isinstance(e, PacketEvent)]
    first = next(e for e in packets if isinstance(e.packet, MediaPacket))
    parts = [e for e in packets if isinstance(e.packet, AssetPartPacket)]
    assert parts and parts[0].offset > first.offset
    needed = first.offset + first.size + len(rig)
    assert needed <= FIRST_FRAME_BYTES, (first.offset, first.size, len(rig))
    # version 2 put ~22 KB of images before the first frame
    assert vrt.header_bytes + sum(len(getattr(vrt.talk.head, k)) for k in vrt.previews) > 18000
