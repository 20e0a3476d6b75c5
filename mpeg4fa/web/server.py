"""``mpeg4fa serve``: an aiohttp server for .vrt (and .mp4) talks, their index and the browser
player.

Routes (the HTTP API is described in ``docs/web.md``):

* ``GET /`` — the player page; ``GET /static/...`` — its JavaScript modules (package data);
* ``GET /api/fap-tables`` — the FAP tables (QP, default ranges, groups) the JavaScript FBA
  decoder uses, and those of its DCT face coder (Huffman code lengths, integer inverse
  basis), so they exist once, in :mod:`mpeg4fa.fap.tables` and :mod:`mpeg4fa.fap.dct.tables`;
* ``GET /api/talks`` — JSON index of the talks (name, URL, size, and what
  ``mpeg4fa inspect`` knows about each: duration, streams, header size);
* ``GET /api/rig/NAME`` — the animation rig of the talk's head (:mod:`mpeg4fa.web.rig`),
  what the player needs to deform the mesh as the Python decoder does;
* ``GET /api/head/NAME`` — the head the talk is played with, as a VRT stream of header
  packets only (head model, texture, alpha): a VRT talk's own, for an MP4 talk (which
  carries none) the default head, as ``mpeg4fa render`` uses;
* ``GET /talks/NAME`` — the talk's bytes (``?speech=opus``: a VRT talk with G.723.1 speech
  transcoded to Opus, which browsers can decode; MP4 talks have Opus or AAC speech and are
  sent as stored): without ``Range`` as a chunked stream written as it is read (a browser
  starts playing after the header packets, or the ``moov`` box of an MP4), with a single
  ``Range: bytes=...`` as ``206 Partial Content``.

Why aiohttp: it is one well-kept library that gives both the asyncio HTTP/1.1 server
(chunked transfer, keep-alive with an idle timeout, header-size limits) and the client the
tests and the benchmark drive it with; starlette + uvicorn would need two packages and an
ASGI layer for the same features.

Safety: the served root is fixed at start; a request names a talk by a relative path that is
resolved and must stay under the root (``..``, absolute paths, NUL bytes and symlinks leading
out are refused with 404, logged as a warning); only regular ``.vrt``/``.mp4`` files are
served;
only ``GET``/``HEAD`` are accepted and request bodies are refused. Limits (:class:`Limits`):
concurrent requests, request line/header size, idle time of a connection and of a stalled
reader.
"""

from __future__ import annotations

import asyncio
import base64
import errno
import functools
import hashlib
import io
import logging
import mimetypes
import os
import re
import stat
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from aiohttp import web

from mpeg4fa import probe as probe_mod
from mpeg4fa.container.talk import HeadAssets, Talk
from mpeg4fa.container.vrt import mux_vrt, read_vrt
from mpeg4fa.errors import Mpeg4faError, ParameterError, ServeError
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.speech.codecs import decode_speech, encode_speech
from mpeg4fa.web.rig import animation_rig

__all__ = ["LIBRARY", "LIMITS", "MP4_MEDIA_TYPE", "MP4_SUFFIX", "OPUS_CACHE_TALKS", "STATE",
           "STATIC_DIR", "TALK_SUFFIX", "TALK_SUFFIXES", "VRT_MEDIA_TYPE", "ByteRange", "Limits",
           "ServerThread", "TalkLibrary", "bound_port", "dct_tables", "handler_args", "log",
           "make_app", "mp4_head", "mp4_head_assets", "parse_range", "start", "talk_assets",
           "talk_head", "transcode_to_opus"]

log = logging.getLogger("mpeg4fa.web")

STATIC_DIR = Path(__file__).resolve().parent / "static"
TALK_SUFFIX = ".vrt"
MP4_SUFFIX = ".mp4"
#: Talk files served (the player reads both; which parser, it tells by the name).
TALK_SUFFIXES = (TALK_SUFFIX, MP4_SUFFIX)
VRT_MEDIA_TYPE = "application/x-mpeg4fa-vrt"
MP4_MEDIA_TYPE = "video/mp4"


