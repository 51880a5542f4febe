"""The driver of ``armpose-gpu batch``: chunks of every session handed to Ray workers, joined, and written.

Each worker (a Ray actor, :class:`~.worker.ChunkWorker`) holds one matcher and
takes one task at a time, so a slow chunk never holds up a queue behind it.
The driver keeps the tasks: a session's libraries first (``prepare``), then its
chunks, and the fix-ups that join chunks whose warm-up ended elsewhere than
the chunk before them (see :mod:`.chunks`). Every finished chunk is stored at
once; a session is written (JSON lines, CSV and BVH, as ``armpose-gpu run``
writes them, each file atomically) when all its chunks join up.

A worker that dies (killed, out of memory) is replaced and its chunk given to
another; it wrote nothing, so nothing is lost or counted twice. A chunk whose
matching raises is tried ``retries`` more times, then its session is reported
failed with the error, and the other sessions go on.
"""

from __future__ import annotations

import json
import logging
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from .chunks import ChunkStore, join, plan_chunks, splice
from .manifest import Session
from .worker import session_spec

__all__ = ["BatchJob", "SessionReport", "OUTPUT_FILES", "LOST_LIMIT"]

OUTPUT_FILES = {"jsonl": "poses.jsonl", "csv": "angles.csv", "bvh": "arms.bvh"}
LOST_LIMIT = 3  # a task whose worker dies this many times fails (it may be what kills them)


@dataclass
class SessionReport:
    name: str
    status: str = "pending"  # done, done before, failed
    frames: int = 0
    chunks: int = 0
    computed: int = 0  # chunks matched in this run
    reused: int = 0  # chunks found done by an earlier run
    fixups: int = 0
    retried: int = 0  # tasks tried again after they raised
    error: str | None = None
    warning: str | None = None
    outputs: dict = field(default_factory=dict)


@dataclass
class _Task:
    kind: str  # prepare, chunk, fixup
    session: str
    index: int = 0
    entry: object = None
    attempts: int = 0
    lost: int = 0


