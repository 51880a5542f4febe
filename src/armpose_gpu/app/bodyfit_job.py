"""`serve`'s body fit: record the guided sequence from the live source, fit, rebuild, switch.

``POST /fit-body`` starts a :class:`BodyFitJob` in a thread of its own while the
matcher goes on serving with the old body:

1. **recording**: every new frame of the source for ``seconds`` (the subject
   moves through the guided sequence of docs/body-fit.md);
2. **fitting**: :class:`~armpose_gpu.bodyfit.BodyFitter` from the body being
   served, against the server's background;
3. **building**: a matcher of the fitted body (its template library built,
   or loaded from the cache);
4. **done**: the new matcher replaces the old one between two frames; a GPU
   reset from then on makes a matcher of the fitted body.

A refused fit (too little motion, no background) ends **failed** with the
fit's message; the old body keeps serving. ``GET /fit-body`` reports the
state, its progress and, when done, the report; ``GET /fit-body/body.json``
downloads the fitted body.
"""

from __future__ import annotations

import threading
import time

__all__ = ["BodyFitJob", "FIT_SECONDS"]

FIT_SECONDS = 6.0  # the guided sequence takes about 5 s


class BodyFitJob:
    """One body fit of a running server; ``make_matcher(body, progress)`` makes a serving matcher."""

    def __init__(self, state, make_matcher, fitter_options: dict | None = None) -> None:
        self.state = state
        self.make_matcher = make_matcher
        self.fitter_options = dict(fitter_options or {})
        self.phase = "idle"
        self.progress = 0.0
        self.message = "not started: POST /fit-body, then move through the guided sequence (docs/body-fit.md)"
        self.report = None
        self.body = None
        self.frames = 0
        self.started = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def to_dict(self) -> dict:
        out = {
            "state": self.phase,
            "progress": round(self.progress, 3),
            "message": self.message,
            "frames": self.frames,
        }
        if self.report is not None:
            out["report"] = self.report.to_dict()
            out["table"] = self.report.table()
        return out

    def start(self, seconds: float = FIT_SECONDS) -> None:
        """Start recording now; ValueError when a fit is running or there is no background yet."""
        with self._lock:
            if self.running:
                raise ValueError(f"a body fit is already {self.phase}; wait for it (GET /fit-body)")
            if self.state.background is None:
                raise ValueError("no background yet: POST /background with the subject out of view first")
            self.phase, self.progress, self.report, self.frames = "recording", 0.0, None, 0
            self.message = f"recording {seconds:g} s: move through the guided sequence now"
            self.started = time.time()
            self._thread = threading.Thread(target=self._run, args=(float(seconds),), name="body-fit", daemon=True)
            self._thread.start()

    def _set(self, phase: str, progress: float, message: str) -> None:
        self.phase, self.progress, self.message = phase, progress, message

    def _run(self, seconds: float) -> None:
        from ..bodyfit import BodyFitter

        state = self.state
        try:
            frames = self._record(seconds)
            if state.stop.is_set():
                self._set("failed", 0.0, "the server stopped")
                return
            self._set("fitting", 0.0, f"fitting the body to {len(frames)} frames")

            def fit_progress(stage, done, total):
                share = 0.5 if stage == "matching" else 0.5
                base = 0.0 if stage == "matching" else 0.5
                self.progress = base + share * done / max(total, 1)

            matcher = state.matcher
            initial = matcher.body
            cameras = matcher.cameras if matcher.multiview else matcher.camera
            fitter = BodyFitter(cameras, state.background, initial, progress=fit_progress, **self.fitter_options)
            report = fitter.fit(frames)
            del frames
            self.report = report
            self._set("building", 0.0, "building the fitted body's template library; the old body serves meanwhile")

            def build_progress(done, total):
                self.progress = done / max(total, 1)

            new = self.make_matcher(report.body, build_progress)
            new.set_background(state.background)
            with state.lock:
                state.matcher = new
                state.matcher_factory = lambda: self.make_matcher(report.body, None)
            self.body = report.body
            self._set("done", 1.0, f"serving the fitted body ({report.seconds['total']:.1f} s to fit)")
        except ValueError as exc:  # refused: too little motion, a frame of another size...
            self._set("failed", 0.0, str(exc))
        except Exception as exc:  # the old body goes on serving
            self._set("failed", 0.0, f"{type(exc).__name__}: {exc}")

    def _record(self, seconds: float) -> list:
        """Every frame (or per-view list) the matching thread takes from the source for ``seconds``: the
        job taps its frames rather than taking them from the source itself, which would halve both."""
        state = self.state
        frames = []

        def tap(slot) -> None:
            frames.append(slot.frame)
            self.frames = len(frames)

        start = time.perf_counter()
        state.frame_tap = tap
        try:
            while not state.stop.is_set():
                elapsed = time.perf_counter() - start
                if elapsed >= seconds:
                    break
                self.progress = elapsed / seconds
                state.stop.wait(min(0.05, seconds - elapsed))
        finally:
            state.frame_tap = None
        return list(frames)