@dataclass(frozen=True)
class Limits:
    """Resource limits of one server.

    ``max_requests``: requests in flight at once (a streaming client holds one); beyond it a
    request gets ``503`` with ``Retry-After``. ``max_header_bytes``: longest request line and
    header field (aiohttp's ``max_line_size``/``max_field_size``; longer gets ``400``).
    ``max_body_bytes``: request body size (we take none; larger gets ``413``).
    ``idle_timeout``: seconds a connection may stay idle before or between requests.
    ``stall_timeout``: seconds a chunk may wait for a client that stopped reading before the
    stream is aborted. ``chunk_bytes``: size of the chunks of a progressive response.
    """

    max_requests: int = 256
    max_header_bytes: int = 8190
    max_body_bytes: int = 1024
    idle_timeout: float = 15.0
    stall_timeout: float = 30.0
    chunk_bytes: int = 4096


@dataclass(frozen=True)
class ByteRange:
    """An inclusive byte range ``first..last`` of a file of ``size`` bytes."""

    first: int
    last: int
    size: int

    @property
    def length(self) -> int:
        return self.last - self.first + 1

    def content_range(self) -> str:
        return f"bytes {self.first}-{self.last}/{self.size}"


_RANGE_RE = re.compile(r"^\s*bytes\s*=\s*(\d*)\s*-\s*(\d*)\s*$")


def parse_range(header: str, size: int) -> ByteRange | None:
    """The single byte range of a ``Range`` header (RFC 9110 §14.1.2) for a ``size``-byte file.

    Returns None when the header is not a single ``bytes`` range (the whole file is sent
    then, as RFC 9110 allows); raises ``ValueError`` when the range is unsatisfiable.
    Multiple ranges are answered with the whole file: the player never asks for them
    (our choice, it keeps responses single-part).
    """
    m = _RANGE_RE.match(header)
    if m is None:
        return None
    start, end = m.group(1), m.group(2)
    if not start and not end:
        return None
    if not start:  # suffix range: the last N bytes
        n = int(end)
        if n == 0 or size == 0:
            raise ParameterError("empty suffix range")
        return ByteRange(max(0, size - n), size - 1, size)
    first = int(start)
    last = int(end) if end else size - 1
    if first >= size:
        raise ParameterError(f"range starts at {first}, file has {size} bytes")
    if last < first:
        return None
    return ByteRange(first, min(last, size - 1), size)