class BatchJob:
    """Every chunk of ``sessions`` matched with ``match_options`` (the Matcher's keyword arguments) and written
    under ``out``. ``smooth``: the PoseFilter's options (``--smooth``), applied in frame order as ``run`` does."""

    def __init__(
        self,
        sessions: list,
        out: Path,
        match_options: dict,
        *,
        chunk_frames: int = 600,
        warmup: int = 10,
        retries: int = 2,
        smooth: dict | None = None,
        allow_partial: bool = False,
        progress=None,
        log=None,
    ) -> None:
        self.sessions = {s.name: s for s in sessions}
        self.out = Path(out)
        self.options = dict(match_options)
        self.chunk_frames = int(chunk_frames)
        self.warmup = int(warmup)
        self.retries = int(retries)
        self.smooth = smooth
        self.allow_partial = allow_partial
        self.progress = progress
        self.log = log or (lambda text: None)
        self.store = ChunkStore(self.out)
        key_options = {k: v for k, v in self.options.items() if k != "cache_dir"}  # where libraries live is moot
        self.keys = {
            s.name: ChunkStore.key(s.digest(), {**key_options, "smooth": smooth}, self.chunk_frames, self.warmup)
            for s in sessions
        }
        self.plans = {s.name: plan_chunks(s.name, s.frame_count, self.chunk_frames, self.warmup) for s in sessions}
        self.reports = {s.name: SessionReport(s.name, chunks=len(self.plans[s.name])) for s in sessions}
        self.workers_lost = 0

    # -- the job --------------------------------------------------------------------------------------------------
    def run(self, *, workers: int | None = None, address: str | None = None) -> dict:
        """Run every session not yet written; returns the report (also written to OUT/batch-report.json)."""
        t0 = time.perf_counter()
        records = {n: [self.store.load(self.keys[n], c) for c in plan] for n, plan in self.plans.items()}
        todo = []
        for name, recs in records.items():
            rep = self.reports[name]
            rep.reused = sum(r is not None for r in recs)
            if self._written(name) and all(r is not None for r in recs):
                rep.status, rep.frames = "done before", sum(len(r.results) for r in recs)
                rep.outputs = self._output_paths(name)
                continue
            todo.append(name)
        for name in todo:  # sessions whose chunks all join up already: only the writing is left
            if join(records[name])[0] == len(records[name]):
                self._advance(name, records, deque(), None)
        pending = [n for n in todo if self.reports[n].status == "pending"]
        if pending:
            self._dispatch(pending, records, workers, address)
        report = self._report(time.perf_counter() - t0)
        self._write_report(report)
        return report

    def _dispatch(self, names: list, records: dict, workers, address) -> None:
        import ray

        from .worker import ChunkWorker

        started = _start_ray(address, workers)
        try:
            n_workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            Actor = ray.remote(num_cpus=1, max_restarts=0)(ChunkWorker)
            actors = [Actor.remote() for _ in range(n_workers)]
            specs = {n: session_spec(self.sessions[n], self.options) for n in names}
            libraries: dict = {}  # session -> (file names, [object ref])
            queue: deque = deque(_Task("prepare", n) for n in names)
            for n in names:
                queue.extend(_Task("chunk", n, c) for c, rec in enumerate(records[n]) if rec is None)
            total = sum(self.sessions[n].frame_count or 0 for n in names)
            done_frames = sum(len(r.results) for n in names for r in records[n] if r is not None)
            inflight: dict = {}  # object ref -> (actor slot, task)
            idle = list(range(n_workers))
            fixing: set = set()

            def progress(frames: int) -> None:
                nonlocal done_frames
                done_frames += frames
                if self.progress is not None and total:
                    self.progress(min(done_frames, total), total)

            def enqueue_fixup(name, index, entry):
                if (name, index) not in fixing:
                    fixing.add((name, index))
                    queue.appendleft(_Task("fixup", name, index, entry))

            for n in names:  # chunks done by an earlier run that do not join up: their fix-ups first
                self._advance(n, records, queue, enqueue_fixup)

            while queue or inflight:
                while idle:
                    task = _next_task(queue, libraries, self.reports)
                    if task is None:
                        break
                    slot = idle.pop()
                    inflight[self._submit(actors[slot], task, specs, libraries, records)] = (slot, task)
                if not inflight:
                    break
                ready, _ = ray.wait(list(inflight), num_returns=1)
                ref = ready[0]
                slot, task = inflight.pop(ref)
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayActorError:
                    self.workers_lost += 1
                    actors[slot] = Actor.remote()  # a new worker in its place
                    idle.append(slot)
                    task.lost += 1
                    if task.lost >= LOST_LIMIT:
                        self._fail(task.session, f"its worker died {task.lost} times on chunk {task.index}", queue)
                    else:
                        queue.appendleft(task)
                    continue
                except Exception as exc:  # the task raised: try again, then give up on the session
                    idle.append(slot)
                    task.attempts += 1
                    if task.attempts > self.retries:
                        self._fail(task.session, _cause(exc), queue)
                    else:
                        self.reports[task.session].retried += 1
                        queue.appendleft(task)
                    continue
                idle.append(slot)
                if self.reports[task.session].status == "failed":
                    continue
                self._finished(task, value, records, libraries, progress, queue, enqueue_fixup, fixing)
        finally:
            if started:
                ray.shutdown()

    def _submit(self, actor, task: _Task, specs, libraries, records):
        spec = specs[task.session]
        if task.kind == "prepare":
            return actor.prepare.remote(spec)
        chunk = self.plans[task.session][task.index]
        if task.kind == "chunk":
            return actor.run_chunk.remote(spec, libraries[task.session], chunk)
        speculative = records[task.session][task.index].states
        return actor.fixup.remote(spec, libraries[task.session], chunk, task.entry, speculative)

    def _finished(self, task, value, records, libraries, progress, queue, enqueue_fixup, fixing) -> None:
        import ray

        name = task.session
        rep = self.reports[name]
        if task.kind == "prepare":
            libraries[name] = (sorted(value), [ray.put(value)])
            return
        if task.kind == "chunk":
            rec = value
            rep.computed += 1
            progress(len(rec.results))
        else:
            results, states = value
            rec = splice(records[name][task.index], results, states, task.entry)
            rep.fixups += 1
            fixing.discard((name, task.index))
        self.store.save(self.keys[name], rec)
        records[name][task.index] = rec
        self._advance(name, records, queue, enqueue_fixup)

    def _advance(self, name: str, records: dict, queue, enqueue_fixup) -> None:
        """Join the session's chunks as far as they go: a fix-up where one does not join, the outputs when all do."""
        recs = records[name]
        settled, state = join(recs)
        if settled < len(recs):
            if recs[settled] is not None:
                enqueue_fixup(name, settled, state)
            return
        try:
            self._write(name, recs)
        except (OSError, ValueError) as exc:
            self._fail(name, " ".join(str(exc).split()), queue)

    def _fail(self, name: str, error: str, queue) -> None:
        rep = self.reports[name]
        if rep.status != "failed":
            rep.status, rep.error = "failed", error
            self.log(f"session {name!r} failed: {error}")
        for t in [t for t in queue if t.session == name]:
            queue.remove(t)

    # -- outputs ----------------------------------------------------------------------------------------------------
    def _output_paths(self, name: str) -> dict:
        return {k: self.out / name / f for k, f in OUTPUT_FILES.items()}

    def _marker(self, name: str) -> Path:
        return self.store.root / name / self.keys[name] / "written"

    def _written(self, name: str) -> bool:
        return self._marker(name).exists() and all(p.exists() for p in self._output_paths(name).values())

    def _write(self, name: str, recs: list) -> None:
        """The session's results in frame order, written as ``run`` writes them (each file atomically)."""
        from ..app.exports import Recorder

        s: Session = self.sessions[name]
        results = []
        for rec in recs:
            results.extend(rec.results)
            if rec.ended:
                break
        rep = self.reports[name]
        expected = s.frame_count
        if expected is not None and len(results) < expected - 1:  # as run: one frame short is the containers' estimate
            msg = f"{s.videos[0]} decoded to {len(results)} of the {expected} frames the containers list"
            if not self.allow_partial:
                raise ValueError(msg + "; nothing was written for it (--allow-partial keeps the frames that decode)")
            rep.warning = msg + "; kept them (--allow-partial)"
        if not results:
            raise ValueError(f"{s.videos[0]} gave no frames")
        paths = self._output_paths(name)
        paths["jsonl"].parent.mkdir(parents=True, exist_ok=True)
        body, cameras = _frame_cameras(s)
        smooth = None
        if self.smooth is not None:
            from ..app.smoothing import PoseFilter

            smooth = PoseFilter(**self.smooth)
        rec = Recorder(body=body, fps=s.fps, jsonl=paths["jsonl"], csv_path=paths["csv"], bvh=paths["bvh"])
        try:
            for i, r in enumerate(results):
                if smooth is not None:
                    r = smooth(r, i / s.fps, body, cameras)
                rec.write(r, time=i / s.fps)
            rec.close()
        except BaseException:
            rec.close(commit=False)
            raise
        self._marker(name).parent.mkdir(parents=True, exist_ok=True)
        self._marker(name).write_text("")
        rep.status, rep.frames, rep.outputs = "done", len(results), paths
        self.log(f"session {name!r}: {len(results)} frames -> {paths['jsonl'].parent}")

    def _report(self, seconds: float) -> dict:
        reps = list(self.reports.values())
        computed_frames = sum(r.frames for r in reps if r.status == "done")
        return {
            "seconds": seconds,
            "workers_lost": self.workers_lost,
            "frames": sum(r.frames for r in reps),
            "frames_per_second": computed_frames / seconds if seconds > 0 else None,
            "sessions": [
                {
                    "name": r.name,
                    "status": r.status,
                    "frames": r.frames,
                    "chunks": r.chunks,
                    "computed": r.computed,
                    "reused": r.reused,
                    "fixups": r.fixups,
                    "retried": r.retried,
                    "error": r.error,
                    "warning": r.warning,
                    "outputs": {k: str(v) for k, v in r.outputs.items()},
                }
                for r in reps
            ],
        }

    def _write_report(self, report: dict) -> None:
        from .._files import write_text_atomic

        self.out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.out / "batch-report.json", json.dumps(report, indent=2) + "\n")


