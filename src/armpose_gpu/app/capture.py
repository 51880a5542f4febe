"""Frame capture for the live server: a thread that always holds the newest frame.

Sources: a camera index (``0``), a device path (``/dev/video0``), a video
file (looped or not), a stream URL that OpenCV opens (``rtsp://``,
``http://``), or ``synthetic``: the bundled held-out motion-capture clip,
rendered once by the scene renderer (cached on disk next to the template
libraries) and then played in real time, looping.

Several cameras: one capture thread per source, and a :class:`CaptureSet`
that pairs their frames by capture time (:meth:`CaptureSet.latest`); the
synthetic views of a rig (:func:`synthetic_views`) play one loop each, rendered
from the same poses, on one clock.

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

__all__ = [
    "CaptureThread",
    "CaptureSet",
    "FrameSet",
    "open_source",
    "SyntheticSource",
    "SyncClock",
    "synthetic_views",
    "FrameSlot",
    "load_or_render_loop",
    "synthetic_loop_key",
]


SYNTH_FORMAT = 1  # bump when the cached loop's layout or the way it is rendered changes
# the modules whose code decides the rendered pixels: their source is part of the cache key
_RENDERER_MODULES = (
    "eval.scene",
    "model.solids",
    "model.pose",
    "model.body",
    "camera.camera",
    "model.quaternion",
    "reference.silhouette",
)


def _renderer_digest() -> str:
    import hashlib
    import importlib

    h = hashlib.sha256()
    for name in _RENDERER_MODULES:
        mod = importlib.import_module(f"armpose_gpu.{name}")
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()


def synthetic_loop_key(camera, body, poses: np.ndarray, *, seed: int, noise_sigma: float) -> str:
    """Hash of everything that changes the synthetic loop's frames and truth."""
    import hashlib
    import json

    h = hashlib.sha256()
    h.update(np.round(camera.C / np.linalg.norm(camera.C), 12).astype("<f8").tobytes())
    h.update(np.ascontiguousarray(poses, dtype="<f8").tobytes())
    h.update(
        json.dumps(
            {
                "format": SYNTH_FORMAT,
                "image_size": list(camera.image_size),
                "body": body.to_dict(),
                "seed": int(seed),
                "noise_sigma": float(noise_sigma),
                "renderer": _renderer_digest(),
            },
            sort_keys=True,
        ).encode()
    )
    return h.hexdigest()[:32]


_LOOP_ARRAYS = ("frames", "poses", "joints3d", "joints2d", "labels", "background")


def _render_loop(camera, body, poses: np.ndarray, *, seed: int, noise_sigma: float, progress=None) -> dict:
    from ..eval.scene import SceneRenderer

    scene = SceneRenderer(camera, body, noise_sigma=noise_sigma, seed=seed)
    w, h = camera.image_size
    n = len(poses)
    out = {
        "frames": np.empty((n, h, w, 3), np.uint8),
        "poses": np.empty((n, 10)),
        "joints3d": np.empty((n, 2, 4, 3)),
        "joints2d": np.empty((n, 2, 4, 2)),
        "labels": np.empty((n, h, w), np.uint8),
        "background": scene.background,
    }
    for i in range(n):
        fr = scene.render(poses[i], index=i)
        out["frames"][i], out["poses"][i], out["labels"][i] = fr.frame, fr.pose, fr.labels
        out["joints3d"][i], out["joints2d"][i] = fr.joints3d, fr.joints2d
        if progress is not None:
            progress(i + 1, n)
    return out