class TalkLibrary:
    """The talks under one root: a directory (all ``.vrt`` files below it) or one file."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        if not path.exists():
            raise ServeError(f"{path}: no such file or directory")
        resolved = path.resolve()
        if resolved.is_dir():
            self.root, self.only = resolved, None
        elif resolved.is_file() and resolved.suffix in TALK_SUFFIXES:
            self.root, self.only = resolved.parent, resolved.name
        else:
            raise ServeError(f"{path}: neither a directory nor a {' or '.join(TALK_SUFFIXES)} "
                             "file")
        self._probe_cache: dict[str, tuple[tuple[int, int], dict]] = {}
        self._rig_cache: dict[str, tuple[tuple[int, int], dict]] = {}
        self._head_cache: dict[str, tuple[tuple[int, int], tuple[bytes, int]]] = {}
        self._opus_cache: OrderedDict[str, tuple[tuple[int, int], bytes | None]] = \
            OrderedDict()

    def names(self) -> list[str]:
        """Relative POSIX paths of every talk, sorted."""
        if self.only is not None:
            return [self.only]
        out = []
        for dirpath, dirnames, filenames in os.walk(self.root):
            dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
            for name in filenames:
                if name.endswith(TALK_SUFFIXES) and not name.startswith("."):
                    full = Path(dirpath) / name
                    if self._inside(full):
                        out.append(full.relative_to(self.root).as_posix())
        return sorted(out)

    def _inside(self, path: Path) -> bool:
        try:
            real = path.resolve(strict=True)
        except (OSError, RuntimeError):
            return False
        return real.is_relative_to(self.root) and stat.S_ISREG(real.stat().st_mode)

    def resolve(self, name: str) -> Path | None:
        """The file of talk ``name``, or None if it is not a servable talk under the root."""
        if not name or "\x00" in name or "\\" in name or name.startswith("/"):
            return None
        parts = name.split("/")
        if any(p in ("", ".", "..") or p.startswith(".") for p in parts):
            return None
        if not name.endswith(TALK_SUFFIXES):
            return None
        if self.only is not None and name != self.only:
            return None
        path = self.root.joinpath(*parts)
        return path.resolve() if self._inside(path) else None

    def describe(self, name: str) -> dict:
        """Index entry of one talk: name, URL, size, and the prober's summary if it has one."""
        path = self.root / name
        st = path.stat()
        entry: dict = {"name": name, "url": "/talks/" + name, "size": st.st_size,
                       "mtime": st.st_mtime}
        key = (st.st_size, st.st_mtime_ns)
        cached = self._probe_cache.get(name)
        if cached is None or cached[0] != key:
            try:
                info = probe_mod.probe(path)
            except Mpeg4faError as exc:
                info = {"error": str(exc)}
            cached = (key, info)
            self._probe_cache[name] = cached
        info = cached[1]
        if "error" in info:
            entry["error"] = info["error"]
        for field in ("format", "duration", "header_bytes", "bit_rate"):
            if field in info:
                entry[field] = info[field]
        streams = info.get("streams", info.get("tracks"))  # VRT streams, MP4 tracks
        if streams:
            entry["streams"] = [{k: s[k] for k in ("type", "codec", "bitrate") if k in s}
                                for s in streams]
        return entry


    def _key(self, name: str) -> tuple[int, int]:
        st = (self.root / name).stat()
        return (st.st_size, st.st_mtime_ns)

    def rig(self, name: str) -> dict:
        """The animation rig (:func:`mpeg4fa.web.rig.animation_rig`) of the talk's head."""
        key = self._key(name)
        cached = self._rig_cache.get(name)
        if cached is None or cached[0] != key:
            path = self.root / name
            head = mp4_head() if name.endswith(MP4_SUFFIX) else talk_head(path)
            cached = (key, animation_rig(head))
            self._rig_cache[name] = cached
        return cached[1]

    def head_stream(self, name: str) -> tuple[bytes, int]:
        """The head talk ``name`` is played with, as a VRT stream of the head alone — the
        talk's own (VRT), the default head (MP4, which carries none) — and the length of its
        header (head model and previews; the full images follow). Kept per talk: a player
        asks for the two parts separately."""
        key = self._key(name)
        cached = self._head_cache.get(name)
        if cached is None or cached[0] != key:
            path = self.root / name
            assets = mp4_head_assets() if name.endswith(MP4_SUFFIX) else talk_assets(path)
            stream = mux_vrt(Talk(head=assets, title=f"head of {name}"))
            cached = (key, (stream, read_vrt(stream).header_bytes))
            self._head_cache[name] = cached
        return cached[1]

    def opus_version(self, name: str) -> bytes | None:
        """The talk with its G.723.1 speech transcoded to Opus (None if it has no G.723.1
        speech, and for MP4 talks: their speech is Opus or AAC). The last
        :data:`OPUS_CACHE_TALKS` results are kept in memory."""
        if name.endswith(MP4_SUFFIX):
            return None
        key = self._key(name)
        cached = self._opus_cache.get(name)
        if cached is None or cached[0] != key:
            started = time.monotonic()
            cached = (key, transcode_to_opus(self.root / name))
            if cached[1] is not None:
                log.info("%s: G.723.1 speech transcoded to Opus in %.2f s", name,
                         time.monotonic() - started)
            self._opus_cache[name] = cached
            while len(self._opus_cache) > OPUS_CACHE_TALKS:
                self._opus_cache.popitem(last=False)
        self._opus_cache.move_to_end(name)
        return cached[1]


#: How many transcoded talks the server keeps in memory.
OPUS_CACHE_TALKS = 8


