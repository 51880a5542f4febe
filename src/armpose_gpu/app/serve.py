"""``armpose-gpu serve``: a live camera to arm poses, in a browser and over the network.

Threads and tasks:

* the capture thread (:mod:`armpose_gpu.app.capture`) holds the newest frame;
  with several cameras, one thread per source and a ``CaptureSet`` that pairs
  their frames by capture time (the skew is in ``/metrics`` and ``/health``);
* the matching thread takes it, runs ``match_frame``, records the exports,
  and hands the result (its JSON text, encoded once) to the event loop;
* the aiohttp event loop serves the page, the WebSocket stream, ``/health``
  and ``/metrics``. Every WebSocket client has its own small queue and sender
  task; a client whose queue is full or whose unsent bytes pile up beyond
  the kernel's buffers (it reads slower than the matcher produces), or that
  does not answer the heartbeat, is dropped, so no viewer can slow the
  matcher. The overlay image is drawn and JPEG-encoded on request, in a
  worker thread.

Bound to 127.0.0.1 unless told otherwise; :func:`bind_socket` takes the port
before anything else is prepared. With a token, everything but ``/health``
needs ``?token=...`` or ``Authorization: Bearer ...`` (the scheme in any case).
"""

from __future__ import annotations

import asyncio
import errno
import json
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ServerState", "run_server", "bind_socket", "make_app", "PAGE", "views_page"]

# Per WebSocket client; the environment variables override them (tests make them tiny, so that a
# client that stops reading is dropped after a few results, however slowly the matcher runs).
QUEUE_SIZE = 8  # results a client may fall behind before it is dropped (ARMPOSE_GPU_WS_QUEUE)
SEND_BUFFER = 32 * 1024  # bytes of kernel send buffer (ARMPOSE_GPU_WS_SNDBUF)
MAX_PENDING = (
    256 * 1024
)  # bytes the kernel did not take yet, held for the client, before it is dropped (ARMPOSE_GPU_WS_MAX_PENDING)


def _env_int(name: str, default: int, minimum: int = 1) -> int:
    import os

    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"${name} must be an integer, got {text!r}; unset it for the default {default}") from None
    if value < minimum:
        raise ValueError(f"${name} must be at least {minimum}, got {value}; unset it for the default {default}")
    return value


