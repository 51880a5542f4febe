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
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .chunks import ChunkStore, join, plan_chunks
from .manifest import Session

__all__ = ["BatchJob", "SessionReport", "OUTPUT_FILES"]

OUTPUT_FILES = {"jsonl": "poses.jsonl", "csv": "angles.csv", "bvh": "arms.bvh"}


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
    fixup_frames: int = 0  # frames the fix-ups matched again
    error: str | None = None
    warning: str | None = None
    outputs: dict = field(default_factory=dict)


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
        warmup: int = 30,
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
        # the records depend on the matching alone (where libraries live does not matter); the writing's
        # options (smoothing, --allow-partial) are the written marker's
        key_options = {k: v for k, v in self.options.items() if k != "cache_dir"}
        self.keys = {s.name: ChunkStore.key(s.digest(), key_options, self.chunk_frames, self.warmup) for s in sessions}
        self.written_as = json.dumps({"smooth": smooth, "allow_partial": bool(allow_partial)}, sort_keys=True)
        self.plans = {s.name: plan_chunks(s.name, s.frame_count, self.chunk_frames, self.warmup) for s in sessions}
        self.reports = {s.name: SessionReport(s.name, chunks=len(self.plans[s.name])) for s in sessions}
        self.records: dict = {}
        self.workers_lost = 0
        self.frames_matched = 0  # by this run's chunks and fix-ups
        self.timings: dict = {}  # seconds: ray_start_s, first_prepare_done_s, the workers' setup_s and match_s
        self._t0 = time.perf_counter()

    # -- the job --------------------------------------------------------------------------------------------------
    def run(self, *, workers: int | None = None, address: str | None = None) -> dict:
        """Run every session not yet written; returns the report (also written to OUT/batch-report.json)."""
        from .dispatch import Dispatcher

        self._t0 = time.perf_counter()
        self.records = {n: [self.store.load(self.keys[n], c) for c in plan] for n, plan in self.plans.items()}
        todo = []
        for name, recs in self.records.items():
            rep = self.reports[name]
            rep.reused = sum(r is not None for r in recs)
            if self._written(name) and join(recs)[0] == len(recs):
                rep.status, rep.frames = "done before", len(self._results(recs))
                rep.outputs = self._output_paths(name)
                continue
            todo.append(name)
        for name in todo:  # sessions whose chunks all join up already: only the writing is left
            if join(self.records[name])[0] == len(self.records[name]):
                self.advance(name, None)
        pending = [n for n in todo if self.reports[n].status == "pending"]
        if pending:
            Dispatcher(self, pending).run(workers, address)
        for name in pending:  # the safety net: a session the tasks left unfinished says so
            if self.reports[name].status == "pending":
                self.fail(name, "not finished: the tasks it waited for failed (see the other sessions' errors)")
        report = self._report(time.perf_counter() - self._t0)
        self._write_report(report)
        return report

    def store_record(self, name: str, index: int, rec) -> None:
        self.store.save(self.keys[name], rec)
        self.records[name][index] = rec

    def advance(self, name: str, dispatcher) -> None:
        """Join the session's chunks as far as they go: a fix-up or a re-read where one does not join, the
        outputs when all do."""
        rep = self.reports[name]
        if rep.status != "pending":
            return
        recs = self.records[name]
        settled, state, action = join(recs)
        if settled < len(recs):
            if action == "reread" and recs[settled].exact:
                self.fail(
                    name,
                    f"chunk {settled} (frames {recs[settled].chunk.start}..) reads differently from the videos' "
                    "start than the chunk before it, or ends before a later chunk's frames: the decoder is not "
                    "deterministic on these files",
                )
            elif action is not None and dispatcher is not None:
                dispatcher.enqueue_join(name, settled, state, action)
            return
        adapters = sorted({r.meta.get("adapter") for r in recs if r is not None and r.meta.get("adapter")})
        if len(adapters) > 1:
            rep.warning = (
                f"its chunks were matched on {len(adapters)} different adapters ({'; '.join(adapters)}): the "
                "results are those of no single machine's run"
            )
        try:
            self._write(name, recs)
        except (OSError, ValueError) as exc:
            self.fail(name, " ".join(str(exc).split()))

    def fail(self, name: str, error: str) -> None:
        rep = self.reports[name]
        if rep.status != "failed":
            rep.status, rep.error = "failed", error
            self.log(f"session {name!r} failed: {error}")

    # -- outputs ----------------------------------------------------------------------------------------------------
    @staticmethod
    def _results(recs: list) -> list:
        results = []
        for rec in recs:
            results.extend(rec.results)
            if rec.ended:
                break
        return results

    def _output_paths(self, name: str) -> dict:
        return {k: self.out / name / f for k, f in OUTPUT_FILES.items()}

    def _marker(self, name: str) -> Path:
        return self.store.root / name / self.keys[name] / "written"

    def _written(self, name: str) -> bool:
        """The session's outputs are there, written from these records with these writing options."""
        try:
            same = self._marker(name).read_text() == self.written_as
        except OSError:
            return False
        return same and all(p.exists() for p in self._output_paths(name).values())

    def _write(self, name: str, recs: list) -> None:
        """The session's results in frame order, written as ``run`` writes them (each file atomically)."""
        from ..app.exports import Recorder

        s: Session = self.sessions[name]
        results = self._results(recs)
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
        self._marker(name).write_text(self.written_as)
        rep.status, rep.frames, rep.outputs = "done", len(results), paths
        self.log(f"session {name!r}: {len(results)} frames -> {paths['jsonl'].parent}")

    def _report(self, seconds: float) -> dict:
        reps = list(self.reports.values())
        matched = self.frames_matched
        return {
            "seconds": seconds,
            "workers_lost": self.workers_lost,
            "timings": self.timings,
            "frames": sum(r.frames for r in reps),
            "frames_matched": matched,
            "frames_per_second": matched / seconds if seconds > 0 and matched else None,
            "sessions": [{**asdict(r), "outputs": {k: str(v) for k, v in r.outputs.items()}} for r in reps],
        }

    def _write_report(self, report: dict) -> None:
        from .._files import write_text_atomic

        self.out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.out / "batch-report.json", json.dumps(report, indent=2) + "\n")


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
