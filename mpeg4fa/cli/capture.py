"""``mpeg4fa capture compensate|to-fap|keyframes``: head-motion compensation of C3D captures,
conversion of captures to FAP files and key frames (paper Sections 3 and 4.2)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mpeg4fa.capture.adjust import (
    HEAD_POSES,
    FapConversion,
    capture_to_faps,
    extract_key_frames,
    key_frame,
    kind_of,
    resample,
)
from mpeg4fa.capture.c3d_io import C3DData, read_c3d, write_c3d
from mpeg4fa.capture.compensate import (
    CompensationOptions,
    HeadMotion,
    compensate_capture,
    rigidity,
)
from mpeg4fa.capture.markerset import (
    DEFAULTS,
    MarkerSet,
    recognise_markerset,
)
from mpeg4fa.capture.pivot import COSTS, OPTIMIZERS
from mpeg4fa.cli._common import progress_steps, writable
from mpeg4fa.errors import CaptureError, ParameterError, naming_file
from mpeg4fa.exchange import load
from mpeg4fa.fap.keyframe_file import KeyFrameFile, write_keyframes

__all__ = ["plot_trajectories", "register", "run_compensate", "run_keyframes", "run_to_fap"]


def _markers(spec: str | None, data: C3DData, path: str) -> MarkerSet | None:
    """The ``--markers`` file or built-in set; without it, the built-in set the capture's
    labels match, if any."""
    if spec is None:
        found = recognise_markerset(data.labels)
        if found is not None:
            print(f"{path}: the marker labels match the built-in set {found.name!r}",
                  file=sys.stderr)
        return found
    return load("markerset", spec)


def _vector(text: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise CaptureError(f"{what} must be x,y,z, not {text!r}") from None
    if v.shape != (3,):
        raise CaptureError(f"{what} must be x,y,z, not {text!r}")
    return v


def _options(args: argparse.Namespace, markers: MarkerSet | None) -> CompensationOptions:
    guess = (_vector(args.pivot_guess, "--pivot-guess") if args.pivot_guess
             else (markers.pivot_guess if markers is not None else None))
    cost = COSTS[args.pivot_cost]
    given = {k: v for k, v in (("w1", args.w1), ("w2", args.w2), ("w3", args.w3),
                               ("C", args.pull)) if v is not None}
    return CompensationOptions(
        method=args.method, basis=args.basis, ref_frame=args.ref_frame, smooth=args.smooth,
        quasi_rigid=args.quasi_rigid, pivot_guess=guess, optimizer=args.optimizer,
        pivot_weights=cost(**given), offset_window=args.offset_window)


def _reference(args: argparse.Namespace, markers: MarkerSet | None) -> list[str]:
    if args.reference:
        return [s.strip() for s in args.reference.split(",") if s.strip()]
    if markers is not None:
        return markers.reference
    raise CaptureError(f"{args.input}: the marker labels match no built-in set "
                       f"({', '.join(DEFAULTS)}); give --reference A,B,C or --markers SET.json")


def _read_capture(args: argparse.Namespace, step: Callable[[str], None]
                  ) -> tuple[C3DData, MarkerSet | None]:
    """The capture ``args.input`` and its marker set (``--markers``, or the built-in set its
    labels match; None if none does)."""
    step("reading the capture")
    data = read_c3d(args.input)
    return data, _markers(args.markers, data, args.input)


def _need_markers(args: argparse.Namespace, markers: MarkerSet | None) -> MarkerSet:
    """``markers``, or a CaptureError when the capture has no marker set (the FAP
    conversion needs the feature-point mapping)."""
    if markers is None:
        raise CaptureError(f"{args.input}: the marker labels match no built-in set "
                           f"({', '.join(DEFAULTS)}); give --markers SET.json (feature-point "
                           f"mapping and regions)")
    return markers


def _compensate(args: argparse.Namespace, step: Callable[[str], None], data: C3DData,
                markers: MarkerSet | None) -> tuple[C3DData, HeadMotion, list[str]]:
    reference = _reference(args, markers)
    options = _options(args, markers)
    step("fitting the head motion")
    with naming_file(args.input):
        out, motion = compensate_capture(data, reference, options)
    return out, motion, reference


def _report(data: C3DData, out: C3DData, motion: HeadMotion, reference: list[str]) -> dict:
    """The ``--report`` JSON: the motion, and the reference markers' spread before/after."""
    report = motion.report(data.labels)
    ref_idx = [data.index(r) for r in reference]
    report["reference"] = reference
    report["rate"] = data.rate
    report["units"] = data.units
    with np.errstate(invalid="ignore"):
        report["reference_spread_mm"] = {
            "raw": float(np.nanmean(np.nanstd(data.points[:, ref_idx], axis=0))),
            "compensated": float(np.nanmean(np.nanstd(out.points[:, ref_idx], axis=0))),
        }
    report["reference_pair_distance_std_mm"] = rigidity(data.points, ref_idx)
    return report