@dataclass
class ServerState:
    """What the matching thread shares with the web handlers."""

    matcher_factory: object
    capture: object
    recorder: object = None
    pose_filter: object = None
    token: str | None = None
    max_frames: int | None = None
    matcher: object = None
    background: np.ndarray | None = None
    latest: tuple | None = None  # (frame, result, text, segmentation)
    frames_processed: int = 0
    errors: int = 0
    gpu_resets: int = 0
    clients_dropped: int = 0
    last_error: str | None = None
    stage_ms: dict = field(default_factory=dict)
    fps_times: deque = field(default_factory=lambda: deque(maxlen=60))
    started: float = field(default_factory=time.time)
    loop: asyncio.AbstractEventLoop | None = None
    clients: set = field(default_factory=set)
    stop: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    status: str = "starting"
    # the last frame's scene: whether the arms could be told from the clothes (any view), and how well
    scene: dict = field(default_factory=dict)
    client_queue: int = field(default_factory=lambda: _env_int("ARMPOSE_GPU_WS_QUEUE", QUEUE_SIZE))
    send_buffer: int = field(default_factory=lambda: _env_int("ARMPOSE_GPU_WS_SNDBUF", SEND_BUFFER))
    max_pending: int = field(default_factory=lambda: _env_int("ARMPOSE_GPU_WS_MAX_PENDING", MAX_PENDING))
    # the body fit (app.bodyfit_job): the job, and while it records, a callable given every frame taken
    body_fit: object = None
    frame_tap: object = None
    # the page's recordings (app.recording_job.RecordingJob), besides serve --record-*'s recorder
    recording: object = None
    # the page's switches (GET/POST /settings): the One Euro filter's, and tracking (None: the matcher's own)
    smooth_cutoff: float = 1.0
    smooth_beta: float = 0.05
    track: bool | None = None

    @property
    def views(self) -> int:
        """How many cameras: a ``CaptureSet`` has several, a ``CaptureThread`` one."""
        return getattr(self.capture, "views", 1)

    @property
    def fps(self) -> float:
        t = self.fps_times
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) >= 2 and t[-1] > t[0] else 0.0

    # -- the matching thread ---------------------------------------------------------------------
    def set_background(self, frame: np.ndarray) -> None:
        with self.lock:
            self.background = frame
            if self.matcher is not None:
                self.matcher.set_background(frame)

    def _ensure_matcher(self) -> None:
        if self.matcher is None:
            self.matcher = self.matcher_factory()
            if self.background is not None:
                self.matcher.set_background(self.background)
        self._sync_track()  # a new matcher (GPU reset, body fit) keeps the page's switch

    def _sync_track(self) -> None:
        """The matcher tracks as the page's switch says (a switched matcher starts its tracking afresh)."""
        if self.track is not None and self.matcher is not None and self.matcher.track != self.track:
            self.matcher.track = self.track
            self.matcher.reset_tracking()

    # -- the page's switches ------------------------------------------------------------------------
    def settings(self) -> dict:
        """What GET /settings reports: smoothing on or off, its cut-off and speed coefficient, tracking."""
        filter_options = self.pose_filter.options if self.pose_filter is not None else {}
        track = self.track
        if track is None:
            track = bool(getattr(self.matcher, "track", True))
        return {
            "smoothing": self.pose_filter is not None,
            "smooth_cutoff": float(filter_options.get("min_cutoff", self.smooth_cutoff)),
            "smooth_beta": float(filter_options.get("beta", self.smooth_beta)),
            "track": track,
        }

    def apply_settings(self, given: dict) -> dict:
        """Change the switches named in ``given`` (smoothing, smooth_cutoff, smooth_beta, track) between two
        frames; ValueError, naming the field, for one that is unknown or out of range, and nothing changes."""
        from .smoothing import PoseFilter

        known = {"smoothing", "smooth_cutoff", "smooth_beta", "track"}
        unknown = sorted(set(given) - known)
        if unknown:
            raise ValueError(f"unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        now = self.settings()
        new = dict(now)
        for name in ("smoothing", "track"):
            if name in given:
                new[name] = _flag(name, given[name])
        for name, lo, hi in (("smooth_cutoff", 0.01, 30.0), ("smooth_beta", 0.0, 10.0)):
            if name in given:
                try:
                    value = float(given[name])
                except (TypeError, ValueError):
                    raise ValueError(f"{name} must be a number, got {given[name]!r}") from None
                if not lo <= value <= hi:  # NaN fails too
                    raise ValueError(f"{name} must be in {lo:g}..{hi:g}, got {given[name]!r}")
                new[name] = value
        with self.lock:
            self.smooth_cutoff, self.smooth_beta = new["smooth_cutoff"], new["smooth_beta"]
            if any(new[k] != now[k] for k in ("smoothing", "smooth_cutoff", "smooth_beta")):
                # a new filter: the old one's state was of other settings
                self.pose_filter = (
                    PoseFilter(min_cutoff=new["smooth_cutoff"], beta=new["smooth_beta"]) if new["smoothing"] else None
                )
            self.track = new["track"]
            self._sync_track()
        return self.settings()

    def run_matching(self) -> None:
        while not self.stop.is_set():
            slot = self.capture.latest(timeout=0.5)
            if slot is None:
                continue
            if self.background is None:
                self.status = "waiting for a background (POST /background with the subject out of view)"
                continue
            tap = self.frame_tap
            if tap is not None:
                tap(slot)
            try:
                with self.lock:
                    self._ensure_matcher()
                    result = self.matcher.match_frame(slot.frame)
                self.status = "ok"
            except ValueError as exc:  # bad frame (size changed...): reported, the server stays up
                self.errors += 1
                self.last_error = str(exc)
                self.status = f"error: {exc}"
                continue
            except Exception as exc:
                self.errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
                if type(exc).__module__.split(".")[0] == "wgpu":  # a lost GPU device: a new one, a new matcher
                    from ..gpu import reset_gpu

                    self.gpu_resets += 1
                    self.status = "recreating the GPU device"
                    reset_gpu()
                    self.matcher = None
                else:
                    self.status = f"error: {self.last_error}"
                    self.stop.wait(0.5)  # not a hot loop on a persistent fault
                continue
            several = self.views > 1
            cameras = self.matcher.frame_cameras if several else self.matcher.frame_camera
            if self.pose_filter is not None:
                result = self.pose_filter(result, slot.time, self.matcher.body, cameras)
            if several:
                seg = [v.last_segmentation for v in self.matcher.views]
                msg = {
                    "frame": slot.index,
                    "timestamp": slot.time,
                    "view_frames": slot.indices,
                    "view_timestamps": slot.times,
                    "skew_ms": round(slot.skew_ms, 3),
                    **result.to_dict(),
                }
            else:
                seg = self.matcher.last_segmentation
                msg = {"frame": slot.index, "timestamp": slot.time, **result.to_dict()}
            msg["angles_deg"] = _angles_deg(result)
            text = json.dumps(msg)
            self._record(slot, result, seg, cameras)
            self.scene = _scene_state(seg if several else [seg])
            self.latest = (slot.frame, result, text, seg)
            self.frames_processed += 1
            self.fps_times.append(time.perf_counter())
            for k, v in result.timings.items():
                self.stage_ms[k] = 0.9 * self.stage_ms.get(k, v) + 0.1 * v
            if self.loop is not None:
                self.loop.call_soon_threadsafe(self._broadcast, text)
            if self.max_frames is not None and self.frames_processed >= self.max_frames:
                self.stop.set()
                if self.loop is not None:
                    self.loop.call_soon_threadsafe(self.loop.stop)

    def _record(self, slot, result, seg, cameras) -> None:
        """The result to the recordings: ``serve --record-*``'s and the page's (the overlay drawn once)."""
        job = self.recording
        outputs = [r for r in (self.recorder, job if job is not None and job.recording else None) if r is not None]
        if not outputs:
            return
        overlay = None
        if self.recorder is not None and self.recorder.video_path or job is not None and job.wants_video:
            if self.views > 1:
                from .overlay import draw_views

                overlay = draw_views(slot.frame, result, fps=self.fps, segmentations=seg, cameras=cameras)
            else:
                from .overlay import draw_result

                overlay = draw_result(slot.frame, result, fps=self.fps, segmentation=seg, camera=cameras)
        frame = None if self.views > 1 else slot.frame
        for out in outputs:
            out.write(result, time=slot.time - self.started, frame=frame, overlay=overlay)

    # -- the event loop -------------------------------------------------------------------------------
    def _broadcast(self, text: str) -> None:
        for client in list(self.clients):
            if client.behind():
                self._drop(client)
                continue
            try:
                client.put_nowait(text)
            except asyncio.QueueFull:
                self._drop(client)

    def _drop(self, client: _Client) -> None:
        self.clients.discard(client)
        if not client.dropped:
            self.clients_dropped += 1
            client.put_nowait_drop()


def _scene_geometry(matcher) -> dict | None:
    """What the page's 3D view draws besides the arms: the body's torso and head, and each camera's
    centre and axes in the world frame (+X the subject's left, +Y up, +Z toward the front)."""
    cameras = matcher.frame_cameras if matcher.multiview else [matcher.frame_camera]
    if not cameras or any(c is None for c in cameras):
        return None  # the frame's cameras are known from the first background on
    out = []
    for cam in cameras:
        _, R, _ = cam.decompose()
        out.append(
            {
                "center": [float(v) for v in cam.center],
                "right": [float(v) for v in R[0]],  # the image's +x
                "down": [float(v) for v in R[1]],  # the image's +y
                "forward": [float(v) for v in R[2]],  # the viewing direction
                "image_size": list(cam.image_size) if cam.image_size else None,
            }
        )
    b = matcher.body
    return {
        "cameras": out,
        "body": {
            "shoulder_width": b.shoulder_width,
            "shoulder_height": b.shoulder_height,
            "torso_width": b.torso_width,
            "torso_depth": b.torso_depth,
            "torso_top": b.torso_top,
            "torso_bottom": b.torso_bottom,
            "head_centre": list(b.head_centre),
            "head_width": b.head_width,
            "head_height": b.head_height,
            "upper_arm_radius": b.upper_arm_radius,
            "forearm_radius": b.forearm_radius,
            "hand_radius": b.hand_radius,
        },
    }


def _flag(name: str, value) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "on", "yes"):
        return True
    if text in ("0", "false", "off", "no"):
        return False
    raise ValueError(f"{name} must be true or false, got {value!r}")


