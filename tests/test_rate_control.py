"""The rate-controlled FBA encoder: the error budget against the input, intra spacing,
strict decodability, the CLI, and rate below the plain encoder on held-out material."""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.cli import main
from mpeg4fa.container.files import read_talk
from mpeg4fa.container.payloads import fap_sequence
from mpeg4fa.fap.fapfile import read_fap, write_fap
from mpeg4fa.fap.fba.decoder import decode_fba
from mpeg4fa.fap.fba.encoder import FbaEncoder, FbaEncoderOptions
from mpeg4fa.fap.fba.rate_control import RateControlOptions, encode_rate_controlled
from mpeg4fa.fap.fba.syntax import FBA_OBJECT_PLANE_START_CODE, FBA_OBJECT_START_CODE
from mpeg4fa.fap.synthetic import talking_head
from mpeg4fa.fap.tables import QP

FILES = ["xface/joy.fap", "xface/anger.fap", "vreng/eyes.fap", "vreng/surp.fap",
         "crystal/basic_emotion.fap"]


def held(decoded, n_frames: int) -> np.ndarray:
    """Row of ``decoded`` shown at each input frame 0..n-1 (a skipped frame shows the
    last decoded frame before it); computed here from the decoder's frame numbers."""
    rows = np.zeros(n_frames, dtype=np.int64)
    k = 0
    for t in range(n_frames):
        while k + 1 < len(decoded) and decoded.frame_numbers[k + 1] <= t:
            k += 1
        rows[t] = k
    return rows


def face_shows(dec):
    """Per decoded frame, what the face shows: each FAP (FAP 1/2 fields alike) keeps its
    last transmitted value while not transmitted, 0 before (render.decoder.held_frames)."""
    values = np.zeros_like(dec.values, dtype=float)
    vis = np.zeros_like(dec.viseme)
    exp = np.zeros_like(dec.expression)
    cur, cv, ce = np.zeros(68), np.zeros(4, dtype=int), np.zeros(6, dtype=int)
    for i in range(len(dec)):
        cur = np.where(dec.mask[i], dec.values[i], cur)
        if dec.mask[i, 0]:
            cv = dec.viseme[i]
        if dec.mask[i, 1]:
            ce = dec.expression[i]
        values[i], vis[i], exp[i] = cur, cv, ce
    return values, vis, exp


def check_budget(data: bytes, seq, budget: float, intra_seconds: float = 2.0) -> None:
    """Decode ``data`` strictly and check every input frame against ``seq``."""
    res = decode_fba(data)  # strict: raises on anything the reference decoder rejects
    dec = res.sequence
    fn = seq.frame_numbers - seq.frame_numbers[0]
    assert dec.frame_numbers[0] == 0 and set(dec.frame_numbers) <= set(fn.tolist())
    rows = held(dec, int(fn[-1]) + 1)[fn]
    values, vis, exp = face_shows(dec)
    low = seq.mask[:, 2:]
    err = np.abs(values[rows, 2:] - seq.values[:, 2:]) / QP[2:]
    assert err[low].max(initial=0) <= budget + 1e-9
    vm, em = seq.mask[:, 0], seq.mask[:, 1]
    for cols, exact, a, b, m in (((2,), (0, 1, 3), vis[rows], seq.viseme, vm),
                                 ((1, 3), (0, 2, 4, 5), exp[rows], seq.expression, em)):
        assert np.array_equal(a[m][:, list(exact)], b[m][:, list(exact)])
        assert np.abs(a[m][:, list(cols)] - b[m][:, list(cols)]).max(initial=0) <= budget
    # FAP 1/2 fields stay within their bounds (blend, intensities 0..63)
    assert dec.viseme[:, 2].min(initial=0) >= 0 and dec.viseme[:, 2].max(initial=0) <= 63
    assert dec.expression[:, [1, 3]].min(initial=0) >= 0
    assert dec.expression[:, [1, 3]].max(initial=0) <= 63
    intra = dec.frame_numbers[res.is_intra]
    window = intra_seconds * seq.frame_rate
    assert intra[0] == 0
    assert np.all(np.diff(intra) <= window + 1e-9)
    assert fn[-1] - intra[-1] <= window + 1e-9
    check_random_access(data, res, window)