def talk_assets(path: Path) -> HeadAssets:
    """The head assets the VRT talk at ``path`` carries, with the full texture and alpha
    table (a version-3 stream sends them after its header's previews)."""
    head = read_vrt(path).talk.head
    if head is None:
        raise ServeError(f"{path.name}: the talk carries no head model")
    return head


def talk_head(path: Path) -> HeadModel:
    """The head model carried in the header of the VRT talk at ``path`` (texture, alpha)."""
    from mpeg4fa.container.payloads import head_from_assets

    return head_from_assets(talk_assets(path), str(path))


@functools.cache
def mp4_head_assets() -> HeadAssets:
    """The head MP4 talks are played with (they carry none): the default head, as
    ``mpeg4fa render`` and ``mpeg4fa talk`` use, in the container form a VRT talk carries it
    in (texture scaled to the containers' size)."""
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.container.payloads import head_assets

    return head_assets(default_head())


@functools.cache
def mp4_head() -> HeadModel:
    """:func:`mp4_head_assets` as a head model: what the rig of an MP4 talk is made from."""
    from mpeg4fa.container.payloads import head_from_assets

    return head_from_assets(mp4_head_assets())


def transcode_to_opus(path: Path) -> bytes | None:
    """The VRT talk at ``path`` re-muxed with its G.723.1 speech decoded and coded as Opus
    (browsers have no G.723.1 decoder); None when there is nothing to transcode."""
    talk = read_vrt(path).talk
    if talk.speech is None or talk.speech.codec != "g723_1":
        return None
    pcm = decode_speech(talk.speech)
    talk.speech = encode_speech(pcm, talk.speech.sample_rate, "opus")
    return mux_vrt(talk)


LIBRARY = web.AppKey("library", TalkLibrary)
LIMITS = web.AppKey("limits", Limits)
STATE = web.AppKey("state", dict)


@web.middleware
async def _limit_middleware(request: web.Request, handler):
    state = request.app[STATE]
    limits = request.app[LIMITS]
    if request.method not in ("GET", "HEAD"):
        raise web.HTTPMethodNotAllowed(request.method, ["GET", "HEAD"])
    if request.content_length and request.content_length > limits.max_body_bytes:
        raise web.HTTPRequestEntityTooLarge(limits.max_body_bytes, request.content_length)
    if state["active"] >= limits.max_requests:
        state["rejected"] += 1
        log.warning("%s %s: 503, %d requests in flight (limit %d)", request.remote,
                    request.path, state["active"], limits.max_requests)
        raise web.HTTPServiceUnavailable(headers={"Retry-After": "1"},
                                         text="too many requests in flight\n")
    state["active"] += 1
    try:
        return await handler(request)
    finally:
        state["active"] -= 1


async def _player_page(request: web.Request) -> web.Response:
    return _static_response(request, STATIC_DIR / "index.html")


@functools.lru_cache(maxsize=64)
def _static_file(path: Path, mtime_ns: int) -> tuple[bytes, str]:
    """The bytes of a player file and their ETag (keyed by the file's mtime, so an edited
    file in a development checkout is served anew)."""
    data = path.read_bytes()
    return data, '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


def _static_response(request: web.Request, path: Path) -> web.Response:
    """A player file, gzip-compressed when the client accepts it (the player's files are
    ~197 KB as written, ~68 KB compressed), revalidated by its ETag (``304`` when unchanged)."""
    data, etag = _static_file(path, path.stat().st_mtime_ns)
    headers = {"Cache-Control": "no-cache", "ETag": etag}
    if request.headers.get("If-None-Match") == etag:
        return web.Response(status=304, headers=headers)
    media_type = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    resp = web.Response(body=data, content_type=media_type, headers=headers)
    resp.enable_compression()
    return resp


async def _static(request: web.Request) -> web.Response:
    """``GET /static/PATH``: a file of the player under :data:`STATIC_DIR`; ``..``, absolute
    paths and symlinks are refused with 404, as for talks."""
    rel = request.match_info["path"]
    root = STATIC_DIR.resolve()
    asked = root / rel.lstrip("/")
    # a path that resolves elsewhere went through ``..`` or a symlink
    if "\0" in rel or asked.resolve() != asked or not asked.is_file():
        raise web.HTTPNotFound(text="no such file\n")
    return _static_response(request, asked)