def _angles_deg(result) -> dict:
    """Both arms' angles in degrees for the page's plots: the elbow's flexion and the shoulder's elevation,
    azimuth and twist (:func:`~armpose_gpu.model.pose.shoulder_angles`); None for an arm not found or
    an angle undefined (the azimuth of a hanging arm)."""
    from ..model.pose import shoulder_angles

    angles = shoulder_angles(result.pose_array())[0]
    out = {}
    for s, arm in enumerate(result.arms):
        if not arm.found:
            out[arm.side] = None
            continue
        values = {"flexion": round(float(np.degrees(arm.elbow_angle)), 2)}
        for k, name in enumerate(("elevation", "azimuth", "twist")):
            v = float(angles[s, k])
            values[name] = round(v, 2) if np.isfinite(v) else None
        out[arm.side] = values
    return out


LOW_CONTRAST_HINT = (
    "the arms cannot be told from the clothes (a shirt of the skin's colour, or too little contrast): "
    "wear a shirt whose colour differs from the skin's; see docs/segmentation.md"
)


def _scene_state(segmentations) -> dict:
    """What /health says of the scene: low contrast in any view, and each view's colour confusion."""
    low = [bool(s is not None and s.thresholds.get("low_contrast")) for s in segmentations]
    out = {"low_contrast": any(low)}
    confusion = [s.thresholds.get("colour_confusion") for s in segmentations if s is not None]
    if confusion and all(v is not None for v in confusion):
        out["colour_confusion"] = [round(float(v), 3) for v in confusion]
    if any(low):
        out["hint"] = LOW_CONTRAST_HINT
    return out