def run_compensate(args: argparse.Namespace) -> int:
    outputs = [writable(args.output)]
    outputs += [writable(p) for p in (args.report, args.plot) if p]
    with progress_steps(args.quiet, 2 + len(outputs)) as step:
        data, markers = _read_capture(args, step)
        out, motion, reference = _compensate(args, step, data, markers)
        step("writing the compensated capture")
        write_c3d(out, args.output)
        if args.report:
            step("writing the report")
            Path(args.report).write_text(
                json.dumps(_report(data, out, motion, reference), indent=1) + "\n",
                encoding="utf-8")
        if args.plot:
            step("plotting")
            plot_trajectories(data, out, reference, args.plot)
    print(f"{args.output}: {data.n_frames} frames compensated ({motion.method}, "
          f"{motion.iterations} iterations); pivot "
          f"{', '.join(f'{v:.1f}' for v in motion.pivot)} {data.units}")
    return 0


def plot_trajectories(raw: C3DData, comp: C3DData, reference: list[str], path: str,
                      labels: list[str] | None = None) -> None:
    """Raw vs compensated x/y/z of a reference marker and two face markers (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if labels is None:
        others = [lab for lab in raw.labels if lab not in reference
                  and raw.valid[:, raw.index(lab)].mean() > 0.5]
        labels = [reference[0]] + others[:1] + others[-1:]
    t = np.arange(raw.n_frames) / raw.rate
    fig, axes = plt.subplots(len(labels), 3, figsize=(12, 2.4 * len(labels)), squeeze=False,
                             sharex=True)
    for row, lab in enumerate(labels):
        j = raw.index(lab)
        for ax_i, axis in enumerate("xyz"):
            ax = axes[row, ax_i]
            r = raw.points[:, j, ax_i]
            c = comp.points[:, j, ax_i]
            ax.plot(t, r - np.nanmean(r), lw=0.8, label="raw")
            ax.plot(t, c - np.nanmean(c), lw=0.8, label="compensated")
            ax.set_title(f"{lab} {axis}", fontsize=9)
            ax.set_ylabel(raw.units or "units")
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("s")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _head_units(args: argparse.Namespace):
    """The head's feature points and FAPU (``--head``, default the built-in head)."""
    from mpeg4fa.fdp.fapu import Fapu

    head = load("head", args.head)
    points = head.feature_point_positions()
    try:
        return points, Fapu.from_feature_points(points)
    except ParameterError as exc:
        raise CaptureError(f"head model: {exc}") from None


