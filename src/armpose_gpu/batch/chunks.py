"""Chunks of a session's frames, their results on disk, and how consecutive chunks join.

A chunk matches frames ``start`` .. ``stop - 1`` after a warm-up of up to
``warmup`` frames before ``start`` (results discarded), so that tracking is
under way when its own frames come. The matcher's state between frames is
the previous frame's pose (tracking starts from it), so a chunk's results are
exactly those of one run through the whole video when the state its warm-up
ends in (its ``entry``) equals the state the previous chunk ended in. That is
checked for every pair of chunks (:func:`join`); where they differ, the chunk
is matched again from the previous chunk's state (a *fix-up*), only until its
state meets the chunk's own again, from where its results stand: the two meet
where tracking falls back to a template for both arms in the same frame.
Consecutive chunks also read some of the same frames (the warm-up, and the
first frame after a chunk); their checksums must agree, or the later chunk's
seek is not trusted and its videos are read again from their start.

Records are written atomically, one file per chunk, under
``OUT/.armpose-batch/<session>/<key>/``: a rerun with the same session, files
and options finds them and skips the chunk; a changed input or option changes
the key, and the old records are not used.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Chunk", "ChunkRecord", "ChunkStore", "plan_chunks", "join", "splice", "same_state"]

STATE_DIR = ".armpose-batch"


@dataclass(frozen=True)
class Chunk:
    """Frames ``start`` .. ``stop - 1`` of session ``session`` (``stop`` None: to the end of the videos)."""

    session: str
    index: int
    start: int
    stop: int | None
    warmup: int

    @property
    def first(self) -> int:
        """The first frame matched: the warm-up's."""
        return max(0, self.start - self.warmup)

    @property
    def frames(self) -> int | None:
        return None if self.stop is None else self.stop - self.start


@dataclass
class ChunkRecord:
    """A chunk's results: one FrameResult and the matcher's state after it per frame of the chunk, and the
    state its warm-up ended in (``entry``; None for the first chunk, which starts fresh as a run does).

    ``crc``: frame index -> CRC-32 of the decoded frame(s), for every frame the chunk read (its warm-up, its
    own, and the first frame after it), so that two chunks' readings of the frames they share can be
    compared. ``exact``: the videos were read from their start, not seeked."""

    chunk: Chunk
    entry: object
    results: list
    states: list
    ended: bool  # the videos ended before ``chunk.stop``
    crc: dict = field(default_factory=dict)
    exact: bool = False
    fixed_from: int | None = None  # a fix-up: the frames from here on are the speculative record's
    meta: dict = field(default_factory=dict)


def plan_chunks(session: str, frame_count: int | None, chunk_frames: int, warmup: int) -> list:
    """The chunks of a session of ``frame_count`` paired frames (None: unknown, one chunk to the end). The last
    chunk runs to the end of the videos, whatever the containers' counts say."""
    if frame_count is None or frame_count <= chunk_frames:
        return [Chunk(session, 0, 0, None, warmup)]
    starts = list(range(0, frame_count, chunk_frames))
    if frame_count - starts[-1] < chunk_frames // 2 and len(starts) > 1:  # no short tail chunk: join it on
        starts.pop()
    out = []
    for c, a in enumerate(starts):
        stop = starts[c + 1] if c + 1 < len(starts) else None
        out.append(Chunk(session, c, a, stop, warmup))
    return out


def same_state(a, b) -> bool:
    """Two matcher states (a pose (10,) or None) are the same, bit for bit."""
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


def join(records: list):
    """How far the records of consecutive chunks (``records[c]`` None where not done) stand as one run.

    Returns (settled, state, action): chunks ``0 .. settled - 1`` join up, and ``state`` is the state after
    the last of them. ``action`` says what ``records[settled]`` needs: None (not done yet, or every chunk
    joins), ``"fixup"`` (its warm-up ended in another state than ``state``: match it again from ``state``),
    or ``"reread"`` (its frames are not those the chunk before it read where the two overlap, or it ended
    early while a later chunk has frames: read its videos again from their start).
    """
    state = None
    for c, rec in enumerate(records):
        if rec is None:
            return c, state, None
        if c > 0:
            prev = records[c - 1]
            if any(prev.crc[i] != rec.crc[i] for i in set(prev.crc) & set(rec.crc)):
                return c, state, "reread"
            if not same_state(rec.entry, state):
                return c, state, "fixup"
        if rec.ended and any(r is not None and r.results for r in records[c + 1 :]):
            return c, state, "reread"
        state = rec.states[-1] if rec.states else state
        if rec.ended:  # the videos ended in this chunk: the ones after it hold no frames
            return len(records), state, None
    return len(records), state, None


def splice(record: ChunkRecord, fixed_results: list, fixed_states: list, entry) -> ChunkRecord:
    """The record of a chunk matched again from ``entry``: its first ``len(fixed_results)`` frames from the
    fix-up, the rest from the speculative ``record``, which the fix-up must have met (its state after its last
    frame equal to the record's after that frame) or read to its end."""
    n = len(fixed_results)
    met = n > 0 and n <= len(record.states) and same_state(fixed_states[-1], record.states[n - 1])
    if n < len(record.results) and not met:
        raise ValueError(
            f"the fix-up of frames {record.chunk.start}.. stopped after {n} of {len(record.results)} frames "
            "without meeting the chunk's own run"
        )
    return ChunkRecord(
        chunk=record.chunk,
        entry=entry,
        results=list(fixed_results) + record.results[n:],
        states=list(fixed_states) + record.states[n:],
        ended=record.ended,
        crc=record.crc,
        exact=record.exact,
        fixed_from=n,
        meta=record.meta,
    )


class ChunkStore:
    """The records of a job's chunks under ``OUT/.armpose-batch``, each file written atomically."""

    def __init__(self, out: Path) -> None:
        self.root = Path(out) / STATE_DIR

    @staticmethod
    def key(session_digest: str, options: dict, chunk_frames: int, warmup: int) -> str:
        """What a chunk's results depend on: the session's files, the matching options, the plan, the code."""
        from .. import __version__

        text = json.dumps([session_digest, options, chunk_frames, warmup, __version__], sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def _path(self, key: str, chunk: Chunk) -> Path:
        return self.root / chunk.session / key / f"chunk-{chunk.start:09d}.pkl"

    def load(self, key: str, chunk: Chunk) -> ChunkRecord | None:
        """The stored record of ``chunk`` under ``key``; None if there is none (or it cannot be read)."""
        path = self._path(key, chunk)
        try:
            with open(path, "rb") as f:
                rec = pickle.load(f)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError):
            return None
        if not isinstance(rec, ChunkRecord) or rec.chunk != chunk:
            return None
        return rec

    def save(self, key: str, record: ChunkRecord) -> None:
        path = self._path(key, record.chunk)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            pickle.dump(record, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
