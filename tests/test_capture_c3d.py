"""C3D reading/writing against the c3d.org sample files (every processor and storage)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa.capture.c3d_io import (
    PROBER,
    C3DData,
    _NativeReader,
    _read_with_py_c3d,
    read_c3d,
    read_c3d_bytes,
    write_c3d,
)
from mpeg4fa.errors import C3DError
from mpeg4fa.probe import sniff

SAMPLE01 = ["pi", "pr", "si", "sr", "vi", "vr"]
SAMPLE02 = ["pc_int", "pc_real", "dec_int", "dec_real", "sgi_int", "sgi_real"]


@pytest.fixture(scope="module")
def c3d_dir(shared_data):
    return shared_data / "c3d"


def test_sample01_variants_identical(c3d_dir):
    datas = [read_c3d(c3d_dir / f"sample01_Eb015{v}.c3d") for v in SAMPLE01]
    base = datas[0]
    assert base.points.shape == (450, 26, 3) and base.rate == 50.0 and base.units == "mm"
    assert int(base.valid.sum()) == 11474
    assert [d.processor for d in datas] == ["intel", "intel", "mips", "mips", "dec", "dec"]
    assert [d.storage for d in datas] == ["int", "float"] * 3
    for d in datas[1:]:
        assert d.labels == base.labels
        assert np.array_equal(d.valid, base.valid)
        assert np.nanmax(np.abs(d.points - base.points)) <= abs(base.scale)
    # analog channels agree too (16 channels, 4 samples per frame)
    assert base.analog.shape == (450, 16, 4)
    for d in datas[1:]:
        assert np.allclose(d.analog, base.analog, atol=1e-3)


def test_sample02_variants_identical(c3d_dir):
    datas = [read_c3d(c3d_dir / f"sample02_{v}.c3d") for v in SAMPLE02]
    base = datas[0]
    assert base.points.shape == (89, 36, 3) and int(base.valid.sum()) == 2976
    for d in datas[1:]:
        assert np.array_equal(d.valid, base.valid)
        assert np.nanmax(np.abs(d.points - base.points)) <= abs(base.scale) + 1e-6


@pytest.mark.parametrize("name", [f"sample01_Eb015{v}.c3d" for v in SAMPLE01]
                         + [f"sample02_{v}.c3d" for v in SAMPLE02]
                         + ["sample16_basketball.c3d"])
def test_native_reader_matches_py_c3d(c3d_dir, name):
    raw = (c3d_dir / name).read_bytes()
    ref = _read_with_py_c3d(raw)
    ours = _NativeReader(raw, name).read()
    assert ours.labels == ref.labels and ours.rate == pytest.approx(ref.rate)
    assert np.array_equal(ours.valid, ref.valid)
    assert np.allclose(np.nan_to_num(ours.points), np.nan_to_num(ref.points), atol=1e-3)
    assert np.allclose(np.nan_to_num(ours.residuals, nan=-1),
                       np.nan_to_num(ref.residuals, nan=-1), atol=1e-4)
    assert np.array_equal(ours.cameras, ref.cameras)
    assert np.allclose(ours.analog, ref.analog, atol=1e-3)
    assert ours.analog_labels == ref.analog_labels


def test_facial_sing_needs_own_reader(c3d_dir):
    import c3d

    raw = (c3d_dir / "Facial-Sing.c3d").read_bytes()
    with pytest.raises(Exception):  # noqa: B017 - py-c3d's own failure (struct.error)
        c3d.Reader(io.BytesIO(raw))
    d = read_c3d(c3d_dir / "Facial-Sing.c3d")
    assert d.reader == "mpeg4fa"
    assert d.points.shape == (3000, 38, 3) and d.rate == 100.0 and d.units == "mm"
    assert d.labels[:6] == [f"root-{i}" for i in range(1, 7)]
    assert d.labels[-1] == "Unlabeled1"
    assert d.valid.mean() == pytest.approx(0.967, abs=0.001)
    frames_with_gap = (~d.valid[:, :37]).any(axis=1).sum()
    assert frames_with_gap == 434
    assert np.isnan(d.points[~d.valid]).all()


def test_basketball_all_invalid_is_nan(c3d_dir):
    d = read_c3d(c3d_dir / "sample16_basketball.c3d")
    assert d.points.shape == (34, 22, 3)
    assert np.isnan(d.points).all() and d.units == ""


def test_examples_simple_rejected(c3d_dir):
    with pytest.raises(C3DError, match="processor type 0") as info:
        read_c3d(c3d_dir / "examples_simple.c3d")
    assert info.value.offset == 515 and "examples_simple.c3d" in str(info.value)


def test_truncated_and_bad_key(c3d_dir, tmp_path):
    raw = (c3d_dir / "Facial-Sing.c3d").read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:len(raw) // 2])
    with pytest.raises(C3DError, match="frames of .* announced"):
        read_c3d(cut)
    raw01 = (c3d_dir / "sample01_Eb015pi.c3d").read_bytes()
    for size in (len(raw01) - 600, len(raw01) // 2, 5000):      # py-c3d would truncate
        with pytest.raises(C3DError, match="announced|outside the file"):
            read_c3d_bytes(raw01[:size], "cut01.c3d")
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(raw[:1] + b"\x51" + raw[2:])
    with pytest.raises(C3DError, match="key 0x50"):
        read_c3d(bad)
    tiny = tmp_path / "tiny.c3d"
    tiny.write_bytes(raw[:100])
    with pytest.raises(C3DError, match="shorter"):
        read_c3d(tiny)


def test_write_round_trip_keeps_gaps(c3d_dir, tmp_path):
    d = read_c3d(c3d_dir / "Facial-Sing.c3d")
    sub = C3DData(d.points[:200], d.labels, d.rate, d.units, d.residuals[:200],
                  d.cameras[:200], d.first_frame)
    out = tmp_path / "rt.c3d"
    write_c3d(sub, out)
    back = read_c3d(out)
    assert back.reader == "c3d" and back.labels == sub.labels and back.rate == sub.rate
    assert np.array_equal(back.valid, sub.valid) and (~sub.valid).any()
    assert np.allclose(back.points[sub.valid], sub.points[sub.valid], atol=1e-3)


def test_prober(c3d_dir):
    head = (c3d_dir / "Facial-Sing.c3d").read_bytes()[:4096]
    assert sniff(head, "x.bin") == "c3d"
    info = PROBER.probe(str(c3d_dir / "Facial-Sing.c3d"), False)
    assert info["format"] == "c3d" and info["frames"] == 3000 and info["rate"] == 100.0
    assert info["gaps"]["section5-1"] == 254 and info["gaps"]["root-1"] == 0
    assert sniff(b"2.1 name 25 10\n", "a.fap") == "fap"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_fuzz_corruption_gives_typed_errors(c3d_dir, data):
    raw = bytearray((c3d_dir / "sample02_pc_int.c3d").read_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        pos = data.draw(st.integers(0, 6000))
        raw[pos] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    try:
        d = read_c3d_bytes(bytes(raw[:cut]), "fuzz.c3d")
    except C3DError as exc:
        assert "fuzz.c3d" in str(exc)
    else:
        assert d.points.shape[1] == len(d.labels)


def test_more_than_65535_frames(tmp_path):
    n = 66000                           # beyond the header's 16-bit frame numbers
    pts = np.zeros((n, 1, 3))
    pts[:, 0, 0] = np.arange(n) * 0.01
    pts[5, 0] = np.nan
    path = tmp_path / "long.c3d"
    write_c3d(C3DData(pts, ["a"], 1000.0), path)
    data = _NativeReader(path.read_bytes(), str(path)).read()
    assert data.n_frames == n and data.valid.sum() == n - 1
    assert np.nanmax(np.abs(data.points - pts)) < 1e-3
