"""``mpeg4fa render``: FAP streams and containers to MP4 or PNG frames; still pictures.

    mpeg4fa render IN.fap|IN.fba|IN.vrt|IN.asf [--head HEAD] -o OUT.mp4|OUT_DIR
                   [--size 256] [--background IMG|COLOUR] [--camera perspective|orthographic]
    mpeg4fa render --still "viseme=10" "expression=joy:40" "3=200" -o face.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mpeg4fa.cli._common import progress_bar, writable

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render",
        description="Decode a FAP stream (ASCII .fap, FBA bitstream, raw FAP) or a VRT/ASF "
                    "container and render the head: an .mp4 (H.264, with the speech track "
                    "when the input carries one) or a directory of PNG frames. With --still, "
                    "render one picture from FAP assignments.")
    p.add_argument("input", nargs="?", help="FAP stream, VRT stream or ASF file")
    p.add_argument("-o", "--output", required=True,
                   help="OUT.mp4, a directory for PNG frames, or (with --still) a .png file")
    p.add_argument("--still", nargs="+", metavar="FAP=VALUE",
                   help='FAP assignments for one picture: "viseme=10", "expression=joy:40", '
                        '"3=200" (FAP number or name = FAPU)')
    p.add_argument("--head", help="head model file (mesh + JSON labels, see save_head); "
                                  "default: the head the container carries, else the "
                                  "built-in head")
    p.add_argument("--size", type=int, default=256, help="frame width and height, px "
                                                         "(default 256)")
    p.add_argument("--background", help="background image file or colour (name, #rrggbb, "
                                        "r,g,b); default: the container's, else grey")
    p.add_argument("--camera", choices=("perspective", "orthographic"),
                   default="perspective", help="projection (default perspective)")
    p.add_argument("--frames", type=int, metavar="N",
                   help="render only the first N frames (a quick look at a long stream)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--keyframes", metavar="KEYS.json",
                   help="viseme/expression key frames (mpeg4fa capture keyframes) that FAP 1 "
                        "and FAP 2 select instead of the built-in ones")
    p.set_defaults(func=run)


def _head(args: argparse.Namespace, carried):
    from mpeg4fa.animation.individualise import default_head
    from mpeg4fa.errors import RenderError
    from mpeg4fa.fdp.head_model import load_head

    head = load_head(args.head) if args.head else carried or default_head()
    if head.texture is None:
        raise RenderError(f"{args.head or 'the head'}: a head without texture cannot be "
                          f"rendered (individualise it with a photo first)")
    return head


def _background(args: argparse.Namespace, carried, size: int):
    from mpeg4fa.render.composite import background_from, fit_background

    if args.background:
        return background_from(args.background, size, size)
    return None if carried is None else fit_background(carried, size, size)


def _renderer(args: argparse.Namespace, head, background):
    from mpeg4fa.animation import default_camera
    from mpeg4fa.decoder.renderer import FaceRenderer
    from mpeg4fa.fap.keyframe_file import read_keyframes

    keys = read_keyframes(args.keyframes) if args.keyframes else None
    return FaceRenderer(head, args.size, camera=default_camera(head, args.camera),
                        background=background, keyframes=keys)


def _still(args: argparse.Namespace) -> int:
    from PIL import Image

    from mpeg4fa.decoder.still import frame_from_assignments
    from mpeg4fa.errors import RenderError

    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise RenderError(f"--still writes a .png file, not {out}")
    writable(out)
    frame = frame_from_assignments(args.still)
    head = _head(args, None)
    picture = _renderer(args, head, _background(args, None, args.size)).frame(frame)
    Image.fromarray(picture).save(out)
    if not args.quiet:
        print(f"wrote {out} ({args.size}×{args.size})", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.errors import RenderError
    from mpeg4fa.render.composite import check_frame_size

    check_frame_size(args.size)
    if args.still:
        if args.input:
            raise RenderError("give either an input file or --still, not both")
        return _still(args)
    if not args.input:
        raise RenderError("an input file (or --still) is required")
    from mpeg4fa.decoder.source import open_source
    from mpeg4fa.decoder.video import Mp4Writer, PngWriter

    out = Path(args.output)
    if out.suffix.lower() == ".mp4":
        writable(out)
    elif out.suffix:
        raise RenderError(f"output must be an .mp4 file or a directory, not {out}")
    source = open_source(args.input)
    # decoded values are rendered as the stream says (the animator clamps the weights)
    seq = source.faps.validate(codable=False)
    if not len(seq):
        raise RenderError(f"{args.input}: no FAP frames to render")
    if args.frames is not None:
        if args.frames < 1:
            raise RenderError(f"--frames must be at least 1, got {args.frames}")
        seq = seq.slice(0, args.frames)
    renderer = _renderer(args, _head(args, source.head),
                         _background(args, source.background, args.size))
    sink: Mp4Writer | PngWriter
    if out.suffix:
        sink = Mp4Writer(out, args.size, args.size, seq.frame_rate, source.speech)
    else:
        sink = PngWriter(out)
    with progress_bar(args.quiet) as progress, sink:
        task = progress.add_task("rendering", total=len(seq))
        slots = seq.frame_numbers - seq.frame_numbers[0]
        for i, picture in enumerate(renderer.frames(seq, lambda _: progress.advance(task))):
            sink.write(picture, int(slots[i]))
    if not args.quiet:
        what = "with speech" if source.speech and isinstance(sink, Mp4Writer) else "no speech"
        print(f"wrote {out}: {sink.frames} frames at {seq.frame_rate:g} fps, "
              f"{args.size}×{args.size}, {what}", file=sys.stderr)
    return 0
