"""The FAP codec's conformance checkers: kinds ``fba-golden``, ``raw-golden``, ``fba-epf``
and ``fba-resync`` (described in :mod:`mpeg4fa.conformance.runner` and docs/conformance.md)."""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.conformance.runner import Check, register_checker, resolve, sha256

__all__ = ["check_fba_resync", "stream_checks"]


def _same(decoded, expected, frame_numbers: bool = True) -> Check:
    """Decoded and expected FapSequences agree in frame count, values, masks (and frame
    numbers)."""
    if len(decoded) != len(expected):
        return Check("decode", False, f"{len(decoded)} frames, expected {len(expected)}")
    if decoded.equals(expected, frame_numbers=frame_numbers):
        return Check("decode", True, f"{len(decoded)} frames")
    return Check("decode", False, "values, masks or frame numbers differ")


def stream_checks(entry: dict, root: Path, encode, decode) -> list[Check]:
    from mpeg4fa.fap.fapfile import read_fap

    stream = resolve(root, entry["stream"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    checks.append(_same(decode(stream), read_fap(resolve(root, entry["expected"]))))
    source = resolve(root, entry["source"])
    if source.exists():
        data = encode(read_fap(source), entry.get("options", {}))
        checks.append(Check("encode", sha256(data) == entry["sha256"],
                            f"{len(data)} bytes" + ("" if data == stream else
                                                    f", stream has {len(stream)}")))
    else:
        checks.append(Check("encode", None, f"source {entry['source']} not available"))
    return checks


def _check_fba_golden(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.encoder import FbaEncoderOptions, encode_fba

    return stream_checks(entry, root,
                          lambda seq, opt: encode_fba(seq, FbaEncoderOptions(**opt)),
                          lambda data: decode_fba(data).sequence)


def _check_raw_golden(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.raw import decode_raw, encode_raw

    return stream_checks(entry, root, lambda seq, opt: encode_raw(seq, **opt), decode_raw)


def _check_fba_epf(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.fap.fapfile import read_fap
    from mpeg4fa.fap.fba.decoder import decode_fba
    from mpeg4fa.fap.fba.epf import encode_with_epf, read_epf

    stream = resolve(root, entry["fba"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    expected = read_fap(resolve(root, entry["decoded"]))
    checks.append(_same(decode_fba(stream).sequence, expected, frame_numbers=False))
    data = encode_with_epf(read_epf(resolve(root, entry["epf"])),
                           read_fap(resolve(root, entry["input"])))
    checks.append(Check("encode", sha256(data) == entry["sha256"], f"{len(data)} bytes"))
    return checks


def check_fba_resync(entry: dict, root: Path) -> list[Check]:
    from mpeg4fa.errors import FbaStreamError
    from mpeg4fa.fap.fapfile import read_fap
    from mpeg4fa.fap.fba.decoder import decode_fba

    stream = resolve(root, entry["stream"]).read_bytes()
    checks = [Check("sha256", sha256(stream) == entry["sha256"], "stored stream bytes")]
    try:
        decode_fba(stream)
        checks.append(Check("strict", False, "damaged stream decoded without an error"))
    except FbaStreamError as exc:
        checks.append(Check("strict", True, str(exc)))
    result = decode_fba(stream, errors="resync")
    checks.append(_same(result.sequence, read_fap(resolve(root, entry["expected"]))))
    checks.append(Check("lost", len(result.lost) == entry["lost"],
                        f"{len(result.lost)} lost regions, expected {entry['lost']}"))
    return checks


register_checker("fba-golden", _check_fba_golden)
register_checker("raw-golden", _check_raw_golden)
register_checker("fba-epf", _check_fba_epf)
register_checker("fba-resync", check_fba_resync)