class _Client(asyncio.Queue):
    """A WebSocket client's queue; a full queue, or more than ``max_pending`` unsent bytes, means it is dropped."""

    def __init__(self, ws, *, maxsize: int = QUEUE_SIZE, transport=None, max_pending: int = MAX_PENDING) -> None:
        super().__init__(maxsize=maxsize)
        self.ws = ws
        self.transport = transport
        self.max_pending = max_pending
        self.dropped = False

    def behind(self) -> bool:
        """The kernel's buffers are full and more than ``max_pending`` bytes wait for the client to read."""
        t = self.transport
        return t is not None and not t.is_closing() and t.get_write_buffer_size() > self.max_pending

    def put_nowait_drop(self) -> None:
        self.dropped = True
        asyncio.ensure_future(self.ws.close(code=1008, message=b"too slow: dropped"))


def _authorised(state: ServerState, request) -> bool:
    if not state.token:
        return True
    if _same_token(request.query.get("token"), state.token):
        return True
    # RFC 7235: the scheme is case-insensitive ("Bearer", "bearer", "BEARER"); one or more spaces follow it
    scheme, _, credentials = request.headers.get("Authorization", "").strip().partition(" ")
    return scheme.lower() == "bearer" and _same_token(credentials.strip(), state.token)


def _same_token(given: str | None, token: str) -> bool:
    import hmac

    return given is not None and hmac.compare_digest(given.encode(), token.encode())  # no timing hint of the token


