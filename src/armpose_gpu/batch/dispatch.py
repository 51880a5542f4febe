"""The tasks of a batch job on Ray workers: one task per worker at a time, handed out by the driver.

Tasks, in the order they are taken: the fix-ups and re-reads that join a
session's chunks (they hold its outputs back), a session's chunks once its
template libraries are ready, and the preparation of the libraries, one per
group of sessions that share cameras, body, pose set and options (so that two
workers never build the same library). A worker that dies is replaced and its
task given to the next free worker; a task that raises is tried again
``retries`` times, then its session fails and the others go on.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from .chunks import splice
from .worker import ChunkWorker, session_spec

__all__ = ["Dispatcher", "LOST_LIMIT"]

LOST_LIMIT = 3  # a task whose worker dies this many times fails (it may be what kills them)


@dataclass
class _Task:
    kind: str  # prepare, chunk, fixup
    session: str
    index: int = 0
    entry: object = None
    exact: bool = False  # read the videos from their start (a re-read)
    attempts: int = 0
    lost: int = 0

    def describe(self) -> str:
        return "preparing its template libraries" if self.kind == "prepare" else f"{self.kind} {self.index}"


class Dispatcher:
    """Runs ``job``'s tasks for the sessions ``names`` on Ray workers (see the module's docstring)."""

    def __init__(self, job, names: list) -> None:
        self.job = job
        self.names = names
        self.specs = {n: session_spec(job.sessions[n], job.options) for n in names}
        self.group = {n: _library_group(job.sessions[n], job.options) for n in names}
        self.libraries: dict = {}  # library group -> (file names, [object ref])
        self.preparing: set = set()
        self.queue: deque = deque()
        self.joining: set = set()  # (session, chunk) with a fix-up or re-read queued or running
        self.total = sum(job.sessions[n].frame_count or 0 for n in names)
        self.done = sum(len(r.results) for n in names for r in job.records[n] if r is not None)

    def run(self, workers: int | None, address: str | None) -> None:
        import ray

        job = self.job
        t0 = time.perf_counter()
        started = _start_ray(address, workers)
        job.timings["ray_start_s"] = time.perf_counter() - t0
        try:
            n_workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            self.Actor = ray.remote(num_cpus=1, max_restarts=0)(ChunkWorker)
            actors = [self.Actor.remote() for _ in range(n_workers)]
            for n in self.names:
                if self.group[n] not in self.preparing:
                    self.preparing.add(self.group[n])
                    self.queue.append(_Task("prepare", n))
            for n in self.names:
                self.queue.extend(_Task("chunk", n, c) for c, rec in enumerate(job.records[n]) if rec is None)
            for n in self.names:  # chunks done by an earlier run that do not join up: their fix-ups first
                job.advance(n, self)
            self._loop(ray, actors)
        finally:
            if started:
                ray.shutdown()

    def _loop(self, ray, actors) -> None:
        job = self.job
        inflight: dict = {}  # object ref -> (worker slot, task)
        idle = list(range(len(actors)))
        while self.queue or inflight:
            while idle:
                task = self._next_task()
                if task is None:
                    break
                slot = idle.pop()
                inflight[self._submit(actors[slot], task)] = (slot, task)
            if not inflight:
                break
            ready, _ = ray.wait(list(inflight), num_returns=1)
            slot, task = inflight.pop(ready[0])
            idle.append(slot)
            try:
                value = ray.get(ready[0])
            except ray.exceptions.RayActorError as exc:
                job.workers_lost += 1
                actors[slot] = self.Actor.remote()  # a new worker in its place
                task.lost += 1
                if task.lost >= LOST_LIMIT:
                    job.fail(task.session, f"its worker died {task.lost} times {task.describe()}: {_cause(exc)}")
                else:
                    self.queue.appendleft(task)
                continue
            except Exception as exc:  # the task raised: try again, then give up on the session
                task.attempts += 1
                if task.attempts > job.retries:
                    job.fail(task.session, _cause(exc))
                else:
                    job.reports[task.session].retried += 1
                    self.queue.appendleft(task)
                continue
            self._finished(task, value)

    def enqueue_join(self, name: str, index: int, state, action: str) -> None:
        """Queue what joins chunk ``index`` to the one before it: a fix-up from ``state``, or a re-read."""
        if (name, index) in self.joining:
            return
        self.joining.add((name, index))
        if action == "fixup":
            self.queue.appendleft(_Task("fixup", name, index, state, exact=self.job.records[name][index].exact))
        else:
            self.queue.appendleft(_Task("chunk", name, index, exact=True))

    def _next_task(self):
        """The first task that can run now: one of a session whose libraries are ready, or a preparation."""
        for task in list(self.queue):
            if self.job.reports[task.session].status == "failed":
                self.queue.remove(task)
                continue
            if task.kind == "prepare" or self.group[task.session] in self.libraries:
                self.queue.remove(task)
                return task
        return None

    def _submit(self, actor, task: _Task):
        spec = self.specs[task.session]
        if task.kind == "prepare":
            return actor.prepare.remote(spec)
        libraries = self.libraries[self.group[task.session]]
        chunk = self.job.plans[task.session][task.index]
        if task.kind == "chunk":
            return actor.run_chunk.remote(spec, libraries, chunk, task.exact)
        speculative = self.job.records[task.session][task.index].states
        return actor.fixup.remote(spec, libraries, chunk, task.entry, speculative, task.exact)

    def _finished(self, task: _Task, value) -> None:
        import ray

        job, name = self.job, task.session
        rep = job.reports[name]
        if task.kind == "prepare":
            self.libraries[self.group[name]] = (sorted(value), [ray.put(value)])
            job.timings.setdefault("first_prepare_done_s", time.perf_counter() - job._t0)
            return
        if task.kind == "chunk":
            rec = value
            rep.computed += 1
            job.frames_matched += len(rec.results)
            for k in ("setup_s", "match_s"):
                job.timings[k] = job.timings.get(k, 0.0) + rec.meta.get(k, 0.0)
            if not task.exact:
                self._progress(len(rec.results))
        else:
            results, states = value
            try:
                rec = splice(job.records[name][task.index], results, states, task.entry)
            except ValueError as exc:
                job.fail(name, str(exc))
                return
            rep.fixups += 1
            rep.fixup_frames += len(results)
            job.frames_matched += len(results)
        self.joining.discard((name, task.index))
        job.store_record(name, task.index, rec)  # kept even if the session failed: a rerun uses it
        job.advance(name, self)

    def _progress(self, frames: int) -> None:
        self.done += frames
        if self.job.progress is not None and self.total:
            self.job.progress(min(self.done, self.total), self.total)


def _library_group(session, options: dict) -> str:
    """Sessions whose template libraries are the same files: their cameras, body, pose set and options."""
    h = hashlib.sha256(repr(sorted((k, repr(v)) for k, v in options.items())).encode())
    for p in [*session.cameras, session.body, *([session.poses] if session.poses else [])]:
        h.update(Path(p).read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _cause(exc: BaseException) -> str:
    """The one-line message of what a Ray task raised."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:500]