def dct_tables() -> dict:
    """What the JavaScript DCT face coder (``dct.js``, ``coding_type`` 1) needs: the canonical
    Huffman codes as symbols and code lengths (:mod:`mpeg4fa.fap.dct.tables`; AC pairs as
    ``[run, level]``), the normative inverse's integer basis (:mod:`mpeg4fa.fap.dct.transform`)
    and the value limits of the reconstruction (``docs/formats/fap-dct.md`` §3, §7)."""
    from mpeg4fa.fap import tables
    from mpeg4fa.fap.dct import tables as t
    from mpeg4fa.fap.dct import transform as dct_transform
    from mpeg4fa.fap.sequence import CODABLE_MAX

    def code(table) -> dict:
        return {"name": table.name, "lengths": list(table.lengths),
                "symbols": [list(s) if isinstance(s, tuple) else s for s in table.symbols]}

    return {
        "intraDc": code(t.INTRA_DC), "dcDiff": code(t.DC_DIFF), "ac": code(t.AC),
        "endOfBlock": t.END_OF_BLOCK, "escape": t.ESCAPE, "escapeRunBits": t.ESCAPE_RUN_BITS,
        "segmentLength": dct_transform.SEGMENT_LENGTH, "basisBits": dct_transform.BASIS_BITS,
        "acDivisor": dct_transform.AC_DIVISOR, "intBasis": dct_transform.INT_BASIS.tolist(),
        "codableMax": CODABLE_MAX.tolist(), "maxBlend": tables.MAX_BLEND,
        "maxIntensity": tables.MAX_INTENSITY, "numVisemes": tables.NUM_VISEMES,
        "numExpressions": tables.NUM_EXPRESSIONS,
    }


async def _fap_tables(request: web.Request) -> web.Response:
    """The FAP tables the JavaScript FBA decoder needs, from :mod:`mpeg4fa.fap.tables`, and
    its DCT face coder's (:func:`dct_tables`), the viseme/expression key frames and the
    animator's head-independent tables (:func:`mpeg4fa.web.rig.animator_tables`) the
    deformation needs and the generic head's topology section the head blobs refer to (the
    same for every talk, so loaded with the page, not with a talk)."""
    from mpeg4fa.fap import tables
    from mpeg4fa.fap.keyframes import EXPRESSION_KEYFRAMES, VISEME_KEYFRAMES
    from mpeg4fa.fdp.head_model import generic_topology
    from mpeg4fa.web.rig import animator_tables

    resp = web.json_response({
        "qp": tables.QP.tolist(),
        "iDefaultMax": tables.I_DEFAULT_MAX.tolist(),
        "pDefaultMax": tables.P_DEFAULT_MAX.tolist(),
        "groupBounds": list(tables.GROUP_BOUNDS),
        "expressions": [e.name for e in tables.EXPRESSIONS],
        "dct": dct_tables(),
        "keyframes": {"visemes": VISEME_KEYFRAMES.tolist(),
                      "expressions": EXPRESSION_KEYFRAMES.tolist()},
        "animator": animator_tables(),
        # the generic head's topology section, which head blobs of individualised heads
        # name instead of storing (docs/formats/head-model.md, flag 1)
        "genericTopology": base64.b64encode(generic_topology()).decode("ascii"),
    }, headers={"Cache-Control": "max-age=3600"})
    resp.enable_compression()
    return resp


async def _talk_index(request: web.Request) -> web.Response:
    library = request.app[LIBRARY]
    loop = asyncio.get_running_loop()
    # Probing reads files: keep it off the event loop.
    talks = await loop.run_in_executor(None, lambda: [library.describe(n)
                                                      for n in library.names()])
    resp = web.json_response({"talks": talks})
    resp.enable_compression()
    return resp


