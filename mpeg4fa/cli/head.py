"""``mpeg4fa head``: build, export and describe 2½-D head models.

* ``mpeg4fa head build PHOTO POINTS.json -o OUT.ply|.obj|.glb``: individualise the generic
  mask to a front photo (point file format: docs/formats/head-model.md §3);
* ``mpeg4fa head default -o OUT`` / ``mpeg4fa head generic -o OUT``: write the embedded
  Grace Hopper head or the generic mask;
* ``mpeg4fa head show HEAD.ply [--json]``: sizes, labels, FAPU and blob size of a head.

A written head is loaded again with ``--head OUT`` by ``mpeg4fa render`` and ``mpeg4fa mux``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

__all__ = ["describe", "register", "run"]

if TYPE_CHECKING:
    from mpeg4fa.fdp.head_model import HeadModel


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("head", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="head_command", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="individualise the generic mask to a front photo")
    b.add_argument("photo", type=Path, help="front photo (any image Pillow reads)")
    b.add_argument("points", type=Path, help="photo point file (JSON)")
    b.add_argument("-o", "--output", type=Path, required=True, help="OUT.ply, .obj or .glb")
    for name, what in (("default", "the embedded Grace Hopper head"),
                       ("generic", "the generic mask (no texture)")):
        s = sub.add_parser(name, help=f"write {what}")
        s.add_argument("-o", "--output", type=Path, required=True, help="OUT.ply, .obj or .glb")
    s = sub.add_parser("show", help="describe a head")
    s.add_argument("head", type=Path, help="HEAD.ply, .obj or .glb (with its .json)")
    s.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def describe(head: HeadModel) -> dict:
    """Sizes, labels, regions, FAPU (mm) and blob size of ``head``."""
    from mpeg4fa.fdp.fapu import Fapu
    from mpeg4fa.fdp.head_model import REGIONS
    fapu = Fapu.from_feature_points(head.feature_point_positions())
    counts = {name: int((head.regions == i).sum()) for i, name in enumerate(REGIONS)}
    return {
        "name": head.name, "vertices": len(head.vertices), "triangles": len(head.triangles),
        "feature_points": sorted(head.feature_points,
                                 key=lambda s: tuple(int(c) for c in s.split("."))),
        "regions": counts, "static_vertices": int(head.static.sum()),
        "neck_joint_mm": [round(float(c), 3) for c in head.neck_joint],
        "fapu_mm": {k: round(v, 4) for k, v in fapu.as_dict().items()
                    if k.endswith("0")},
        "texture": None if head.texture is None else list(head.texture.shape[1::-1]),
        "blob_bytes": len(head.to_bytes()),
    }


def run(args: argparse.Namespace) -> int:
    from mpeg4fa.fdp.head_model import load_head, save_head

    if args.head_command == "show":
        info = describe(load_head(args.head))
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            for key, value in info.items():
                if key == "feature_points":
                    value = f"{len(value)}: {' '.join(value)}"
                print(f"{key:16} {value}")
        return 0
    if args.head_command == "build":
        from mpeg4fa.animation.individualise import individualise_files
        head = individualise_files(args.photo, args.points)
    elif args.head_command == "default":
        from mpeg4fa.animation.individualise import default_head
        head = default_head()
    else:
        from mpeg4fa.fdp.generic_head import generic_head
        head = generic_head()
    save_head(head, args.output)
    print(f"wrote {args.output} ({len(head.vertices)} vertices, {len(head.triangles)} "
          f"triangles, {len(head.feature_points)} feature points)")
    return 0