def make_app(state: ServerState):
    from aiohttp import WSMsgType, web

    @web.middleware
    async def auth(request, handler):
        # the page and its files hold no data: served without the token, the page asks for it
        public = request.path in ("/", "/health") or request.path.startswith("/static/")
        if not public and not _authorised(state, request):
            return web.json_response(
                {"error": "a valid token is needed: ?token=... or Authorization: Bearer ..."}, status=401
            )
        return await handler(request)

    async def page(request):
        return web.Response(text=PAGE if state.views == 1 else views_page(state.views), content_type="text/html")

    async def health(request):
        src = state.capture.state
        ok = src == "ok" and state.status in ("ok", "starting") and not state.scene.get("low_contrast")
        out = {
            "status": "ok" if ok else "degraded",
            "matcher": state.status,
            "scene": state.scene,
            "source": src,
            "source_error": state.capture.error,
            "frames": state.frames_processed,
            "fps": round(state.fps, 2),
            "uptime_s": round(time.time() - state.started, 1),
        }
        if state.views > 1:  # several cameras: each source's state and how far apart their paired frames were
            skew = state.capture.skew()
            out["sources"] = [v["state"] for v in state.capture.per_view()]
            out["skew_ms"] = {"median": skew["median"], "max": skew["max"]}
        return web.json_response(out)

    async def metrics(request):
        cap = state.capture
        extra = {}
        if state.views > 1:
            extra = {"skew_ms": cap.skew(), "views": cap.per_view()}
        return web.json_response(
            {
                "frames_processed": state.frames_processed,
                "frames_read": cap.frames_read,
                "frames_dropped": cap.frames_dropped,
                "source_reconnects": cap.reconnects,
                "errors": state.errors,
                "gpu_resets": state.gpu_resets,
                "clients": len(state.clients),
                "clients_dropped": state.clients_dropped,
                "fps": round(state.fps, 2),
                "stage_ms": {k: round(v, 3) for k, v in state.stage_ms.items()},
                "last_error": state.last_error,
                **extra,
            }
        )

    async def latest(request):
        if state.latest is None:
            return web.json_response({"error": "no result yet"}, status=503)
        return web.Response(text=state.latest[2], content_type="application/json")

    # the last overlay drawn, per view, with the result it shows: every viewer of one result gets the
    # same bytes, drawn and encoded once (20 pages refreshing 10 times a second would otherwise encode
    # 200 JPEGs a second)
    drawn_cache: dict = {}
    cache_lock = threading.Lock()

    def _overlay_jpeg(view: int | None = None) -> bytes | None:
        latest = state.latest
        if latest is None:
            return None
        with cache_lock:
            hit = drawn_cache.get(view)
            if hit is not None and hit[0] is latest:
                return hit[1]
            data = _draw_overlay(latest, view)
            drawn_cache[view] = (latest, data)
            return data

    def _draw_overlay(latest, view: int | None) -> bytes | None:
        import cv2

        from .overlay import draw_result

        frame, result, _, seg = latest
        # no frame rate drawn on the image: the page's status bar has the one readout (/health's fps)
        if state.views == 1:
            drawn = draw_result(frame, result, fps=None, segmentation=seg, camera=state.matcher.frame_camera)
        elif view is None:  # every view side by side
            from .overlay import draw_views

            drawn = draw_views(frame, result, fps=None, segmentations=seg, cameras=state.matcher.frame_cameras)
        else:  # one view: its frame, its regions, the arms in its pixels
            from .overlay import view_result

            drawn = draw_result(
                frame[view],
                view_result(result, view),
                fps=None,
                segmentation=seg[view],
                camera=state.matcher.frame_cameras[view],
            )
        ok, buf = cv2.imencode(".jpg", drawn, [cv2.IMWRITE_JPEG_QUALITY, 80])
        return buf.tobytes() if ok else None

    async def overlay(request):
        view = None
        if "view" in request.query:
            try:
                view = int(request.query["view"])
            except ValueError:
                return web.json_response({"error": "view must be an integer"}, status=400)
            if not 0 <= view < state.views:
                return web.json_response(
                    {"error": f"view must be in 0..{state.views - 1} ({state.views} camera(s))"}, status=400
                )
        data = await asyncio.get_running_loop().run_in_executor(None, _overlay_jpeg, view)
        if data is None:
            return web.json_response({"error": "no frame yet"}, status=503)
        return web.Response(body=data, content_type="image/jpeg", headers={"Cache-Control": "no-store"})

    async def background(request):
        try:
            n = int(request.query.get("frames", "15"))
        except ValueError:
            return web.json_response({"error": "frames must be an integer"}, status=400)
        if not 1 <= n <= 300:
            return web.json_response({"error": "frames must be in 1..300"}, status=400)
        try:
            bg = await asyncio.get_running_loop().run_in_executor(None, state.capture.median_background, n)
            await asyncio.get_running_loop().run_in_executor(None, state.set_background, bg)
        except (OSError, ValueError) as exc:
            return web.json_response({"error": str(exc)}, status=409)
        if isinstance(bg, list):  # several cameras: one per view
            return web.json_response(
                {"background": f"median of {n} frames per view", "sizes": [[b.shape[1], b.shape[0]] for b in bg]}
            )
        return web.json_response({"background": f"median of {n} frames", "size": [bg.shape[1], bg.shape[0]]})

    async def static(request):
        name = request.match_info["name"]
        if name not in STATIC:
            return web.json_response({"error": f"no such file: /static/{name}"}, status=404)
        path, kind = STATIC[name]
        return web.Response(body=_web(path), content_type=kind, headers={"Cache-Control": "max-age=3600"})

    async def scene(request):
        if state.matcher is None:
            return web.json_response({"error": "no matcher yet: it is being built"}, status=503)
        geometry = _scene_geometry(state.matcher)
        if geometry is None:
            return web.json_response({"error": "no background yet: the cameras are known from the first"}, status=503)
        return web.json_response(geometry)

    async def settings_get(request):
        return web.json_response(state.settings())

    async def settings_post(request):
        try:
            given = await request.json() if request.can_read_body else dict(request.query)
        except ValueError:
            return web.json_response({"error": 'the body must be JSON: {"smoothing": true, ...}'}, status=400)
        if not isinstance(given, dict):
            return web.json_response({"error": "the body must be a JSON object"}, status=400)
        try:
            return web.json_response(state.apply_settings(given))
        except ValueError as exc:
            return web.json_response({"error": str(exc)}, status=400)

    async def fit_body_status(request):
        if state.body_fit is None:
            return web.json_response({"error": "this server cannot fit a body"}, status=404)
        return web.json_response(state.body_fit.to_dict())

    async def fit_body_start(request):
        job = state.body_fit
        if job is None:
            return web.json_response({"error": "this server cannot fit a body"}, status=404)
        try:
            seconds = float(request.query.get("seconds", "6"))
        except ValueError:
            return web.json_response({"error": "seconds must be a number"}, status=400)
        if not 2 <= seconds <= 30:
            return web.json_response(
                {"error": "seconds must be in 2..30 (the guided sequence takes about 5)"}, status=400
            )
        try:
            job.start(seconds)
        except ValueError as exc:
            return web.json_response({"error": str(exc)}, status=409)
        return web.json_response(job.to_dict(), status=202)

    async def fit_body_file(request):
        job = state.body_fit
        if job is None or job.body is None:
            return web.json_response({"error": "no fitted body yet: POST /fit-body first"}, status=404)
        return web.json_response(
            job.body.to_dict(), headers={"Content-Disposition": 'attachment; filename="body.json"'}
        )

    def _recording_job():
        if state.recording is None:
            raise web.HTTPNotFound(
                text=json.dumps({"error": "this server records nothing from the page"}), content_type="application/json"
            )
        return state.recording

    async def recording_status(request):
        return web.json_response(_recording_job().to_dict())

    async def recording_start(request):
        from .recording_job import DEFAULT_FORMATS

        job = _recording_job()
        try:
            given = await request.json() if request.can_read_body else {}
        except ValueError:
            return web.json_response({"error": 'the body must be JSON: {"formats": ["jsonl", "csv"]}'}, status=400)
        formats = given.get("formats", list(DEFAULT_FORMATS)) if isinstance(given, dict) else None
        if isinstance(formats, str):
            formats = [f for f in formats.split(",") if f]
        if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
            return web.json_response({"error": 'formats must be a list of names: {"formats": ["jsonl"]}'}, status=400)
        try:
            out = await asyncio.get_running_loop().run_in_executor(None, job.start, formats)
        except ValueError as exc:
            status = 409 if job.recording else 400
            return web.json_response({"error": str(exc)}, status=status)
        except OSError as exc:
            return web.json_response({"error": f"cannot record: {exc}"}, status=500)
        return web.json_response(out, status=201)

    async def recording_stop(request):
        job = _recording_job()
        try:  # the BVH is written and the video finished here: not on the event loop
            return web.json_response(await asyncio.get_running_loop().run_in_executor(None, job.stop))
        except ValueError as exc:
            return web.json_response({"error": str(exc)}, status=409)

    async def recording_file(request):
        job = _recording_job()
        name, filename = request.match_info["name"], request.match_info["file"]
        path = job.file(name, filename)
        if path is None or not path.is_file():
            return web.json_response(
                {"error": f"no such recording file: {name}/{filename} (GET /recording lists them)"}, status=404
            )
        return web.FileResponse(path, headers={"Content-Disposition": f'attachment; filename="{name}-{filename}"'})

    async def websocket(request):
        ws = web.WebSocketResponse(heartbeat=20)
        sock = request.transport.get_extra_info("socket") if request.transport else None
        if sock is not None:
            # a small kernel send buffer makes a client that stops reading visible within
            # seconds (writes wait for it, its queue fills, it is dropped) instead of after
            # megabytes of loopback autotuned buffer
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, state.send_buffer)
        await ws.prepare(request)
        client = _Client(ws, maxsize=state.client_queue, transport=request.transport, max_pending=state.max_pending)
        state.clients.add(client)

        async def sender():
            while not ws.closed:
                text = await client.get()
                await ws.send_str(text)

        task = asyncio.ensure_future(sender())
        try:
            async for msg in ws:  # the stream is one-way; reading keeps the connection's state current
                if msg.type == WSMsgType.ERROR:
                    if isinstance(ws.exception(), asyncio.TimeoutError) and client in state.clients:
                        state._drop(client)  # no answer to the heartbeat's ping: it stopped reading
                    break
        finally:
            task.cancel()
            state.clients.discard(client)
        return ws

    app = web.Application(middlewares=[auth])
    app.add_routes(
        [
            web.get("/", page),
            web.get("/health", health),
            web.get("/metrics", metrics),
            web.get("/latest", latest),
            web.get("/overlay.jpg", overlay),
            web.post("/background", background),
            web.get("/static/{name}", static),
            web.get("/settings", settings_get),
            web.get("/scene", scene),
            web.post("/settings", settings_post),
            web.get("/fit-body", fit_body_status),
            web.post("/fit-body", fit_body_start),
            web.get("/fit-body/body.json", fit_body_file),
            web.get("/recording", recording_status),
            web.post("/recording", recording_start),
            web.post("/recording/stop", recording_stop),
            web.get("/recordings/{name}/{file}", recording_file),
            web.get("/ws", websocket),
        ]
    )
    return app


