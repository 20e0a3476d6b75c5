"""Golden streams of the *mpeg4fa DCT profile*: the ``dct-golden`` and ``dct-resync``
conformance kinds (the suite in ``mpeg4fa/conformance/suite/dct/`` is written by
:mod:`mpeg4fa._tools.dct_golden`).

A ``dct-golden`` manifest entry has ``source`` (.fap), ``options``
(:class:`~mpeg4fa.fap.dct.coder.DctEncoderOptions` fields), ``stream`` (.fba),
``expected`` (.fap) and ``sha256``: encoding the source reproduces the stream byte for
byte and decoding the stream gives exactly the expected values, masks and frames (the same
checks as the codec's ``fba-golden`` kind). ``dct-resync`` entries are damaged DCT
streams checked as the codec's ``fba-resync`` kind.

"""

from __future__ import annotations

from pathlib import Path

from mpeg4fa.conformance.fba import check_fba_resync, stream_checks
from mpeg4fa.conformance.runner import Check, register_checker
from mpeg4fa.fap.dct.coder import DctEncoderOptions, encode_dct_fba
from mpeg4fa.fap.fba.decoder import decode_fba

__all__ = ["CHECKER_MODULE", "KIND", "RESYNC_KIND"]

KIND = "dct-golden"
RESYNC_KIND = "dct-resync"
#: Manifest field that makes the runner import this module for the kinds above.
CHECKER_MODULE = "mpeg4fa.conformance.dct"


def _check_dct_golden(entry: dict, root: Path) -> list[Check]:
    return stream_checks(entry, root,
                          lambda seq, opt: encode_dct_fba(seq, DctEncoderOptions(**opt)),
                          lambda data: decode_fba(data).sequence)


register_checker(KIND, _check_dct_golden)
# damaged DCT streams: the codec's fba-resync check, under a kind of our own so that the
# codec's generator (mpeg4fa._tools.fba_golden) keeps these entries when it rewrites its own
register_checker(RESYNC_KIND, check_fba_resync)