def check_random_access(data: bytes, res, window: float) -> None:
    """A plane start code before an intra frame at least every ``window`` frame numbers
    (frame 0 has the object start code), and decoding from each such intra frame (object start code,
    stuffing byte, the bytes from that start code on) gives the tail of the full decode."""
    dec = res.sequence
    points = np.flatnonzero(res.start_code & res.is_intra)
    starts = np.append(0, dec.frame_numbers[points])
    assert np.all(np.diff(starts) <= window + 1e-9)
    assert dec.frame_numbers[-1] - starts[-1] <= window + 1e-9
    code = FBA_OBJECT_PLANE_START_CODE.to_bytes(4, "big")
    offsets = [data.find(code, int(res.bit_offset[i]) // 8) for i in points]  # after stuffing
    for at, first in zip(offsets, points, strict=True):
        tail = decode_fba(FBA_OBJECT_START_CODE.to_bytes(4, "big") + b"\x7f" + data[at:])
        part = tail.sequence
        assert len(part) == len(dec) - first
        assert np.array_equal(part.values, dec.values[first:])
        assert np.array_equal(part.viseme, dec.viseme[first:])
        assert np.array_equal(part.expression, dec.expression[first:])


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("budget", [0.5, 1.0, 3.0])
def test_budget_honoured_on_third_party_files(shared_data, name, budget):
    seq = read_fap(shared_data / "fap" / name)
    res = encode_rate_controlled(seq, RateControlOptions(max_error=budget))
    check_budget(res.data, seq, budget)
    assert res.max_error_steps <= budget


@pytest.mark.parametrize("seed", [3, 4])
def test_budget_and_intra_spacing_on_talk(seed):
    seq = talking_head(400, 30.0, seed=seed)
    for budget, seconds in ((1.0, 2.0), (2.0, 1.0), (1.0, 0.5)):
        res = encode_rate_controlled(seq, RateControlOptions(max_error=budget,
                                                             intra_seconds=seconds))
        check_budget(res.data, seq, budget, seconds)
        # frames where nothing moves beyond the budget are skipped
        assert len(res.coded) < len(seq)


def test_fixed_placement_and_no_skip_keep_the_budget():
    seq = talking_head(200, 30.0, seed=5)
    for opt in (RateControlOptions(placement="fixed"), RateControlOptions(skip_frames=False),
                RateControlOptions(quants=(1,))):
        res = encode_rate_controlled(seq, opt)
        check_budget(res.data, seq, 1.0)
    assert len(encode_rate_controlled(seq, RateControlOptions(skip_frames=False)).coded) == 200


def test_rate_below_plain_encoder_on_held_out_files(shared_data):
    """Tuned on the synthetic talk (seed 0); these files were not looked at. The plain
    encoder at fap_quant 2 (error ≤ 1 step) with the same intra spacing: never smaller
    than ours, and larger in total."""
    ours = plain = 0
    for sub in ("xface", "vreng"):
        for path in sorted((shared_data / "fap" / sub).glob("*.fap")):
            seq = read_fap(path)
            a = len(encode_rate_controlled(seq).data)
            b = len(FbaEncoder(FbaEncoderOptions(quant=2, intra_period=int(2 * seq.frame_rate))
                               ).encode(seq).data)
            assert a <= b, path.name
            ours, plain = ours + a, plain + b
    assert ours < 0.98 * plain


def test_rate_below_plain_encoder_on_held_out_talk():
    seq = talking_head(600, 30.0, seed=7)
    ours = encode_rate_controlled(seq).data
    plain = FbaEncoder(FbaEncoderOptions(quant=2, intra_period=60)).encode(seq).data
    assert len(ours) < 0.97 * len(plain)


def test_cli_encode_max_error(tmp_path, shared_data, capsys):
    src = shared_data / "fap" / "vreng" / "joy.fap"
    out = tmp_path / "joy.fba"
    assert main(["encode", str(src), "-o", str(out), "--max-error", "1.5",
                 "--intra-seconds", "1"]) == 0
    assert "kbit/s" in capsys.readouterr().out
    check_budget(out.read_bytes(), read_fap(src), 1.5, 1.0)
    # decodes through the CLI as well
    assert main(["decode", str(out), "-o", str(tmp_path / "back.fap")]) == 0
    assert read_fap(tmp_path / "back.fap").mask.any()


def test_cli_encode_max_error_bad_values(tmp_path, shared_data, capsys):
    src = str(shared_data / "fap" / "vreng" / "joy.fap")
    for extra in (["--max-error", "-1"], ["--max-error", "1", "--intra-seconds", "0"],
                  ["--max-error", "1", "--mode", "dct"]):
        assert main(["encode", src, "-o", str(tmp_path / "x.fba"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mpeg4fa encode: error:")


def test_cli_mux_max_error(tmp_path):
    seq = talking_head(150, 30.0, seed=8)
    write_fap(seq, tmp_path / "talk.fap")
    out = tmp_path / "talk.vrt"
    assert main(["mux", "--faps", str(tmp_path / "talk.fap"), "-o", str(out),
                 "--max-error", "1"]) == 0
    talk = read_talk(out)
    units = talk.faps.units
    assert len(units) < len(seq) and units[-1].index == len(seq) - 1
    decoded = fap_sequence(talk.faps)
    assert decoded.frame_numbers.tolist() == [u.index for u in units]
    stream = talk.faps.config + b"".join(u.data for u in units) + b"\x00\x00\x01\xb1"
    check_budget(stream, seq, 1.0)


@pytest.mark.parametrize(("seed", "budget"), [(20, 1.0), (27, 1.0), (18, 2.0), (20, 2.0)])
def test_budget_kept_where_look_ahead_hazards_are_dodged(seed, budget):
    """Talks whose streams meet the decoder's look-ahead hazard (a segment ending in many
    zeros; found by instrumenting the encoder): at budget 1 a level change within the
    budget dodges it, at budget 2 no such change exists for the first intra layout and the
    encoder falls back to other intra boundaries. The budget holds either way."""
    seq = talking_head(300, 30.0, seed=seed)
    res = encode_rate_controlled(seq, RateControlOptions(max_error=budget))
    check_budget(res.data, seq, budget)


def _intra_headers(data: bytes):
    """The plane header of every intra frame of ``data``, parsed at the decoder's offsets."""
    from mpeg4fa.fap.bitio import BitReader
    from mpeg4fa.fap.fba.syntax import read_plane_header

    res = decode_fba(data)
    headers = []
    for i in np.flatnonzero(res.is_intra):
        r = BitReader(data)
        r.pos = int(res.bit_offset[i])
        headers.append(read_plane_header(r))
    return res, headers


@pytest.mark.parametrize("rate", [30.0, 25.0])
def test_frame_rate_sent_once_at_the_default_rate(rate):
    """repeat_frame_rate=False: at the decoder's default of 30 fps no intra frame carries
    the rate (a decoder that never read one assumes 30, §2), yet the decoder reports 30;
    at 25 fps every one carries it."""
    seq = talking_head(90, rate, seed=1)
    every = FbaEncoder(FbaEncoderOptions(intra_period=30)).encode(seq).data
    once = FbaEncoder(FbaEncoderOptions(intra_period=30, repeat_frame_rate=False)
                      ).encode(seq).data
    res, headers = _intra_headers(once)
    sent = [h.frame_rate is not None for h in headers]
    assert len(sent) == 3 and sent == [rate != 30] * 3
    assert set(res.frame_rates.tolist()) == {rate}
    assert np.array_equal(res.sequence.values, decode_fba(every).sequence.values)
    assert (len(once) < len(every)) == (rate == 30)


def test_min_max_tables_sent_only_where_they_pay():
    """Some intra frames hold the decoder's ranges (min/max flags 0), the stream stays
    within the budget, and it is smaller than with all four tables in every intra frame."""
    seq = talking_head(600, 30.0, seed=3)
    res = encode_rate_controlled(seq)
    check_budget(res.data, seq, 1.0)
    sent = decode_fba(res.data).minmax_sent
    flat = [f for flags in sent for f in flags]
    assert len(sent) >= 10 and any(flat) and not all(flat)
    assert any(not any(flags) for flags in sent[1:])  # an intra frame with no table at all
    tables = encode_rate_controlled(seq, RateControlOptions(tables=False))
    check_budget(tables.data, seq, 1.0)
    assert all(all(flags) for flags in decode_fba(tables.data).minmax_sent)
    assert len(res.data) < 0.98 * len(tables.data)  # 2.9 % (access points send all four)


def test_trellis_keeps_the_budget_and_pays():
    """The closed-loop choice among in-budget lattice points (blend, eyelids at ties) keeps
    the budget and does not cost bits on held-out talks."""
    total = {True: 0, False: 0}
    for seed in (3, 7):
        seq = talking_head(300, 30.0, seed=seed)
        for trellis in (True, False):
            res = encode_rate_controlled(seq, RateControlOptions(trellis=trellis))
            check_budget(res.data, seq, 1.0)
            total[trellis] += len(res.data)
    assert total[True] <= total[False]


def test_start_codes_only_where_random_access_needs_them():
    """The intra frames placed to reset the models carry no plane start code; the access
    points alone keep one every 2 s, and the stream is smaller than with a start code
    before every intra frame (held-out talk)."""
    seq = talking_head(600, 30.0, seed=3)
    res = encode_rate_controlled(seq)
    check_budget(res.data, seq, 1.0)
    dec = decode_fba(res.data)
    assert dec.is_intra.sum() > dec.start_code.sum() + 1
    every = encode_rate_controlled(seq, RateControlOptions(access_points=False))
    check_budget(every.data, seq, 1.0)
    assert decode_fba(every.data).start_code.sum() == len(every.intra_frames)
    assert len(res.data) < len(every.data)


def _shortest(cost, fn, window, access_bits, aware):
    """The placement path (``_relax`` row by row, ``_backtrack``) over a cost matrix."""
    from mpeg4fa.fap.fba.rate_control import _backtrack, _relax

    n, w = cost.shape
    best = np.full((n + 1, w if aware else 1), np.inf)
    best[0, 0] = 0.0
    back = np.full(best.shape, -1, dtype=np.int64)
    for a in range(n):
        _relax(a, cost[a], best, back, fn, window, access_bits, aware)
    return _backtrack(back)


def test_placement_decides_the_access_points_with_the_intra_frames():
    """The shortest path of the placement by hand: five frames, window 2; a period of one
    frame costs 12 bits, of two 10, but [0, 1), [1, 3) and [3, 5) only 5 each. Unaware of
    access points the path is 0, 1, 3 (15 bits), and every intra frame counts as one.
    Aware, with 5 bits per access point, it stays (1 and 3 must both be access points:
    25 bits); with 100 bits it takes 0, 2, 3 with one access point, at 2 (10 + 12 + 5 + 100
    = 127 bits, against 215 and, for 0, 2, 4, 132)."""
    fn = np.arange(5)
    cost = np.full((5, 3), np.inf)
    cost[:, 1], cost[:4, 2] = 12.0, 10.0
    cost[0, 1] = cost[1, 2] = cost[3, 2] = 5.0
    starts, points = _shortest(cost, fn, 2, 5.0, False)
    assert list(starts) == [0, 1, 3] and all(points)
    starts, points = _shortest(cost, fn, 2, 5.0, True)
    assert list(starts) == [0, 1, 3] and all(points)
    starts, points = _shortest(cost, fn, 2, 100.0, True)
    assert list(starts) == [0, 2, 3] and list(points) == [True, True, False]
