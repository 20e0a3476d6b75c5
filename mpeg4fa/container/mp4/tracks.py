"""Tracks of an MP4 file as samples: the sample tables of a ``trak`` read into
:class:`Mp4Track` (every sample's bytes, decoding time, duration, composition offset, sync
flag) and written back as a ``trak`` with its tables (chunk offsets filled in by the
writer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeVar

from mpeg4fa.container.mp4 import boxes as b
from mpeg4fa.errors import Mp4Error

_K = TypeVar("_K", bound=b.KnownBox)

__all__ = ["Mp4Track", "Sample", "build_trak", "chunk_plan", "movie_duration", "read_track",
           "sample_sizes_box"]


@dataclass
class Sample:
    """One sample: ``dts`` and ``duration`` in the track's timescale; ``cts_offset`` is the
    composition (presentation) time minus the decoding time; ``sync`` marks a random access
    point (an intra frame)."""

    data: bytes
    dts: int
    duration: int
    sync: bool = True
    cts_offset: int = 0


@dataclass
class Mp4Track:
    """A track: its handler (``vide``, ``soun``), media timescale (units per second), the
    sample entry, the samples, and the boxes carried over unchanged (the media header
    box, an edit list, sample groups)."""

    handler: bytes
    timescale: int
    entry: b.SampleEntry | b.RawBox
    samples: list[Sample] = field(default_factory=list)
    media_header: b.Box | None = None
    name: bytes = b"\0"
    track_id: int = 0
    width: int = 0  # 16.16 fixed point, as in tkhd
    height: int = 0
    tkhd_middle: bytes | None = None
    language: int = 0x55C4
    edits: b.Box | None = None
    stbl_extra: list[b.Box] = field(default_factory=list)

    @property
    def duration(self) -> int:
        """End of the last sample in the media timescale."""
        if not self.samples:
            return 0
        last = self.samples[-1]
        return last.dts + last.duration

    @property
    def seconds(self) -> float:
        return self.duration / self.timescale if self.timescale else 0.0

    @property
    def payload_bytes(self) -> int:
        return sum(len(s.data) for s in self.samples)

    @property
    def codec(self) -> str:
        return self.entry.type.decode("latin-1")

    def esds(self) -> b.ElementaryStreamDescriptor | None:
        return self.entry.child(b.ElementaryStreamDescriptor) if isinstance(
            self.entry, b.SampleEntry) else None


# -- reading -----------------------------------------------------------------------------

def _need(box: b.Box, kind: type[_K], where: str, path: str | None) -> _K:
    found = box.child(kind)
    if found is None:
        raise Mp4Error(f"{where} has no {kind.TYPE.decode()!r} box", path=path)
    return found


def _runs(entries: list[tuple[int, int]], n: int, what: str, path: str | None) -> list[int]:
    """Per-sample values from (count, value) runs that must cover exactly ``n`` samples."""
    total = sum(c for c, _ in entries)
    if total != n:
        raise Mp4Error(f"{what} covers {total} samples, the track has {n}", path=path)
    out: list[int] = []
    for count, value in entries:
        out.extend([value] * count)
    return out


def _chunk_counts(stsc: b.SampleToChunk, chunks: int, path: str | None) -> list[int]:
    """Samples in each of ``chunks`` chunks from the stsc runs."""
    counts: list[int] = []
    entries = stsc.entries
    for i, (first, per, _) in enumerate(entries):
        last = entries[i + 1][0] - 1 if i + 1 < len(entries) else chunks
        if first < 1 or last < first - 1 or last > chunks:
            raise Mp4Error(f"stsc run {i} (first chunk {first}) is out of order or beyond "
                           f"the {chunks} chunks", path=path)
        counts.extend([per] * (last - first + 1))
    if len(counts) != chunks:
        raise Mp4Error(f"stsc describes {len(counts)} chunks, stco has {chunks}", path=path)
    return counts


def read_track(trak: b.Track, data: bytes, path: str | None = None) -> Mp4Track:
    """The samples of ``trak`` taken from the file bytes ``data`` (offsets checked)."""
    tkhd = _need(trak, b.TrackHeader, "trak", path)
    mdia = _need(trak, b.Media, "trak", path)
    mdhd = _need(mdia, b.MediaHeader, "mdia", path)
    hdlr = _need(mdia, b.Handler, "mdia", path)
    minf = _need(mdia, b.MediaInformation, "mdia", path)
    stbl = _need(minf, b.SampleTable, "minf", path)
    stsd = _need(stbl, b.SampleDescription, "stbl", path)
    if len(stsd.children) != 1:
        raise Mp4Error(f"track {tkhd.track_id} has {len(stsd.children)} sample entries; "
                       "we read tracks with one", path=path)
    entry = stsd.children[0]
    if not isinstance(entry, b.SampleEntry | b.RawBox):  # a known box of another kind
        raise Mp4Error(f"track {tkhd.track_id}: its sample entry is a {entry.type.decode()!r} "
                       "box", path=path)
    if mdhd.timescale == 0:
        raise Mp4Error(f"track {tkhd.track_id} has media timescale 0", path=path)
    sizes_box = stbl.child(b.SampleSize) or stbl.child(b.CompactSampleSize)
    if sizes_box is None:
        raise Mp4Error(f"track {tkhd.track_id}: stbl has no stsz or stz2", path=path)
    sizes = sizes_box.sizes
    n = len(sizes)
    stts = _need(stbl, b.TimeToSample, "stbl", path)
    durations = _runs(stts.entries, n, f"track {tkhd.track_id} stts", path)
    ctts = stbl.child(b.CompositionOffset)
    cts = _runs(ctts.entries, n, f"track {tkhd.track_id} ctts", path) if ctts else [0] * n
    stss = stbl.child(b.SyncSample)
    sync = [stss is None] * n
    for k in stss.numbers if stss else ():
        if not 1 <= k <= n:
            raise Mp4Error(f"track {tkhd.track_id}: sync sample {k} of {n}", path=path)
        sync[k - 1] = True
    stco = stbl.child(b.ChunkOffset) or stbl.child(b.ChunkOffset64)
    if stco is None:
        raise Mp4Error(f"track {tkhd.track_id}: stbl has no stco or co64", path=path)
    stsc = _need(stbl, b.SampleToChunk, "stbl", path)
    counts = _chunk_counts(stsc, len(stco.offsets), path)
    if sum(counts) != n:
        raise Mp4Error(f"track {tkhd.track_id}: chunks hold {sum(counts)} samples, stsz "
                       f"lists {n}", path=path)
    samples: list[Sample] = []
    dts = 0
    k = 0
    for offset, count in zip(stco.offsets, counts, strict=True):
        for _ in range(count):
            size = sizes[k]
            if offset + size > len(data):
                raise Mp4Error(f"track {tkhd.track_id} sample {k + 1} ({size} bytes at "
                               f"{offset}) lies beyond the end of the file", path=path,
                               offset=offset)
            samples.append(Sample(data[offset:offset + size], dts, durations[k], sync[k],
                                  cts[k]))
            dts += durations[k]
            offset += size
            k += 1
    media_header = next((c for c in minf.children if c.type in (b"vmhd", b"smhd", b"nmhd",
                                                                 b"sthd", b"hmhd")), None)
    known = (b.SampleDescription, b.TimeToSample, b.CompositionOffset, b.SyncSample,
             b.SampleToChunk, b.SampleSize, b.CompactSampleSize, b.ChunkOffset)
    return Mp4Track(hdlr.handler, mdhd.timescale, entry, samples, media_header,
                    hdlr.name, tkhd.track_id, tkhd.width, tkhd.height, tkhd.middle,
                    mdhd.language, trak.child(b.Edits),
                    [c for c in stbl.children if not isinstance(c, known)])


# -- writing -----------------------------------------------------------------------------

def _run_length(values: list[int]) -> list[tuple[int, int]]:
    runs: list[list[int]] = []
    for v in values:
        if runs and runs[-1][1] == v:
            runs[-1][0] += 1
        else:
            runs.append([1, v])
    return [(c, v) for c, v in runs]


def chunk_plan(track: Mp4Track, seconds: float) -> list[int]:
    """Index of the first sample of each chunk: a new chunk every ``seconds`` of media."""
    starts = []
    next_start = None
    step = max(1, round(seconds * track.timescale))
    for i, s in enumerate(track.samples):
        if next_start is None or s.dts >= next_start:
            starts.append(i)
            next_start = s.dts + step
    return starts


def sample_sizes_box(sizes: list[int], compact: bool) -> b.Box:
    """``stz2`` with 8- or 16-bit fields when ``compact`` and the sizes fit, else ``stsz``."""
    if compact and sizes and not all(s == sizes[0] for s in sizes) and max(sizes) < 1 << 16:
        return b.CompactSampleSize(field_size=8 if max(sizes) < 256 else 16, sizes=sizes)
    return b.SampleSize(sizes=list(sizes))


def build_trak(track: Mp4Track, chunk_starts: list[int], offsets: list[int],
               movie_timescale: int, compact_sizes: bool = False) -> b.Track:
    """The ``trak`` box of ``track`` with its chunks (first sample indices) at ``offsets``."""
    samples = track.samples
    stbl: list[b.Box] = [
        b.SampleDescription(children=[track.entry]),
        b.TimeToSample(entries=_run_length([s.duration for s in samples])),
    ]
    if any(s.cts_offset for s in samples):
        signed = any(s.cts_offset < 0 for s in samples)
        stbl.append(b.CompositionOffset(version=int(signed),
                                        entries=_run_length([s.cts_offset for s in samples])))
    if not all(s.sync for s in samples):
        stbl.append(b.SyncSample(numbers=[i + 1 for i, s in enumerate(samples) if s.sync]))
    per_chunk = [e - s for s, e in zip(chunk_starts, chunk_starts[1:] + [len(samples)],
                                       strict=True)]
    stsc: list[tuple[int, int, int]] = []
    for i, count in enumerate(per_chunk):
        if not stsc or stsc[-1][1] != count:
            stsc.append((i + 1, count, 1))
    stbl.append(b.SampleToChunk(entries=stsc))
    stbl.append(sample_sizes_box([len(s.data) for s in samples], compact_sizes))
    big = offsets and max(offsets) > 0xFFFFFFFF
    stbl.append(b.ChunkOffset64(offsets=offsets) if big else b.ChunkOffset(offsets=offsets))
    stbl.extend(track.stbl_extra)
    media_header = track.media_header or b.NullMediaHeader()
    minf = b.MediaInformation([media_header,
                               b.DataInformation([b.DataReference(children=[b.DataEntryUrl()])]),
                               b.SampleTable(stbl)])
    mdia = b.Media([b.MediaHeader(timescale=track.timescale, duration=track.duration,
                                  language=track.language),
                    b.Handler(handler=track.handler, name=track.name), minf])
    tkhd = b.TrackHeader(flags=b.TRACK_ENABLED, track_id=track.track_id,
                         duration=movie_duration(track, movie_timescale),
                         width=track.width, height=track.height)
    if track.tkhd_middle is not None:
        tkhd.middle = track.tkhd_middle
    elif track.handler == b"soun":
        tkhd.middle = bytes(12) + b"\x01\x00" + bytes(2) + b.UNITY_MATRIX  # volume 1.0
    children: list[b.Box] = [tkhd]
    if track.edits is not None:
        children.append(track.edits)
    children.append(mdia)
    return b.Track(children)


def movie_duration(track: Mp4Track, movie_timescale: int) -> int:
    """The track's duration in the movie timescale: its edit list's, else its media's."""
    if track.edits is not None:
        elst = track.edits.child(b.EditList)
        if elst is not None and elst.entries:
            return sum(e[0] for e in elst.entries)
    return -(-track.duration * movie_timescale // track.timescale)