def load_or_render_loop(
    camera, body, poses: np.ndarray, *, seed: int = 0, noise_sigma: float = 2.0, cache_dir=None, progress=None
) -> tuple[dict, Path, bool]:
    """The synthetic loop's frames and truth, rendered once and cached (like the template library).

    Returns (arrays, path, rendered). The file is ``synthetic-<key>.npz`` in ``cache_dir`` (default: the
    template library's cache, ``$ARMPOSE_GPU_CACHE`` or ``~/.cache/armpose-gpu``), written to a temporary
    name and renamed; a missing, stale or corrupt file is rendered again.
    """
    from ..templates.library import default_cache_dir

    key = synthetic_loop_key(camera, body, poses, seed=seed, noise_sigma=noise_sigma)
    path = Path(cache_dir or default_cache_dir()) / f"synthetic-{key}.npz"
    w, h = camera.image_size
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                stored = str(z["key"])
                arrays = {k: z[k] for k in _LOOP_ARRAYS}
            if stored == key and arrays["frames"].shape == (len(poses), h, w, 3):
                return arrays, path, False
        except Exception:  # zip / npy errors, a missing member: not a usable file, rendered again below
            pass
    arrays = _render_loop(camera, body, poses, seed=seed, noise_sigma=noise_sigma, progress=progress)
    from .outputs import OutputFile

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with OutputFile(path) as temp, open(temp, "wb") as f:
            np.savez_compressed(f, key=np.array(key), **arrays)
    except OSError:  # a read-only cache: play from memory, render again next time
        pass
    return arrays, path, True


class SyntheticSource:
    """The scene renderer's frames of held-out motion capture, played at ``fps``, looping.

    The loop (one pass of the bundled clip) is rendered once and cached on disk
    (:func:`load_or_render_loop`); playing it costs a copy per frame, so the
    matcher, not the renderer, sets the served frame rate. :attr:`truth` is the
    :class:`~armpose_gpu.eval.scene.SceneFrame` of the frame last read. ``n_frames``
    plays only the clip's first frames (tests); ``progress(done, total)`` is
    called while the loop is rendered.

    ``camera``: the view to render (default: ``default_camera(size)``, the one-camera scene).
    ``clock``: a :class:`SyncClock` shared by the views of a rig; each read then returns the
    frame due on that clock (frames a slow reader missed are skipped, as a camera's are), so
    that every view shows frame ``k`` at the same moment. Without it, every frame is played
    in turn, as always.
    """

    def __init__(
        self,
        size=(640, 480),
        fps: float = 30.0,
        seed: int = 0,
        *,
        noise_sigma: float = 2.0,
        cache_dir=None,
        progress=None,
        n_frames: int | None = None,
        camera=None,
        clock: SyncClock | None = None,
    ) -> None:
        from importlib import resources

        from ..camera import default_camera
        from ..model.body import BodyModel
        from ..poses.mocap import read_bvh, retarget

        self.camera = camera if camera is not None else default_camera(size)
        self.body = BodyModel()
        with resources.as_file(resources.files("armpose_gpu").joinpath("data/demo_heldout.bvh")) as clip:
            poses = np.asarray(retarget(read_bvh(clip)), dtype=np.float64)
        if n_frames is not None:
            if n_frames < 1:
                raise ValueError(f"n_frames must be at least 1, got {n_frames}")
            poses = poses[:n_frames]
        self.loop, self.cache_path, self.rendered = load_or_render_loop(
            self.camera, self.body, poses, seed=seed, noise_sigma=noise_sigma, cache_dir=cache_dir, progress=progress
        )
        self.poses = self.loop["poses"]
        self.fps = fps
        self.clock = clock
        self.index = 0
        self._next = time.perf_counter()
        self.truth = None

    @property
    def background(self) -> np.ndarray:
        return self.loop["background"]

    def __len__(self) -> int:
        return len(self.poses)

    def read(self):
        from ..eval.scene import SceneFrame

        now = time.perf_counter()
        if self.clock is not None:  # the frame due on the rig's clock: every view plays frame k at one moment
            t0 = self.clock.start()
            due = int((now - t0) * self.fps)
            if due < self.index:
                time.sleep(max(0.0, t0 + self.index / self.fps - now))
            else:
                self.index = due
        else:
            if now < self._next:
                time.sleep(self._next - now)
            self._next = max(self._next + 1.0 / self.fps, time.perf_counter() - 1.0)
        k = self.index % len(self.poses)
        lp = self.loop
        frame = lp["frames"][k].copy()  # the consumer may keep or draw on it; the loop stays intact
        self.truth = SceneFrame(
            frame=frame,
            pose=lp["poses"][k],
            joints3d=lp["joints3d"][k],
            joints2d=lp["joints2d"][k],
            labels=lp["labels"][k],
            index=self.index,
        )
        self.index += 1
        return True, frame

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def release(self) -> None:
        pass