def bind_socket(host: str = "127.0.0.1", port: int = 8080) -> socket.socket:
    """A listening TCP socket on ``host``:``port`` (0: a free port).

    ``serve`` binds first, before it builds the matcher or opens a recording,
    so that a taken port fails at once and changes nothing. Raises OSError
    (``errno.EADDRINUSE`` for a taken port, ``socket.gaierror`` for a host
    that does not resolve).
    """
    if not 0 <= int(port) <= 65535:
        raise OSError(errno.EINVAL, f"port {port} is not in 0..65535")
    err: OSError | None = None
    for family, type_, proto, _, addr in socket.getaddrinfo(
        host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
    ):
        sock = socket.socket(family, type_, proto)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as aiohttp does: TIME_WAIT is no obstacle
            sock.bind(addr)
            sock.listen(128)
            sock.setblocking(False)
            return sock
        except OSError as exc:
            sock.close()
            err = err if err is not None and err.errno == errno.EADDRINUSE else exc
    raise err if err is not None else OSError(errno.EADDRNOTAVAIL, f"no address for {host!r}")


def run_server(state: ServerState, *, host: str = "127.0.0.1", port: int = 8080, ready=None, sock=None) -> None:
    """Serve until interrupted (or ``max_frames`` results); starts the capture and matching threads.

    ``sock``: a listening socket from :func:`bind_socket` (then ``host`` and ``port`` are not used).
    """
    from aiohttp import web

    if sock is None:
        sock = bind_socket(host, port)
    loop = asyncio.new_event_loop()
    asyncio.set_event_loop(loop)
    state.loop = loop
    app = make_app(state)
    runner = web.AppRunner(app, access_log=None)
    loop.run_until_complete(runner.setup())
    site = web.SockSite(runner, sock)
    loop.run_until_complete(site.start())
    bound = sock.getsockname()[1]
    if ready is not None:
        ready(bound)
    # Ctrl-C and SIGTERM stop the loop between callbacks: raised as KeyboardInterrupt inside a
    # handler's task they would be stored in it and raised again by the cleanup below
    import signal

    restore = []
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                previous = signal.getsignal(sig)
                loop.add_signal_handler(sig, loop.stop)
                restore.append((sig, previous))
            except (NotImplementedError, RuntimeError, ValueError):  # no signal handlers on this loop
                pass
    state.capture.start()
    worker = threading.Thread(target=state.run_matching, name="armpose-matching", daemon=True)
    worker.start()
    try:
        loop.run_forever()
    except KeyboardInterrupt:
        pass
    finally:
        for sig, previous in restore:
            loop.remove_signal_handler(sig)
            signal.signal(sig, previous)
        state.stop.set()
        worker.join(timeout=10)
        state.capture.stop()
        if state.recorder is not None:
            state.recorder.close()
        if state.recording is not None:
            state.recording.close()
        loop.run_until_complete(runner.cleanup())
        loop.close()


