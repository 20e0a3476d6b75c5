"""Key frames from captured data (paper §4.2): ``mpeg4fa capture keyframes`` on synthetic
captures with known key shapes and on Facial-Sing.c3d, the key-frame file, and
``--keyframes`` in the animator, lip sync and ``mpeg4fa render``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from mpeg4fa.animation import FaceAnimator
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.capture.adjust import (
    FACE_RANGES,
    INNER_FROM_OUTER,
    LIP_PAIRS,
    face_axes,
    head_distances,
    scaling,
    subject_distances,
)
from mpeg4fa.capture.c3d_io import C3DData, write_c3d
from mpeg4fa.capture.markerset import default_markerset
from mpeg4fa.capture.synthetic import NEUTRAL, generate
from mpeg4fa.cli import main
from mpeg4fa.errors import KeyFrameFileError
from mpeg4fa.fap.keyframe_file import read_keyframes
from mpeg4fa.fap.keyframes import VISEME_KEYFRAMES, key_tables
from mpeg4fa.fap.sequence import FapFrame, VisemeParams
from mpeg4fa.fap.tables import FAPS, NUM_FAPS
from mpeg4fa.fdp.fapu import Fapu
from mpeg4fa.speech.coarticulation import JAW_LOUD, JAW_QUIET, LIP_FAPS, VisemeSegment
from mpeg4fa.speech.lipsync import visemes_to_sequence

RATE = 60.0
#: key shapes: name → centre time (s); each is held 0.6 s between 0.3 s ramps
SHAPES = {"aa": 1.5, "oh": 3.0, "joy": 4.5}


def _known_shapes(seed: int = 5) -> tuple[dict[str, dict[int, int]], np.ndarray]:
    """Random integer FAP values within the face ranges for every translational FAP of a
    marked feature point, and the head-frame marker displacements (mm) that
    produce them on the default head after the Section 4.2 scaling."""
    ms = default_markerset("paper23")
    labels = list(NEUTRAL)
    neutral = np.array([NEUTRAL[k] for k in labels])
    head_fp = default_head().feature_point_positions()
    fapu = Fapu.from_feature_points(head_fp)
    axes = face_axes(neutral, labels, ms)              # face axes in head coordinates
    scale = scaling(subject_distances(neutral @ axes.T, labels, ms), head_distances(head_fp))
    direction = fapu.displacement_matrix()
    rng = np.random.default_rng(seed)
    n = int(round(6.0 * RATE))
    t = np.arange(n) / RATE
    disp = np.zeros((n, len(labels), 3))
    shapes: dict[str, dict[int, int]] = {}
    for name, centre in SHAPES.items():
        env = np.clip(np.minimum(t - (centre - 0.6), (centre + 0.6) - t) / 0.3, 0.0, 1.0)
        values: dict[int, int] = {}
        for info in FAPS:
            if info.feature_point in ms.feature_points.values() and direction[
                    info.number - 1].any():
                # within the face's range (else the conversion scales the shape down)
                lo, hi = FACE_RANGES.get(info.number, (-300, 300))
                side = hi if (lo == 0 or rng.random() < 0.5) else lo
                values[info.number] = int(round(rng.uniform(0.2, 0.8) * side)) or 1
        for up, low, _, _ in LIP_PAIRS:        # lips that open, never cross
            if up in values and low in values and values[up] + values[low] > 0:
                values[low] = -values[up] - 10
            o_up, o_low = INNER_FROM_OUTER.get(up), INNER_FROM_OUTER.get(low)
            if o_up in values and o_low not in values:   # closed inner lips: only open
                values[o_up] = -abs(values[o_up])
        for label, fp in ms.feature_points.items():
            j = labels.index(label)
            region = ms.region_of(label)
            factor = np.array(scale.upper if region == "upper" else scale.lower
                              if region in ("lips", "chin") else (1.0, 1.0, 1.0))
            face = np.zeros(3)
            for info in FAPS:
                if info.feature_point == fp and info.number in values:
                    face += values[info.number] * direction[info.number - 1] / factor
            disp[:, j] += env[:, None] * (face @ axes)[None]
        # the marker set has no inner-lip markers: the inner lips follow the outer ones
        shapes[name] = {**{i: values[o] for i, o in INNER_FROM_OUTER.items() if o in values},
                        **values}
    return shapes, disp


@pytest.fixture(scope="module")
def known_capture(tmp_path_factory):
    shapes, disp = _known_shapes()
    sc = generate(6.0, RATE, 0.0, translation_mm=2.0, seed=8, displacements=disp)
    path = tmp_path_factory.mktemp("keys") / "known.c3d"
    write_c3d(C3DData(sc.points, sc.labels, sc.rate, "mm"), path)
    return shapes, path


@pytest.mark.parametrize("extra", [[], ["--smooth", "0", "--no-quasi-rigid"]])
def test_round_trip_recovers_known_key_shapes(known_capture, tmp_path, extra):
    shapes, path = known_capture
    out = tmp_path / "keys.json"
    at = [f"--at={name}={t}" if name != "joy" else f"--at=joy={t - 0.2}:{t + 0.2}"
          for name, t in SHAPES.items()]
    assert main(["capture", "keyframes", str(path), "--markers", "paper23", *at,
                 "-o", str(out), *extra]) == 0
    keys = {k.name: k for k in read_keyframes(out).keyframes}
    assert keys["aa"].kind == "viseme" and keys["aa"].number == 10
    assert keys["oh"].number == 13 and keys["joy"].kind == "expression"
    for name, want in shapes.items():
        # noise-free: every FAP exactly (values are whole FAP steps, so an error of 0.1
        # step or more in the chain would show as a different integer somewhere)
        assert keys[name].faps == want, name


def test_bad_at_and_bad_files(known_capture, tmp_path, capsys):
    _, path = known_capture
    out = tmp_path / "k.json"
    for at, msg in (("aa", "NAME=SECONDS"), ("zz=1.0", "neither a viseme"),
                    ("aa=99", "outside the capture"), ("sil=1.0", "neutral face"),
                    ("aa=2:1", "ends before")):
        assert main(["capture", "keyframes", str(path), "--markers", "paper23",
                     "--at", at, "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert "mpeg4fa capture keyframes: error:" in err and msg in err, (at, err)
    bad = tmp_path / "bad.json"
    for obj, msg in (({"format": "x"}, "not a key-frame file"),
                     ({"format": "mpeg4fa-keyframes", "version": 1, "keyframes": [
                         {"kind": "viseme", "number": 15, "faps": {}}]}, "number 15"),
                     ({"format": "mpeg4fa-keyframes", "version": 1, "keyframes": [
                         {"kind": "viseme", "number": 3, "faps": {"1": 5}}]}, "FAP '1'"),
                     ({"format": "mpeg4fa-keyframes", "version": 1, "keyframes": [
                         {"kind": "viseme", "number": 3, "faps": {"3": 1e9}}]}, "integer")):
        bad.write_text(json.dumps(obj))
        with pytest.raises(KeyFrameFileError, match=msg):
            read_keyframes(bad)
    bad.write_text("{")
    with pytest.raises(KeyFrameFileError, match="bad.json:1"):
        read_keyframes(bad)


@pytest.fixture(scope="module")
def sing_keys(shared_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("sing") / "sing.keys.json"
    # Facial-Sing: the jaw opens widest at 17.76 s (looked up in the FAP 3 track of
    # `capture to-fap`)
    assert main(["capture", "keyframes", str(shared_data / "c3d" / "Facial-Sing.c3d"),
                 "--markers", "facial-sing", "--at", "aa=17.76", "--at", "E=21.0:22.0",
                 "--at", "joy=10.0", "-o", str(out)]) == 0
    return out


def test_facial_sing_key_frames(sing_keys):
    keys = {k.name: k for k in read_keyframes(sing_keys).keyframes}
    assert set(keys) == {"aa", "E", "joy"} and keys["joy"].frame == 1000
    aa = keys["aa"]
    assert aa.frame == 1776 and aa.faps.get(3, 0) > 100      # the jaw opens
    # every value within the face ranges of capture_to_faps (docs/capture.md)
    for k in keys.values():
        for fap, v in k.faps.items():
            lo, hi = FACE_RANGES.get(fap, (-300, 300))
            assert lo <= v <= hi, (k.name, fap, v)


def test_keyframes_replace_built_in_tables(sing_keys, tmp_path):
    keys = read_keyframes(sing_keys)
    vis, expr = key_tables(keys)
    aa = keys.keyframes[0].vector()
    assert np.array_equal(vis[10], aa) and np.array_equal(vis[3], VISEME_KEYFRAMES[3])
    anim = FaceAnimator(default_head(), keys)
    frame = FapFrame(np.zeros(NUM_FAPS, dtype=np.int32),
                     np.eye(NUM_FAPS, dtype=bool)[0], VisemeParams(10, 0, 63))
    assert np.allclose(anim.low_level(frame), aa)
    # the lip sync's jaw/lip FAPs follow the captured viseme
    seq = visemes_to_sequence([VisemeSegment(10, 0.0, 1.0)], np.full(16000, 0.1), fps=30,
                              keyframes=keys)
    cols = [f - 1 for f in LIP_FAPS]
    mid = seq.values[15, cols].astype(float)
    jaw = LIP_FAPS.index(3)
    assert JAW_QUIET * aa[2] - 1 <= mid[jaw] <= JAW_LOUD * aa[2] + 1   # scaled by loudness
    assert np.abs(np.delete(mid - aa[cols], jaw)).max() <= 1
    # mpeg4fa render --keyframes: the captured aa is drawn, not the built-in one
    pics = []
    for extra in ([], ["--keyframes", str(sing_keys)]):
        png = tmp_path / f"aa{len(extra)}.png"
        assert main(["render", "--still", "viseme=aa", "-o", str(png), "--size", "96",
                     "-q", *extra]) == 0
        pics.append(np.asarray(Image.open(png), dtype=np.int16))
    assert np.abs(pics[0] - pics[1]).mean() > 0.2
