"""Frame capture for the live server: a thread that always holds the newest frame.

Sources: a camera index (``0``), a device path (``/dev/video0``), a video
file (looped or not), a stream URL that OpenCV opens (``rtsp://``,
``http://``), or ``synthetic``: the scene renderer playing the bundled
held-out motion-capture clip in real time.

The capture thread reads as fast as the source delivers and keeps only the
newest frame; the consumer takes it with :meth:`CaptureThread.latest`, so a
slow consumer drops stale frames instead of building a queue (no latency
creep). A source that fails or returns empty frames is reopened with
exponential backoff while the thread keeps running; :attr:`state` says what
it is doing.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = ["CaptureThread", "open_source", "SyntheticSource", "FrameSlot"]


class SyntheticSource:
    """The scene renderer playing held-out motion capture at ``fps``, looping."""

    def __init__(self, size=(640, 480), fps: float = 30.0, seed: int = 0) -> None:
        from importlib import resources

        from .body import BodyModel
        from .mocap import read_bvh, retarget
        from .scene import SceneRenderer, default_camera

        self.camera = default_camera(size)
        self.body = BodyModel()
        with resources.as_file(resources.files("armpose_gpu").joinpath("data/demo_heldout.bvh")) as clip:
            self.poses = retarget(read_bvh(clip))
        self.scene = SceneRenderer(self.camera, self.body, noise_sigma=2.0, seed=seed)
        self.fps = fps
        self.index = 0
        self._next = time.perf_counter()
        self.truth = None

    @property
    def background(self) -> np.ndarray:
        return self.scene.background

    def read(self):
        now = time.perf_counter()
        if now < self._next:
            time.sleep(self._next - now)
        self._next = max(self._next + 1.0 / self.fps, time.perf_counter() - 1.0)
        fr = self.scene.render(self.poses[self.index % len(self.poses)], index=self.index)
        self.index += 1
        self.truth = fr
        return True, fr.frame

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def release(self) -> None:
        pass


class _OpenCvSource:
    """cv2.VideoCapture, rewinding a video file at its end when looping."""

    def __init__(self, spec: str, loop: bool) -> None:
        self.cap = cv2.VideoCapture(int(spec) if spec.isdigit() else spec)
        self.loop = loop and Path(spec).is_file()  # files loop (when asked); cameras and streams do not

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return self.cap.isOpened()

    def read(self):
        ok, frame = self.cap.read()
        if (not ok or frame is None) and self.loop:
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self.cap.read()
        return ok, frame

    def release(self) -> None:
        self.cap.release()


def open_source(spec: str, *, loop: bool = True):
    """An object with OpenCV's ``read`` / ``isOpened`` / ``release`` for ``spec``."""
    if spec == "synthetic":
        return SyntheticSource()
    return _OpenCvSource(spec, loop)


@dataclass
class FrameSlot:
    frame: np.ndarray | None = None
    index: int = -1
    time: float = 0.0


class CaptureThread:
    """Reads ``source`` in its own thread; :meth:`latest` returns the newest frame not yet taken."""

    def __init__(self, spec: str, *, loop: bool = True, opener=open_source, max_backoff: float = 8.0) -> None:
        self.spec = spec
        self.loop = loop
        self._opener = opener
        self.max_backoff = max_backoff
        self._slot = FrameSlot()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._taken = -1
        self.frames_read = 0
        self.frames_dropped = 0
        self.reconnects = 0
        self.state = "starting"
        self.error: str | None = None
        self.source = None
        self._thread = threading.Thread(target=self._run, name="armpose-capture", daemon=True)

    def start(self) -> "CaptureThread":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=5)

    def _open(self):
        src = self._opener(self.spec, loop=self.loop)
        if not src.isOpened():
            raise OSError(f"cannot open source {self.spec!r}")
        return src

    def _run(self) -> None:
        first = min(0.25, self.max_backoff)
        backoff = first
        while not self._stop.is_set():
            try:
                if self.source is None:
                    self.source = self._open()
                    self.state = "ok"
                    self.error = None
                ok, frame = self.source.read()
                if not ok or frame is None or frame.size == 0:
                    raise OSError("the source returned no frame")
                backoff = first
                with self._cond:
                    if self._slot.index > self._taken:
                        self.frames_dropped += 1  # never taken: replaced by a newer one
                    self.frames_read += 1
                    self._slot = FrameSlot(frame, self._slot.index + 1, time.time())
                    self._cond.notify_all()
            except Exception as exc:  # a camera unplugged, a stream cut: retry with backoff
                self.error = str(exc)
                self.reconnects += 1
                self.state = f"reconnecting in {backoff:.2f} s ({exc})"
                if self.source is not None:
                    try:
                        self.source.release()
                    except Exception:
                        pass
                    self.source = None
                self._stop.wait(backoff)
                backoff = min(backoff * 2, self.max_backoff)
        self.state = "stopped"

    def latest(self, timeout: float = 1.0) -> FrameSlot | None:
        """The newest frame not yet taken, waiting up to ``timeout`` s; None if none came."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._slot.index <= self._taken and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            if self._slot.index <= self._taken:
                return None
            self._taken = self._slot.index
            return self._slot

    def median_background(self, n: int = 15, timeout: float = 30.0) -> np.ndarray:
        """The median of the next ``n`` frames (the subject out of view)."""
        frames = []
        end = time.monotonic() + timeout
        while len(frames) < n and time.monotonic() < end:
            s = self.latest(timeout=1.0)
            if s is not None:
                frames.append(s.frame)
        if not frames:
            raise OSError(f"no frames from {self.spec!r} to make a background of")
        return np.median(np.stack(frames), axis=0).astype(np.uint8)
