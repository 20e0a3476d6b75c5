"""MP4 files as tracks: :func:`read_mp4` (boxes → tracks with their samples) and
:func:`write_mp4` (tracks → ``ftyp``, ``moov``, ``mdat``: the movie box first, so that a
player can start before the whole file has arrived; chunks interleaved by time)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mpeg4fa.container.mp4 import boxes as b
from mpeg4fa.container.mp4 import descriptors as d
from mpeg4fa.container.mp4.tracks import (
    Mp4Track,
    build_trak,
    chunk_plan,
    movie_duration,
    read_track,
)
from mpeg4fa.errors import Mp4Error

__all__ = ["CHUNK_SECONDS", "MOVIE_TIMESCALE", "Mp4File", "parse_mp4", "read_mp4", "write_mp4"]

#: Movie timescale (our choice: milliseconds, as FFmpeg writes).
MOVIE_TIMESCALE = 1000
#: Our choice: one chunk per track per second of media (the interleaving step; fewer
#: chunks, smaller stco/stsc tables, at most one second of one track read ahead).
CHUNK_SECONDS = 1.0


@dataclass
class Mp4File:
    """A parsed MP4 file: its top-level boxes and its tracks."""

    boxes: list[b.Box]
    tracks: list[Mp4Track] = field(default_factory=list)
    size: int = 0
    path: str | None = None

    @property
    def movie(self) -> b.Box:
        return next(x for x in self.boxes if isinstance(x, b.Movie))

    @property
    def duration(self) -> float:
        """Seconds of the movie (mvhd)."""
        mvhd = self.movie.child(b.MovieHeader)
        return mvhd.duration / mvhd.timescale if mvhd and mvhd.timescale else 0.0

    @property
    def iod(self) -> d.InitialObjectDescriptor | None:
        iods = self.movie.child(b.ObjectDescriptorBox)
        if iods is None:
            return None
        return d.InitialObjectDescriptor.parse(b.Reader(iods.descriptor, path=self.path))


def parse_mp4(data: bytes, path: str | None = None) -> Mp4File:
    """Parse MP4 bytes; :class:`Mp4Error` names the file and byte offset of what is wrong."""
    top = b.parse_file(data, path)
    if not top or not isinstance(top[0], b.FileType):
        raise Mp4Error("not an MP4 file: it does not start with an ftyp box", path=path,
                       offset=0)
    movies = [x for x in top if isinstance(x, b.Movie)]
    if len(movies) != 1:
        raise Mp4Error(f"{len(movies)} moov boxes (an MP4 file has exactly one)", path=path)
    if movies[0].child(b.MovieHeader) is None:
        raise Mp4Error("moov has no mvhd", path=path)
    tracks = [read_track(t, data, path) for t in movies[0].children_of(b.Track)]
    return Mp4File(top, tracks, len(data), path)


def read_mp4(path: str | Path) -> Mp4File:
    """Read and parse the MP4 file at ``path``."""
    return parse_mp4(Path(path).read_bytes(), str(path))


def _brands(tracks: list[Mp4Track]) -> b.FileType:
    compatible = [b"isom", b"iso2", b"mp41", b"mp42"]
    if any(t.entry.type == b"avc1" for t in tracks):
        compatible.append(b"avc1")
    return b.FileType(b"mp42", 0, compatible)


def _iod(tracks: list[Mp4Track], visual_profile: int) -> b.ObjectDescriptorBox:
    audio = 0xFE if any(t.handler == b"soun" for t in tracks) else 0xFF
    iod = d.InitialObjectDescriptor(audio_profile=audio, visual_profile=visual_profile,
                                    track_ids=[t.track_id for t in tracks])
    return b.ObjectDescriptorBox(descriptor=iod.render())


def write_mp4(tracks: list[Mp4Track], *, visual_profile: int = 0xFE,
              compact_sizes: bool = True) -> bytes:
    """An MP4 file of ``tracks`` (given track IDs 1, 2, ... in this order).

    ``visual_profile`` goes into the initial object descriptor (0xFE: no profile
    specified). ``compact_sizes`` writes sample sizes in 8/16-bit ``stz2`` fields where they
    fit (14496-12 §8.7.3.3), which at talk rates saves most of the table bytes.
    """
    for i, t in enumerate(tracks):
        t.track_id = i + 1
    starts = [chunk_plan(t, CHUNK_SECONDS) for t in tracks]
    # Chunks in time order (track order breaks ties): (start seconds, track, chunk).
    order = sorted((t.samples[s].dts / t.timescale, k, j)
                   for k, t in enumerate(tracks) for j, s in enumerate(starts[k]))
    payload: list[bytes] = []
    rel = [[0] * len(s) for s in starts]
    pos = 0
    for _, k, j in order:
        first = starts[k][j]
        last = starts[k][j + 1] if j + 1 < len(starts[k]) else len(tracks[k].samples)
        chunk = b"".join(s.data for s in tracks[k].samples[first:last])
        rel[k][j] = pos
        payload.append(chunk)
        pos += len(chunk)
    mdat_body = b"".join(payload)
    ftyp = _brands(tracks).render()
    mvhd = b.MovieHeader(timescale=MOVIE_TIMESCALE,
                         duration=max((movie_duration(t, MOVIE_TIMESCALE) for t in tracks),
                                      default=0),
                         next_track_id=len(tracks) + 1)
    base = 0
    for _ in range(3):  # the moov size depends on whether offsets need 64 bits
        traks = [build_trak(t, starts[k], [base + r for r in rel[k]], MOVIE_TIMESCALE,
                            compact_sizes) for k, t in enumerate(tracks)]
        moov = b.Movie([mvhd, _iod(tracks, visual_profile), *traks]).render()
        mdat_header = 16 if len(mdat_body) + 8 > 0xFFFFFFFF else 8
        new_base = len(ftyp) + len(moov) + mdat_header
        if new_base == base:
            break
        base = new_base
    else:
        raise Mp4Error("chunk offsets do not settle")  # cannot happen: sizes only grow once
    return ftyp + moov + b.MediaData(mdat_body).render()