class SyncClock:
    """The start time shared by the synthetic views of a rig: set by the first read of any of them."""

    def __init__(self) -> None:
        self._t0: float | None = None
        self._lock = threading.Lock()

    def start(self) -> float:
        with self._lock:
            if self._t0 is None:
                self._t0 = time.perf_counter()
            return self._t0


def synthetic_views(
    cameras, *, fps: float = 30.0, seed: int = 0, noise_sigma: float = 2.0, cache_dir=None, progress=None, n_frames=None
) -> list[SyntheticSource]:
    """One :class:`SyntheticSource` per camera of a rig, the same poses rendered in each (each loop cached
    on its own), on one :class:`SyncClock`. View ``v`` is seeded as
    :class:`~armpose_gpu.eval.multiview.MultiViewScene` seeds it (view 0 with ``seed``: the one-camera loop)."""
    from ..eval.multiview import view_seed

    clock = SyncClock()
    return [
        SyntheticSource(
            camera.image_size,
            fps,
            view_seed(seed, v),
            noise_sigma=noise_sigma,
            cache_dir=cache_dir,
            progress=progress,
            n_frames=n_frames,
            camera=camera,
            clock=clock,
        )
        for v, camera in enumerate(cameras)
    ]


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


#: frames each capture thread keeps for pairing by capture time (several cameras)
HISTORY = 8


class CaptureThread:
    """Reads ``source`` in its own thread; :meth:`latest` returns the newest frame not yet taken.

    It also keeps the last :data:`HISTORY` frames (:attr:`history`), from which a :class:`CaptureSet`
    pairs the frames of several sources; ``cond``: a condition shared with the set (notified at every
    frame).
    """

    def __init__(
        self, spec: str, *, loop: bool = True, opener=open_source, max_backoff: float = 8.0, cond=None
    ) -> None:
        from collections import deque

        self.spec = spec
        self.loop = loop
        self._opener = opener
        self.max_backoff = max_backoff
        self._slot = FrameSlot()
        self.history: deque = deque(maxlen=HISTORY)
        self._cond = cond if cond is not None else threading.Condition()
        self._stop = threading.Event()
        self._taken = -1
        self.frames_read = 0
        self.frames_dropped = 0
        self.reconnects = 0
        self.state = "starting"
        self.error: str | None = None
        self.source = None
        self._thread = threading.Thread(target=self._run, name="armpose-capture", daemon=True)

    def start(self) -> CaptureThread:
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
                    self.history.append(self._slot)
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


@dataclass
class FrameSet:
    """One frame per source, paired by capture time: what :meth:`CaptureSet.latest` returns.

    ``frame`` is the list of frames (what ``Matcher.match_frame`` takes with several cameras);
    ``index`` and ``time`` are view 0's, ``indices`` and ``times`` every view's; ``skew_ms`` the
    set's spread of capture times (the latest minus the earliest, milliseconds).
    """

    frame: list
    index: int
    time: float
    indices: list
    times: list
    skew_ms: float