def _next_task(queue: deque, libraries: dict, reports: dict):
    """The first task that can run now: a chunk or fix-up of a session whose libraries are ready, or a prepare."""
    for task in list(queue):
        if reports[task.session].status == "failed":
            queue.remove(task)
            continue
        if task.kind == "prepare" or task.session in libraries:
            queue.remove(task)
            return task
    return None


def _frame_cameras(s: Session):
    """The body and the camera (one view) or cameras of a session's frames as given (as ``run`` smooths with)."""
    from ..app.video import read_image
    from ..camera.camera import Camera
    from ..model.body import BodyModel

    cams = []
    for cam_path, bg_path in zip(s.cameras, s.backgrounds):
        cam = Camera.load(cam_path)
        if cam.image_size is None:
            bg = read_image(bg_path)
            cam = Camera(cam.C, image_size=(bg.shape[1], bg.shape[0]), distortion=cam.distortion)
        cams.append(cam)
    return BodyModel.load(s.body), cams[0] if len(cams) == 1 else cams


def _cause(exc: BaseException) -> str:
    """The one-line message of what a Ray task raised."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:500]


def _start_ray(address: str | None, workers: int | None) -> bool:
    """Connect to the cluster at ``address``, or start a local Ray; True if this call started it."""
    import os

    import ray

    if ray.is_initialized():
        return False
    common = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
    if address:
        try:
            ray.init(address=address, **common)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ValueError(
                f"cannot join the Ray cluster at {address}: {' '.join(str(exc).split())} (start it with "
                "`ray start --head`; see docs/batch.md)"
            ) from None
        return True
    cpus = max(int(workers or 0), os.cpu_count() or 1)
    ray.init(num_cpus=cpus, object_store_memory=256 * 1024 * 1024, **common)
    return True