def _convert(args: argparse.Namespace, step: Callable[[str], None], points, fapu,
             head_rotation: bool = False, head_pose: str = "median") -> FapConversion:
    """Compensate ``args.input`` and convert it to FAPs for the head (Section 4.2)."""
    data, found = _read_capture(args, step)
    markers = _need_markers(args, found)
    out, motion, _ = _compensate(args, step, data, markers)
    step("converting to FAPs")
    return capture_to_faps(out.points, out.labels, out.rate, markers, points, fapu,
                           neutral_frame=args.neutral_frame,
                           motion=motion if head_rotation else None,
                           head_pose=head_pose,
                           name=Path(args.input).stem)


def run_to_fap(args: argparse.Namespace) -> int:
    from mpeg4fa.fap.fapfile import write_fap

    writable(args.output)
    keyframes = None
    if args.labels:
        keyframes = writable(args.keyframes or Path(args.output).with_suffix(".keys.json"))
    if args.fps is not None and not args.fps > 0:
        raise CaptureError(f"--fps {args.fps:g}: must be positive")
    points, fapu = _head_units(args)
    labels = load("labels", args.labels) if args.labels else None
    with progress_steps(args.quiet, 4) as step:
        conv = _convert(args, step, points, fapu, args.head_rotation, args.head_pose)
        seq = resample(conv.sequence, args.fps) if args.fps else conv.sequence
        step("writing the FAP file")
        write_fap(seq, args.output)
        if keyframes is not None and labels is not None:
            write_keyframes(KeyFrameFile(extract_key_frames(seq, labels),
                                         Path(args.input).name), keyframes)
    print(f"{args.output}: {len(seq)} frames at {seq.frame_rate:g} fps, "
          f"{len(seq.faps_used())} FAPs")
    return 0


def _at(spec: str) -> tuple[str, str, float, float]:
    """``NAME=T`` or ``NAME=T0:T1`` → (kind, name, start, end)."""
    name, sep, times = spec.partition("=")
    try:
        parts = [float(x) for x in times.split(":")] if sep else []
    except ValueError:
        parts = []
    if len(parts) not in (1, 2):
        raise CaptureError(f"--at {spec!r}: expected NAME=SECONDS or NAME=START:END")
    kind = kind_of(name)
    if name.lower() in ("sil", "neutral", "0"):
        raise CaptureError(f"--at {spec!r}: {name} is the neutral face, not a key frame")
    return kind, name, parts[0], parts[-1]