def _not_found(request: web.Request, name: str) -> web.HTTPNotFound:
    log.warning("%s: refused talk path %r (not a .vrt/.mp4 file under the served root)",
                request.remote, name)
    return web.HTTPNotFound(text="no such talk\n")


async def _of_talk(request: web.Request, make, what: str):
    """``make(name)`` (a TalkLibrary method) for the talk the request names, off the event
    loop; 404 for a name that is not a talk, 422 when the talk has no such thing."""
    library = request.app[LIBRARY]
    name = request.match_info["name"]
    if library.resolve(name) is None:
        raise _not_found(request, name)
    loop = asyncio.get_running_loop()
    try:
        return await loop.run_in_executor(None, make, name)
    except Mpeg4faError as exc:
        log.warning("%s: no %s: %s", name, what, exc)
        raise web.HTTPUnprocessableEntity(text=f"{exc}\n") from None


async def _rig(request: web.Request) -> web.Response:
    rig = await _of_talk(request, request.app[LIBRARY].rig, "animation rig")
    resp = web.json_response(rig, headers={"Cache-Control": "no-cache"})
    resp.enable_compression()
    return resp


#: ``/api/head/NAME?part=``: the bytes of the head stream a player asks for apart — the
#: header (head model and previews) before the talk, the full images after its first frame.
HEAD_PARTS = ("header", "images")


async def _head(request: web.Request) -> web.Response:
    part = request.query.get("part")
    if part is not None and part not in HEAD_PARTS:
        raise web.HTTPBadRequest(text=f"part must be one of {', '.join(HEAD_PARTS)}\n")
    body, cut = await _of_talk(request, request.app[LIBRARY].head_stream, "head")
    if part is not None:
        body = body[:cut] if part == "header" else body[cut:]
    return web.Response(body=body, content_type=VRT_MEDIA_TYPE,
                        headers={"Cache-Control": "no-cache"})


async def _talk(request: web.Request) -> web.StreamResponse:
    library = request.app[LIBRARY]
    limits = request.app[LIMITS]
    name = request.match_info["name"]
    path = library.resolve(name)
    if path is None:
        raise _not_found(request, name)
    body: bytes | None = None
    if request.query.get("speech") == "opus":
        loop = asyncio.get_running_loop()
        try:
            body = await loop.run_in_executor(None, library.opus_version, name)
        except Mpeg4faError as exc:
            log.warning("%s: cannot transcode to Opus: %s", name, exc)
            raise web.HTTPUnprocessableEntity(text=f"{exc}\n") from None
    with (open(path, "rb") if body is None else io.BytesIO(body)) as fh:
        size = len(body) if body is not None else os.fstat(fh.fileno()).st_size
        kind = MP4_MEDIA_TYPE if name.endswith(MP4_SUFFIX) else VRT_MEDIA_TYPE
        headers = {"Accept-Ranges": "bytes", "Content-Type": kind,
                   "Cache-Control": "no-cache"}
        rng = None
        if "Range" in request.headers:
            try:
                rng = parse_range(request.headers["Range"], size)
            except ValueError as exc:
                log.info("%s %s: 416 (%s)", request.remote, name, exc)
                raise web.HTTPRequestRangeNotSatisfiable(
                    headers={"Content-Range": f"bytes */{size}"}) from exc
        resp = web.StreamResponse(status=206 if rng else 200, headers=headers)
        if rng is not None:
            resp.headers["Content-Range"] = rng.content_range()
            resp.content_length = rng.length
            first, remaining = rng.first, rng.length
        else:
            # Progressive: chunked, written as read, so the player parses the header packets
            # while the rest is still on its way.
            resp.enable_chunked_encoding()
            first, remaining = 0, size
        await resp.prepare(request)
        if request.method == "HEAD":
            return resp
        fh.seek(first)
        sent = 0
        started = time.monotonic()
        loop = asyncio.get_running_loop()
        while remaining > 0:
            chunk = await loop.run_in_executor(None, fh.read, min(limits.chunk_bytes,
                                                                  remaining))
            if not chunk:
                break
            try:
                await asyncio.wait_for(resp.write(chunk), limits.stall_timeout)
            except TimeoutError:
                log.warning("%s %s: client stalled for %.0f s after %d bytes, aborting",
                            request.remote, name, limits.stall_timeout, sent)
                if request.transport is not None:
                    request.transport.close()
                return resp
            except ConnectionResetError:
                log.info("%s %s: client went away after %d bytes", request.remote, name,
                         sent)
                return resp
            sent += len(chunk)
            remaining -= len(chunk)
        await resp.write_eof()
        log.info("%s %s: sent %d bytes%s in %.2f s", request.remote, name, sent,
                 f" ({rng.content_range()})" if rng else " (chunked)",
                 time.monotonic() - started)
        return resp


