"""Head model record: the committed generic mask, files and the compact blob."""

from __future__ import annotations

import contextlib
import dataclasses
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpeg4fa._tools.generic_head import build_generic_head
from mpeg4fa.animation.individualise import default_head
from mpeg4fa.errors import HeadModelError
from mpeg4fa.fdp.generic_head import generic_head
from mpeg4fa.fdp.head_model import REGIONS, HeadModel, load_head, save_head


def _signed_areas(v: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = v[tri[:, 0], :2], v[tri[:, 1], :2], v[tri[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _boundary_loops(tri: np.ndarray) -> list[list[int]]:
    edges: dict[tuple[int, int], int] = {}
    for t in tri:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            key = (min(a, b), max(a, b))
            edges[key] = edges.get(key, 0) + 1
    assert max(edges.values()) <= 2, "non-manifold edge"
    boundary = [e for e, n in edges.items() if n == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in boundary:
        nxt.setdefault(a, []).append(b)
        nxt.setdefault(b, []).append(a)
    assert all(len(n) == 2 for n in nxt.values()), "boundary is not a set of simple loops"
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, prev, cur = [start], None, start
        seen.add(start)
        while True:
            a, b = nxt[cur]
            step = a if a != prev else b
            if step == start:
                break
            loop.append(step)
            seen.add(step)
            prev, cur = cur, step
        loops.append(loop)
    return loops


def test_committed_generic_head_is_what_the_generator_builds():
    built, stored = build_generic_head(), generic_head()
    np.testing.assert_array_equal(built.vertices, stored.vertices)
    np.testing.assert_array_equal(built.triangles, stored.triangles)
    np.testing.assert_array_equal(built.regions, stored.regions)
    np.testing.assert_array_equal(built.static, stored.static)
    assert built.feature_points == stored.feature_points


def test_generic_head_shape_and_labels():
    h = generic_head()
    assert 800 <= len(h.triangles) <= 1000
    assert set(np.unique(h.regions)) == set(range(len(REGIONS)))
    for label in ("2.1", "2.2", "2.3", "2.4", "2.5", "3.1", "3.3", "3.5", "3.6", "4.1", "4.6",
                  "5.1", "8.1", "8.2", "8.3", "8.4", "9.3", "9.15"):
        assert label in h.feature_points
    # the lips touch in the neutral face but are separate vertices (the mouth slit)
    i2, i3 = h.feature_points["2.2"], h.feature_points["2.3"]
    assert i2 != i3
    np.testing.assert_array_equal(h.vertices[i2], h.vertices[i3])
    # the neck joint lies behind the face, below the mouth
    assert h.neck_joint[2] < h.vertices[h.feature_points["9.3"], 2]
    assert h.neck_joint[1] < h.vertices[h.feature_points["2.2"], 1]


def test_generic_mesh_is_a_clean_disc_with_a_mouth_slit():
    h = generic_head()
    areas = _signed_areas(h.vertices, h.triangles)
    assert areas.min() > 0.2, "every triangle counter-clockwise and not degenerate"
    loops = sorted(_boundary_loops(h.triangles), key=len)
    assert len(loops) == 2  # the rim and the slit between the lips; eyes are not holes
    slit = set(loops[0])
    fp = h.feature_points
    assert {fp["2.2"], fp["2.3"], fp["2.4"], fp["2.5"]} <= slit
    # the slit is bounded by the inner lip contours only (no notch at the lip corners)
    lips = np.isin(h.regions, (REGIONS.index("upper_lip"), REGIONS.index("lower_lip")))
    corners = {fp["2.4"], fp["2.5"]}
    assert all(lips[v] or v in corners for v in slit)
    rim = np.array(loops[1])
    assert np.all(h.vertices[rim, 2] == 0.0)
    assert h.static[rim[h.vertices[rim, 1] > 0]].all()  # the hindbrain rim never moves
    assert h.static[h.regions == REGIONS.index("hindbrain")].any()
    assert h.static[h.regions == REGIONS.index("neck")].any()
    used = np.zeros(len(h.vertices), bool)
    used[h.triangles] = True
    assert used.all()


def test_blob_round_trip_is_exact_and_small():
    h = default_head()
    blob = h.to_bytes()
    assert len(blob) < 8000
    back = HeadModel.from_bytes(blob, h.texture, h.alpha)
    np.testing.assert_array_equal(back.vertices, h.vertices)
    np.testing.assert_array_equal(back.uv, h.uv)
    np.testing.assert_array_equal(back.triangles, h.triangles)
    np.testing.assert_array_equal(back.regions, h.regions)
    np.testing.assert_array_equal(back.static, h.static)
    np.testing.assert_array_equal(back.neck_joint, h.neck_joint)
    assert back.feature_points == h.feature_points
    assert (back.pixel_mm, back.plane_z, back.name) == (h.pixel_mm, h.plane_z, h.name)
    assert back.to_bytes() == blob
    # the glasses of the point file travel in a version-3 blob, exactly
    assert blob[4] == 3 and list(back.rigid) == ["glasses"]
    np.testing.assert_array_equal(back.rigid["glasses"], h.rigid["glasses"])
    # without its texture the blob still carries the geometry (uv from the projection)
    bare = HeadModel.from_bytes(blob)
    np.testing.assert_array_equal(bare.uv, h.uv)
    assert bare.texture is None


def test_blob_of_a_rescaled_texture_stores_uv_residuals():
    """The head as the containers carry it (texture scaled to 256 px: pixel_mm and origin
    rounded to float32, the uv no longer exactly the projection): uv mode 2, version 2,
    exact uv back, ~1.5 KB smaller than explicit uv; a version-1 blob may not use mode 2."""
    import zlib

    from mpeg4fa.container.payloads import scaled_head

    h = scaled_head(dataclasses.replace(default_head(), rigid={}))  # no glasses: version 2
    blob = h.to_bytes()
    assert blob[4] == 2
    payload = zlib.decompress(blob[10:])
    assert payload[7] == 2  # uv_mode, after vertex count (2), triangle count (4), labels (1)
    back = HeadModel.from_bytes(blob, h.texture, h.alpha)
    quantised = np.rint(np.clip(h.uv.astype(np.float64), 0, 1) * 65535) / 65535
    np.testing.assert_array_equal(back.uv, quantised.astype(np.float32))
    assert back.to_bytes() == blob
    assert len(blob) < 5000
    old = b"M4HM\x01\x00" + blob[6:]  # version 1 has neither uv mode 2 nor flags
    with pytest.raises(HeadModelError, match="out of range"):
        HeadModel.from_bytes(old)


def test_blob_names_the_generic_topology_instead_of_storing_it():
    """An individualised head keeps the generic head's triangles, regions, static flags and
    feature points: its blob (version 2, flag 1) carries the CRC-32 of that section, not the
    section; a head of another topology stores it (version 1, no flag). A blob naming a
    topology of another CRC, or with the flag in version 1, is refused."""
    import dataclasses
    import struct
    import zlib

    from mpeg4fa.fdp.head_model import generic_topology

    h = dataclasses.replace(default_head(), rigid={})  # no glasses: version 2, not 3
    blob = h.to_bytes()
    assert blob[4:6] == b"\x02\x01"
    other = dataclasses.replace(h, triangles=h.triangles[::-1])
    own = other.to_bytes()
    assert own[4:6] == b"\x01\x00" and len(own) - len(blob) > 2000
    np.testing.assert_array_equal(HeadModel.from_bytes(own).triangles, other.triangles)
    back = HeadModel.from_bytes(blob)
    np.testing.assert_array_equal(back.triangles, h.triangles)
    assert back.feature_points == h.feature_points
    payload = zlib.decompress(blob[10:])
    assert payload.endswith(struct.pack("<I", zlib.crc32(generic_topology())))
    wrong = payload[:-4] + struct.pack("<I", zlib.crc32(generic_topology()) ^ 1)
    with pytest.raises(HeadModelError, match="not this package's"):
        HeadModel.from_bytes(blob[:10] + zlib.compress(wrong))
    with pytest.raises(HeadModelError, match="reserved flags"):
        HeadModel.from_bytes(b"M4HM\x01" + blob[5:])


def test_a_preview_texture_is_fitted_to_the_blob_size_when_asked():
    h = default_head()
    small = np.zeros((60, 51, 3), np.uint8)
    with pytest.raises(HeadModelError, match="texture is 51×60"):
        HeadModel.from_bytes(h.to_bytes(), small)
    fitted = HeadModel.from_bytes(h.to_bytes(), small, np.zeros((60, 51), np.uint8),
                                  fit=("texture", "alpha"))
    assert fitted.texture.shape == h.texture.shape and fitted.alpha.shape == h.alpha.shape


def test_rigid_accessories_bad_sections_are_head_model_errors():
    """A head without accessories stays a version-2 blob (flag 1: the generic topology), one
    with them is version 3 with the same flag; a version-3 blob whose accessory section is
    damaged is a HeadModelError at the section (never a crash)."""
    h = default_head()
    plain = dataclasses.replace(h, rigid={})
    assert plain.to_bytes()[4:6] == b"\x02\x01"
    v2 = h.to_bytes()
    assert v2[4:6] == b"\x03\x01"
    payload = bytearray(zlib.decompress(v2[10:]))
    tail = payload.rindex(b"glasses") - 4  # count, name length, point count (u16)

    def blob(p: bytes) -> bytes:
        return v2[:6] + len(p).to_bytes(4, "little") + zlib.compress(bytes(p))

    for pos, value, what in ((tail, 0, "rigid accessories"), (tail + 2, 2, "points"),
                             (tail + 2, 0xFF, "only 336 left")):
        bad = bytearray(payload)
        bad[pos] = value
        with pytest.raises(HeadModelError, match=what):
            HeadModel.from_bytes(blob(bytes(bad)))
    nan = bytearray(payload)
    nan[-4:] = np.array([np.nan], "<f4").tobytes()
    with pytest.raises(HeadModelError, match="non-finite"):
        HeadModel.from_bytes(blob(bytes(nan)))
    with pytest.raises(HeadModelError, match="rigid"):
        dataclasses.replace(h, rigid={"glasses": [[0.0, 0.0], [1.0, 1.0]]})


def test_blob_of_a_generic_head_keeps_explicit_uv():
    h = generic_head()
    back = HeadModel.from_bytes(h.to_bytes())
    np.testing.assert_allclose(back.uv, h.uv, atol=1.0 / 65535)
    np.testing.assert_allclose(back.vertices, h.vertices, atol=1.0 / 128)


@pytest.mark.parametrize("bad, what", [
    (b"XXXX" + bytes(20), "magic"),
    (b"M4HM\x04\x00" + bytes(10), "version"),
    (b"M4HM\x01\x00\xff\xff\xff\x7f" + bytes(10), "exceeds"),
])
def test_blob_header_errors(bad, what):
    with pytest.raises(HeadModelError, match=what):
        HeadModel.from_bytes(bad)


def test_blob_truncated_and_texture_mismatch():
    h = default_head()
    blob = h.to_bytes()
    with pytest.raises(HeadModelError, match="truncated|inflates"):
        HeadModel.from_bytes(blob[:-10])
    with pytest.raises(HeadModelError, match="texture is"):
        HeadModel.from_bytes(blob, np.zeros((10, 10, 3), np.uint8))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_corrupted_blobs_raise_only_head_model_errors(data):
    blob = bytearray(default_head().to_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(blob) - 1))
        blob[i] = data.draw(st.integers(0, 255))
    # anything but a HeadModelError (or success) fails the test
    with contextlib.suppress(HeadModelError):
        HeadModel.from_bytes(bytes(blob))


@pytest.mark.parametrize("ext", [".ply", ".obj", ".glb"])
def test_save_and_load_round_trip(tmp_path, ext):
    h = default_head()
    path = tmp_path / f"head{ext}"
    save_head(h, path)
    back = load_head(path)
    np.testing.assert_array_equal(back.vertices, h.vertices)
    np.testing.assert_array_equal(back.triangles, h.triangles)
    np.testing.assert_allclose(back.uv, h.uv, atol=1e-6)
    np.testing.assert_array_equal(back.texture, h.texture)
    np.testing.assert_array_equal(back.alpha, h.alpha)
    assert back.feature_points == h.feature_points
    assert back.to_bytes() == h.to_bytes()
    assert list(back.rigid) == ["glasses"]


def test_load_errors_name_the_file(tmp_path):
    path = tmp_path / "head.ply"
    save_head(generic_head(), path)
    (tmp_path / "head.json").write_text("{not json")
    with pytest.raises(HeadModelError, match="head.json"):
        load_head(path)


def test_texture_and_alpha_bytes():
    h = default_head()
    tex = HeadModel.texture_from_jpeg(h.texture_jpeg(85))
    assert tex.shape == h.texture.shape
    assert np.abs(tex.astype(int) - h.texture).mean() < 6
    np.testing.assert_array_equal(HeadModel.alpha_from_bytes(h.alpha_bytes()), h.alpha)
    with pytest.raises(HeadModelError):
        HeadModel.texture_from_jpeg(b"not a jpeg")
