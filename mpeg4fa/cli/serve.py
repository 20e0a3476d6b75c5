"""``mpeg4fa serve DIR|FILE [--host 127.0.0.1] [--port N]``: the web player and its talks."""

from __future__ import annotations

import argparse
import ipaddress
import logging
import sys

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        description="Serve the .vrt and .mp4 talks of DIR (or the one talk FILE) "
                    "progressively and "
                    "with HTTP Range, their index at /api/talks, and the player at /.")
    p.add_argument("path", metavar="DIR|FILE", help="directory of .vrt/.mp4 talks, or one")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default: loopback only, 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0 = any)")
    p.add_argument("--max-requests", type=int, default=256,
                   help="requests in flight at once before answering 503 (default 256)")
    p.add_argument("--idle-timeout", type=float, default=15.0,
                   help="seconds an idle connection is kept open (default 15)")
    p.add_argument("--quiet", action="store_true", help="log warnings only (no access log)")
    p.set_defaults(func=run)


async def _serve(args: argparse.Namespace) -> None:
    import asyncio

    from mpeg4fa.web.server import Limits, bound_port, start

    limits = Limits(max_requests=args.max_requests, idle_timeout=args.idle_timeout)
    runner = await start(args.path, args.host, args.port, limits)
    port = bound_port(runner)
    host = f"[{args.host}]" if ":" in args.host else args.host
    logging.getLogger("mpeg4fa.web").warning("serving %s at http://%s:%d/ (Ctrl-C stops)",
                                             args.path, host, port)
    try:
        await asyncio.Event().wait()
    finally:
        await runner.cleanup()


def run(args: argparse.Namespace) -> int:
    import asyncio

    from mpeg4fa.errors import ServeError

    if args.max_requests < 1:
        raise ServeError(f"--max-requests {args.max_requests}: must be at least 1")
    if not args.idle_timeout > 0:
        raise ServeError(f"--idle-timeout {args.idle_timeout:g}: must be a positive number "
                         f"of seconds")
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s",
                        stream=sys.stderr)
    try:
        if not ipaddress.ip_address(args.host).is_loopback:
            logging.getLogger("mpeg4fa.web").warning(
                "listening on %s: reachable from other machines", args.host)
    except ValueError:
        logging.getLogger("mpeg4fa.web").warning(
            "listening on host name %s: may be reachable from other machines", args.host)
    asyncio.run(_serve(args))
    return 0