def make_app(path: str | Path, limits: Limits | None = None) -> web.Application:
    """The aiohttp application serving the talks at ``path`` (directory or .vrt file)."""
    limits = limits or Limits()
    app = web.Application(middlewares=[_limit_middleware],
                          client_max_size=limits.max_body_bytes)
    app[LIBRARY] = TalkLibrary(path)
    app[LIMITS] = limits
    app[STATE] = {"active": 0, "rejected": 0}
    app.router.add_get("/", _player_page)
    app.router.add_get("/api/talks", _talk_index)
    app.router.add_get("/api/fap-tables", _fap_tables)
    app.router.add_get("/talks/{name:.+}", _talk)
    app.router.add_get("/api/rig/{name:.+}", _rig)
    app.router.add_get("/api/head/{name:.+}", _head)
    app.router.add_get("/static/{path:.+}", _static)
    return app


def handler_args(limits: Limits) -> dict:
    """Keyword arguments for aiohttp's per-connection handler that apply ``limits``."""
    return {"keepalive_timeout": limits.idle_timeout,
            "max_line_size": limits.max_header_bytes,
            "max_field_size": limits.max_header_bytes}


async def start(path: str | Path, host: str = "127.0.0.1", port: int = 8000,
                limits: Limits | None = None) -> web.AppRunner:
    """Start serving in the running event loop; returns the runner (``await runner.cleanup()``)."""
    if not 0 <= port <= 65535:
        raise ServeError(f"port {port}: TCP ports lie in 0..65535 (0 = any free port)")
    limits = limits or Limits()
    app = make_app(path, limits)
    runner = web.AppRunner(app, **handler_args(limits),
                           access_log_format='%a "%r" %s %b bytes %Tf s "%{User-Agent}i"')
    await runner.setup()
    site = web.TCPSite(runner, host, port, backlog=limits.max_requests)
    try:
        await site.start()
    except OSError as exc:  # port in use, no such address, not allowed (< 1024)
        await runner.cleanup()
        why = exc.strerror or str(exc)
        if exc.errno == errno.EADDRINUSE:
            why = "address already in use (another server? try --port 0 for any free port)"
        raise ServeError(f"cannot listen on {host}:{port}: {why}") from None
    return runner


def bound_port(runner: web.AppRunner) -> int:
    """The TCP port ``runner`` listens on (useful with ``port=0``)."""
    for address in runner.addresses:
        if isinstance(address, tuple):
            return int(address[1])
    raise ServeError("server is not listening")


class ServerThread:
    """``mpeg4fa serve`` in a background thread with its own event loop (tests, benchmarks).

    ``with ServerThread(path) as srv: srv.url`` — listens on loopback, any free port.
    """

    def __init__(self, path: str | Path, limits: Limits | None = None,
                 host: str = "127.0.0.1") -> None:
        self.path, self.limits, self.host = path, limits, host
        self.url = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    def __enter__(self) -> ServerThread:
        self._thread = threading.Thread(target=self._run, name="mpeg4fa-serve", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise self._error
        return self

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            runner = loop.run_until_complete(start(self.path, self.host, 0, self.limits))
        except BaseException as exc:  # reported to the starting thread
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self.url = f"http://{self.host}:{bound_port(runner)}"
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(runner.cleanup())
            loop.close()

    def __exit__(self, *exc) -> None:
        if self._loop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(30)