def run_keyframes(args: argparse.Namespace) -> int:
    writable(args.output)
    specs = [_at(s) for s in args.at]
    points, fapu = _head_units(args)
    with progress_steps(args.quiet, 4) as step:
        seq = _convert(args, step, points, fapu).sequence
        step("picking the key frames")
        keys = []
        for kind, name, start, end in specs:
            try:
                keys.append(key_frame(seq, kind, name, start, end))
            except KeyError as exc:
                raise CaptureError(f"--at {name}: {exc.args[0]}") from None
        write_keyframes(KeyFrameFile(keys, Path(args.input).name), args.output)
    print(f"{args.output}: {len(keys)} key frames "
          f"({', '.join(f'{k.name}@{seq.timestamps[k.frame]:.2f}s' for k in keys)})")
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN.c3d")
    p.add_argument("--reference", metavar="A,B,C[,...]",
                   help="rigid reference markers (default: the marker set's)")
    p.add_argument("--markers", metavar="SET.json",
                   help=f"marker-set JSON, or a built-in set ({', '.join(DEFAULTS)}); "
                        f"default: the built-in set the capture's labels match")
    d = CompensationOptions()
    p.add_argument("--method", choices=("linear", "svd"), default=d.method,
                   help="per-frame rigid fit: the paper's linear method or SVD (default)")
    p.add_argument("--basis", choices=("consecutive", "anchor"), default=d.basis,
                   help="linear method's vectors: the paper's consecutive differences "
                        "(default) or from one anchor marker")
    p.add_argument("--ref-frame", type=int, default=0, help="reference frame (0-based)")
    p.add_argument("--smooth", type=float, default=d.smooth, metavar="SECONDS",
                   help=f"Savitzky-Golay window for the head motion (default {d.smooth}; "
                        "0 = per frame, the paper)")
    p.add_argument("--quasi-rigid", action=argparse.BooleanOptionalAction,
                   default=d.quasi_rigid,
                   help="also use markers that prove rigid, weighted by their rigidity "
                        "(default on; --no-quasi-rigid: the reference markers only)")
    p.add_argument("--pivot-guess", metavar="X,Y,Z", help="origin of eq. 4's pull")
    p.add_argument("--pivot-cost", choices=tuple(COSTS), default="ours",
                   help="eq. 4 variant: the paper's as written, or ours (default, measured "
                        "better; docs/capture.md)")
    p.add_argument("--offset-window", type=float, default=d.offset_window, metavar="SECONDS",
                   help="moving average giving the translation offsets the pivot step "
                        f"removes (default {d.offset_window} s; 0 = none)")
    p.add_argument("--optimizer", choices=OPTIMIZERS, default=d.optimizer,
                   help="pivot search: Gauss-Newton / IRLS (default), gradient descent or "
                        "scipy L-BFGS-B")
    p.add_argument("--w1", type=float, help="eq. 4 angle-term weight (default 1)")
    p.add_argument("--w2", type=float, help="eq. 4 edge-length weight (default 1)")
    p.add_argument("--w3", type=float, help="eq. 4 pull weight (default 1)")
    p.add_argument("--pull", type=float,
                   help="eq. 4 pull scale C (ours: 1e-6 /mm², multiplies; paper: 1000, "
                        "divides)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("capture")
    cmds = p.add_subparsers(dest="capture_command", metavar="ACTION", required=True)

    c = cmds.add_parser("compensate", help="remove global head motion from a C3D capture")
    _common(c)
    c.add_argument("-o", "--output", required=True, metavar="OUT.c3d")
    c.add_argument("--report", metavar="OUT.json",
                   help="write the pivot, iterations and per-frame R and t as JSON")
    c.add_argument("--plot", metavar="OUT.png", help="raw vs compensated trajectories")
    c.set_defaults(func=run_compensate)

    f = cmds.add_parser("to-fap", help="convert a C3D capture to a FAP file for a head model")
    _common(f)
    f.add_argument("--head", metavar="HEAD", help="head model file (default: built-in head)")
    f.add_argument("-o", "--output", required=True, metavar="OUT.fap")
    f.add_argument("--neutral-frame", type=int, default=0, help="frame of the neutral face")
    f.add_argument("--fps", type=float, help="output frame rate (default: the capture's)")
    f.add_argument("--head-rotation", action="store_true",
                   help="also write head pitch/yaw/roll (FAPs 48-50)")
    f.add_argument("--head-pose", choices=HEAD_POSES, default="median",
                   help="FAPs 48-50 measured from the take's median head pose (default) or "
                        "from the neutral frame's")
    f.add_argument("--labels", metavar="RANGES.json",
                   help="labelled viseme/expression time ranges for key frames")
    f.add_argument("--keyframes", metavar="OUT.json",
                   help="key-frame output (default: OUT.keys.json next to the FAP file)")
    f.set_defaults(func=run_to_fap)

    k = cmds.add_parser("keyframes", help="viseme/expression key frames from a capture "
                                          "(for --keyframes of talk, render, lipsync)")
    _common(k)
    k.add_argument("--at", action="append", required=True, metavar="NAME=T[:T2]",
                   help="a viseme (aa, oh, ...) or expression (joy, ...) at T s, or the "
                        "frame of largest motion between T and T2 s; repeat")
    k.add_argument("--head", metavar="HEAD", help="head model file (default: built-in head)")
    k.add_argument("--neutral-frame", type=int, default=0, help="frame of the neutral face")
    k.add_argument("-o", "--output", required=True, metavar="KEYS.json")
    k.set_defaults(func=run_keyframes)