def _web(name: str) -> bytes:
    """A file of the page (``armpose_gpu/app/web``, shipped in the wheel)."""
    from importlib.resources import files

    return (files("armpose_gpu.app") / "web" / name).read_bytes()


# the page's files, by the name it asks for under /static/ (uPlot vendored with its licence: no CDN)
STATIC = {
    "page.js": ("page.js", "text/javascript"),
    "page.css": ("page.css", "text/css"),
    "uPlot.iife.min.js": ("vendor/uPlot.iife.min.js", "text/javascript"),
    "uPlot.min.css": ("vendor/uPlot.min.css", "text/css"),
    "uPlot.LICENSE": ("vendor/uPlot.LICENSE", "text/plain"),
    "three.min.js": ("vendor/three.min.js", "text/javascript"),
    "three.LICENSE": ("vendor/three.LICENSE", "text/plain"),
}


def views_page(n: int) -> str:
    """The live page for ``n`` cameras: the status bar, every view's overlay side by side (wrapping on
    a narrow window, each refreshed from ``/overlay.jpg?view=v``), the controls, the plots of both
    arms' angles and the body fit's panel (web/page.html, page.js)."""
    return _PAGE_TEMPLATE.replace("__VIEWS__", str(int(n)))


_PAGE_TEMPLATE = _web("page.html").decode()
PAGE = views_page(1)