def _start_ray(address: str | None, workers: int | None) -> bool:
    """Connect to the cluster at ``address``, or start a local Ray; True if this call started it."""
    import ray

    if ray.is_initialized():
        return False
    common = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
    if address:
        _check_reachable(address)
    # a local start is tried twice (on a loaded machine its processes can miss their start-up deadline);
    # a failed try is shut down, so that no half-started Ray stays connected to this process
    for _ in range(1 if address else 2):
        try:
            if address:
                ray.init(address=address, **common)
            else:
                cpus = max(int(workers or 0), os.cpu_count() or 1)
                # "local": a new Ray of this job's own, never a cluster that `ray start` left on the machine
                ray.init(address="local", num_cpus=cpus, object_store_memory=256 * 1024 * 1024, **common)
            return True
        except (ConnectionError, RuntimeError, ValueError) as exc:
            ray.shutdown()
            error = exc
    where = f"join the Ray cluster at {address}" if address else "start a local Ray"
    hint = " (start it with `ray start --head`; see docs/batch.md)" if address else ""
    raise ValueError(f"cannot {where}: {' '.join(str(error).split())}{hint}") from None


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """A HOST:PORT address that nothing answers at is refused at once (Ray itself waits for it a long time);
    ``auto`` and ``ray://`` addresses are left to Ray."""
    import socket

    if address == "auto" or "://" in address or ":" not in address:
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            return
    except ValueError:
        raise ValueError(f"--address {address}: expected HOST:PORT (as `ray start --head` prints it) or auto") from None
    except OSError as exc:
        raise ValueError(
            f"cannot join the Ray cluster at {address}: nothing answers there ({exc.strerror or exc}); start it "
            "with `ray start --head` and pass the address it prints (see docs/batch.md)"
        ) from None