class CaptureSet:
    """Several sources, one :class:`CaptureThread` each; :meth:`latest` pairs their frames by capture time.

    A set is made when every source has a frame not yet taken. Its reference moment is the newest one
    every source has reached (the earliest of the sources' newest frames); each source gives, among its
    untaken frames in :attr:`CaptureThread.history`, the one nearest it. Taking every source's newest frame
    instead would leave up to a whole frame period between unsynchronised cameras; this leaves at most
    half of one, for at most one frame period of latency. The skew of the last ``window`` sets taken is
    kept (:meth:`skew`).
    """

    def __init__(self, captures, *, window: int = 120) -> None:
        from collections import deque

        self._cond = threading.Condition()
        self.captures = list(captures)
        if len(self.captures) < 2:
            raise ValueError("a CaptureSet pairs two or more sources")
        for c in self.captures:
            c._cond = self._cond  # one condition: any source's new frame wakes the consumer
        self._taken = [-1] * len(self.captures)
        self._used = [0] * len(self.captures)
        self._skews: deque = deque(maxlen=window)
        self._stop = threading.Event()

    @classmethod
    def of(cls, specs, *, loop: bool = True, openers=None, max_backoff: float = 8.0, window: int = 120):
        """A set of capture threads for ``specs``; ``openers[v]`` (optional) opens source ``v``."""
        caps = [
            CaptureThread(
                spec, loop=loop, opener=open_source if openers is None else openers[v], max_backoff=max_backoff
            )
            for v, spec in enumerate(specs)
        ]
        return cls(caps, window=window)

    @property
    def views(self) -> int:
        return len(self.captures)

    @property
    def spec(self) -> str:
        return " + ".join(c.spec for c in self.captures)

    # -- what the server reports: the sums, and per view ----------------------------------------------------------
    @property
    def frames_read(self) -> int:
        return sum(c.frames_read for c in self.captures)

    @property
    def frames_dropped(self) -> int:
        """Frames read but never in a set (replaced by newer ones, or not the nearest in time)."""
        return sum(self.dropped(v) for v in range(len(self.captures)))

    def dropped(self, view: int) -> int:
        return max(0, self._taken[view] + 1 - self._used[view])

    @property
    def reconnects(self) -> int:
        return sum(c.reconnects for c in self.captures)

    @property
    def state(self) -> str:
        for v, c in enumerate(self.captures):
            if c.state != "ok":
                return f"view {v} ({c.spec}): {c.state}"
        return "ok"

    @property
    def error(self) -> str | None:
        for v, c in enumerate(self.captures):
            if c.error:
                return f"view {v} ({c.spec}): {c.error}"
        return None

    def skew(self) -> dict:
        """The capture-time skew of the sets taken lately, milliseconds: last, median and max over the window."""
        s = list(self._skews)
        if not s:
            return {"last": None, "median": None, "max": None, "sets": 0}
        return {
            "last": round(s[-1], 2),
            "median": round(float(np.median(s)), 2),
            "max": round(max(s), 2),
            "sets": len(s),
        }

    def per_view(self) -> list[dict]:
        return [
            {
                "source": c.spec,
                "state": c.state,
                "frames_read": c.frames_read,
                "frames_dropped": self.dropped(v),
                "reconnects": c.reconnects,
            }
            for v, c in enumerate(self.captures)
        ]

    # -- threads ----------------------------------------------------------------------------------------------------
    def start(self) -> CaptureSet:
        for c in self.captures:
            c.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for c in self.captures:
            c.stop()

    def _pair(self) -> FrameSet | None:
        """The set of frames nearest the newest moment every source has reached (under the condition's lock)."""
        fresh = []
        for c, taken in zip(self.captures, self._taken):
            untaken = [s for s in c.history if s.index > taken]
            if not untaken:
                return None
            fresh.append(untaken)
        ref = min(f[-1].time for f in fresh)
        chosen = [min(f, key=lambda s: abs(s.time - ref)) for f in fresh]
        for v, s in enumerate(chosen):
            self._taken[v] = s.index
            self._used[v] += 1
        times = [s.time for s in chosen]
        skew = (max(times) - min(times)) * 1000.0
        self._skews.append(skew)
        return FrameSet(
            frame=[s.frame for s in chosen],
            index=chosen[0].index,
            time=chosen[0].time,
            indices=[s.index for s in chosen],
            times=times,
            skew_ms=skew,
        )

    def latest(self, timeout: float = 1.0) -> FrameSet | None:
        """The next set of frames, one per source, paired by capture time, waiting up to ``timeout`` s for
        every source to have a new frame; None if they did not."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._stop.is_set():
                got = self._pair()
                if got is not None:
                    return got
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
        return None

    def median_background(self, n: int = 15, timeout: float = 30.0) -> list[np.ndarray]:
        """Per source the median of the next ``n`` sets' frames (the subject out of view)."""
        sets = []
        end = time.monotonic() + timeout
        while len(sets) < n and time.monotonic() < end:
            s = self.latest(timeout=1.0)
            if s is not None:
                sets.append(s.frame)
        if not sets:
            raise OSError(f"no frames from {self.spec!r} to make a background of")
        return [np.median(np.stack([s[v] for s in sets]), axis=0).astype(np.uint8) for v in range(len(self.captures))]
