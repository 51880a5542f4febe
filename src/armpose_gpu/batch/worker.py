"""What one worker of ``armpose-gpu batch`` does: hold a Matcher, and match chunks of sessions with it.

:class:`ChunkWorker` is a plain class (the tests call it directly); the job
runs it as a Ray actor, one per worker, each with its own GPU device. A worker
keeps the matcher of the session it last worked on, so consecutive chunks of a
session build nothing.

Template libraries travel through Ray's object store: the first worker to
need a library builds it (or finds it in its cache) and returns the file, the
job puts it in the store once, and every other worker writes it into its own
cache folder if it is missing there, before its matcher loads it. A cluster's
nodes need not share a folder; a 5 MB library costs a copy, not a 15-20 s build
per node. On one machine the cache folder is shared, and the copy is skipped.
"""

from __future__ import annotations

import os
import time
import zlib
from pathlib import Path

import numpy as np

from .chunks import Chunk, ChunkRecord, same_state
from .frames import read_frames
from .manifest import Session

__all__ = ["ChunkWorker", "session_spec"]


def session_spec(session: Session, options: dict) -> dict:
    """What a worker needs to match a session's frames: the session and the Matcher's options."""
    return {"session": session, "options": dict(options)}


def _colour_start(m, start: int) -> int:
    """The first frame the matcher must have seen before frame ``start``: the
    :attr:`~armpose_gpu.matching.matcher.Matcher.scene_memory` frames that its segmentation depends on
    (the colours learnt), as one run through the video had them."""
    return max(0, start - (m.scene_memory - 1))


class ChunkWorker:
    """Matches chunks of sessions; ``cache_dir`` as the Matcher's (None: the default cache)."""

    def __init__(self) -> None:
        self._key = None
        self._matcher = None
        self._sizes = None

    def pid(self) -> int:
        return os.getpid()

    def prepare(self, spec: dict) -> dict:
        """Load or build the session's template libraries; returns {file name: bytes} of each."""
        m = self._matcher_of(spec, None)
        return {Path(v.library_path).name: Path(v.library_path).read_bytes() for v in m.views}

    def run_chunk(self, spec: dict, libraries, chunk: Chunk, exact: bool = False) -> ChunkRecord:
        """Match ``chunk``: its warm-up from a fresh state, then its frames, recording the state after each and
        the checksum of every frame read (also of the first frame after the chunk, read for that alone)."""
        t0 = time.perf_counter()
        m = self._matcher_of(spec, libraries)
        t1 = time.perf_counter()
        s = spec["session"]
        m._resume(None, chunk.first)
        entry, results, states, crc = None, [], [], {}
        stop = None if chunk.stop is None else chunk.stop + 1
        begin = min(chunk.first, _colour_start(m, chunk.start))  # the warm-up's first frame, or earlier
        for i, frame in enumerate(read_frames(s.videos, s.skips, begin, stop, self._sizes, exact=exact)):
            index = begin + i
            crc[index] = _crc(frame)
            if chunk.stop is not None and index >= chunk.stop:
                break
            if index < chunk.first:  # before the warm-up: only what the frames teach the segmentation
                m._observe(frame)
                continue
            if index == chunk.start:
                entry = m._tracking_state()
            r = m.match_frame(frame)
            if index >= chunk.start:
                results.append(r)
                states.append(m._tracking_state())
        ended = chunk.stop is None or len(results) < chunk.frames
        meta = {"pid": os.getpid(), "setup_s": t1 - t0, "match_s": time.perf_counter() - t1, "adapter": _adapter()}
        return ChunkRecord(chunk, entry, results, states, ended, crc=crc, exact=exact, meta=meta)

    def fixup(self, spec: dict, libraries, chunk: Chunk, entry, speculative: list, exact: bool = False) -> tuple:
        """Match ``chunk`` again from the state ``entry`` (its predecessor's last), until the state after a
        frame equals the speculative record's state after it. Returns (results, states) up to that frame."""
        m = self._matcher_of(spec, libraries)
        s = spec["session"]
        m._resume(entry, chunk.start)
        results, states = [], []
        begin = _colour_start(m, chunk.start)
        warm = chunk.start - begin
        for k, frame in enumerate(read_frames(s.videos, s.skips, begin, chunk.stop, self._sizes, exact=exact)):
            if k < warm:  # the frames before, for the colours they taught the segmentation
                m._observe(frame)
                continue
            i = k - warm
            results.append(m.match_frame(frame))
            states.append(m._tracking_state())
            if i < len(speculative) and same_state(states[-1], speculative[i]):
                break
        return results, states

    # -- the matcher of a session ------------------------------------------------------------------------------
    def _matcher_of(self, spec: dict, libraries):
        s: Session = spec["session"]
        key = (s.name, s.digest(), repr(sorted(spec["options"].items())))
        if key == self._key:
            return self._matcher
        from ..app.video import read_image
        from ..camera.camera import Camera
        from ..matching.matcher import Matcher
        from ..model.body import BodyModel
        from ..poses.poseset import PoseSet

        options = dict(spec["options"])
        if libraries is not None:
            _install(libraries, options.get("cache_dir"))
        cameras = [Camera.load(p) for p in s.cameras]
        backgrounds = [read_image(p) for p in s.backgrounds]
        body = BodyModel.load(s.body)
        poses = PoseSet.load(s.poses) if s.poses else None
        several = len(cameras) > 1
        m = Matcher(cameras if several else cameras[0], body, poses=poses, **options)
        m.set_background(backgrounds if several else backgrounds[0])
        self._sizes = [
            tuple(c.image_size) if c.image_size else (b.shape[1], b.shape[0]) for c, b in zip(cameras, backgrounds)
        ]
        self._key, self._matcher = key, m
        return m


def _crc(frame) -> int:
    """CRC-32 of a frame, or of one step's frames of several cameras."""
    frames = frame if isinstance(frame, list) else [frame]
    value = 0
    for f in frames:
        value = zlib.crc32(np.ascontiguousarray(f), value)
    return value


def _adapter() -> str:
    """The adapter this worker matches on (the results are bit for bit the same only on the same one)."""
    from ..gpu.device import get_gpu

    info = get_gpu().info
    return f"{info.get('device')} ({info.get('backend_type')}, {info.get('description', '')})"


def _install(libraries, cache_dir) -> None:
    """Write the libraries ``(names, [object ref])`` into the cache folder where missing (fetched only then)."""
    from ..templates.library import default_cache_dir

    names, box = libraries
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    if all((folder / n).exists() for n in names):
        return
    import ray

    files = ray.get(box[0]) if not isinstance(box[0], dict) else box[0]
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        target = folder / name
        if target.exists():
            continue
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, target)
