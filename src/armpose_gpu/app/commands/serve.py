"""`armpose-gpu serve`: what is checked before the live server starts (source, recordings, port), then the server.

Several cameras: ``--camera a.json --source 0 --camera b.json --source 1`` (pairs in order, ``--background``
per camera too), or ``--source synthetic --views 2`` (the synthetic scene seen by the rig front+45)."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import (
    CliError,
    add_command,
    frame_rate,
    matcher_of,
    matching_options,
    number,
    output_paths,
    port_number,
    positive_int,
    smoothing_options,
)


def _default_source() -> str:
    """Camera 0 when one is attached, else the synthetic scene."""
    import cv2

    log = getattr(getattr(cv2, "utils", None), "logging", None)
    level = log.getLogLevel() if log is not None else None
    if log is not None:  # no camera is no fault here: OpenCV's warnings of the failed probe are not shown
        log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        cap = cv2.VideoCapture(0)
        ok = cap.isOpened()
        cap.release()
    finally:
        if log is not None:
            log.setLogLevel(level)
    return "0" if ok else "synthetic"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def cmd_serve(args) -> int:
    sources = args.source or [_default_source()]
    cameras = args.camera or []
    backgrounds = args.background or []
    views = args.views
    several_synthetic = len(sources) == 1 and sources[0] == "synthetic" and views is not None and views > 1
    if several_synthetic:
        sources = ["synthetic"] * views
    elif views is not None and views != len(sources):
        raise CliError(
            f"--views {views} but {len(sources)} --source: with real cameras give one --source and one "
            "--camera per view, in pairs (--views N alone is for --source synthetic)"
        )
    n = len(sources)
    if n > 1 and "synthetic" in sources and not several_synthetic:
        raise CliError(
            "--source synthetic cannot be paired with other sources; for several synthetic views use "
            "--source synthetic --views 2"
        )
    synthetic = sources[0] == "synthetic"
    if not (len(cameras) in (0, n) if synthetic else len(cameras) == n or (n == 1 and not cameras)):
        given = f"{len(args.source or [])} --source" + (f" and --views {views}" if views else "")
        raise CliError(
            f"{len(cameras)} --camera for {_plural(n, 'view')} ({given}): --camera and --source pair "
            "up in order, one camera.json per source (--camera a.json --source 0 --camera b.json --source 1)"
            + ("; the synthetic views have their own: give none, or one per view" if synthetic else "")
        )
    if len(backgrounds) not in (0, n):
        raise CliError(
            f"{len(backgrounds)} --background for {_plural(n, 'view')}: give one per camera, in the "
            "same order, or none (POST /background later)"
        )
    if n > 1:
        return _cmd_serve_views(args, sources, cameras, backgrounds)
    # one camera: as it has always been
    args.camera = cameras[0] if cameras else None
    args.background = backgrounds[0] if backgrounds else None
    return _cmd_serve_one(args, sources[0])


def _check_source(source: str) -> Path | None:
    """A real source checked at the start: a video file (returned) must be there, a camera must open."""
    source_path = None
    if source != "synthetic" and not source.isdigit() and "://" not in source and not source.startswith("/dev/"):
        source_path = Path(source)  # a video file: it must be there now (a camera or stream may come back later)
        if source_path.is_dir():
            raise CliError(
                f"--source {source} is a folder; serve plays a camera, a stream or a video file "
                "(`armpose-gpu run` takes a folder of images)"
            )
        if not source_path.is_file():
            raise CliError(
                f"--source {source}: no such video file (give a camera index such as 0, a stream URL, "
                "a video file or 'synthetic')"
            )
        from ..video import FrameSource

        FrameSource(source_path).close()  # refuses a file OpenCV cannot open as a video
    if source.isdigit():  # a camera must be there at the start (the capture thread reconnects it later)
        _check_camera_opens(int(source))
    return source_path


def _records(args) -> dict:
    """The recordings named on the command line; ``--record-dir`` (the page's) checked on the way."""
    folder = Path(args.record_dir)
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--record-dir {folder} is a file; give a folder (made when the page first records)")
    return {
        "--record-jsonl": args.record_jsonl,
        "--record-csv": args.record_csv,
        "--record-bvh": args.record_bvh,
        "--record-video": args.record_video,
    }


def _cmd_serve_one(args, source: str) -> int:
    from ...model.body import BodyModel

    if source != "synthetic" and not args.camera:
        raise CliError("--camera camera.json is needed for a real source (only --source synthetic has its own)")
    source_path = _check_source(source)
    records = _records(args)
    output_paths(
        args,
        records,
        inputs=[source_path, args.camera, args.body, args.background, args.poses],
        videos=("--record-video",),
    )
    body = BodyModel.load(args.body) if args.body else BodyModel()
    # the port first: a taken port fails before the matcher is built or any recording is opened
    listener = _bind_serve_port(args.host, args.port)
    try:
        return _serve_on(args, listener, source, body)
    finally:
        listener.close()  # closed by the server already when it ran; here when something failed before


def _cmd_serve_views(args, sources: list, cameras: list, backgrounds: list) -> int:
    """Several cameras: every source checked as one camera's is, then the port, then the server."""
    from ...model.body import BodyModel
    from .common import no_repeats

    synthetic = sources[0] == "synthetic"
    if not synthetic:
        no_repeats("--source", [s for s in sources if not (s.isdigit() or "://" in s or s.startswith("/dev/"))])
        seen = {}
        for s in sources:  # one camera or stream cannot be two views
            if (s.isdigit() or "://" in s or s.startswith("/dev/")) and s in seen:
                raise CliError(f"--source {s} is given twice; give each camera once, one per --camera")
            seen[s] = True
    no_repeats("--camera", cameras)
    source_paths = [] if synthetic else [_check_source(s) for s in sources]
    output_paths(
        args,
        _records(args),
        inputs=[*source_paths, *cameras, args.body, *backgrounds, args.poses],
        videos=("--record-video",),
    )
    body = BodyModel.load(args.body) if args.body else BodyModel()
    listener = _bind_serve_port(args.host, args.port)
    try:
        return _serve_views_on(args, listener, sources, cameras, backgrounds, body)
    finally:
        listener.close()


def _check_camera_opens(index: int) -> None:
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # its own "can't open camera" warnings
    try:
        cap = cv2.VideoCapture(index)
        ok = cap.isOpened()
        cap.release()
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not ok:
        raise CliError(
            f"--source {index}: camera {index} cannot be opened (not connected, or in use by another "
            "program?); on Linux `ls /dev/video*` lists the cameras"
        )


def _bind_serve_port(host: str, port: int):
    import errno
    import socket

    from ..serve import bind_socket

    where = f"port {port} on {host}"
    try:
        return bind_socket(host, port)
    except socket.gaierror:
        raise CliError(
            f"--host {host!r} is not an address of this machine or a name that resolves; "
            "use 127.0.0.1 (this machine only) or 0.0.0.0 (all interfaces)"
        ) from None
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise CliError(f"{where} is in use; choose another --port (0 picks a free one)") from None
        if exc.errno == errno.EACCES:
            raise CliError(
                f"{where} needs more privileges (ports below 1024); choose --port 1024 or above (0 picks a free one)"
            ) from None
        if exc.errno == errno.EADDRNOTAVAIL:
            raise CliError(f"--host {host} is not an address of this machine; use 127.0.0.1 or 0.0.0.0") from None
        if exc.errno == errno.EINVAL:
            raise CliError(f"--port {port} is not a port: use 0..65535 (0 picks a free one)") from None
        raise CliError(f"cannot listen on {where}: {exc.strerror or exc}") from None


def _serve_on(args, listener, source: str, body) -> int:
    from ...camera.camera import Camera
    from ..capture import CaptureThread, SyntheticSource
    from ..progress import ProgressBar
    from ..video import read_image

    background = None
    if source == "synthetic":
        synth = SyntheticSource(
            fps=args.synthetic_fps,
            cache_dir=args.cache_dir,
            progress=ProgressBar("rendering the synthetic loop (once, cached)", "frames"),
        )
        camera = Camera.load(args.camera) if args.camera else synth.camera
        background = synth.background
        capture = CaptureThread(source, opener=lambda spec, loop: synth)
    else:
        camera = Camera.load(args.camera)
        capture = CaptureThread(source, loop=not args.no_loop)
    if args.background:
        background = read_image(args.background)
    return _serve_with(args, listener, camera, capture, background, body, f"source {source}")


def _serve_views_on(args, listener, sources: list, camera_paths: list, background_paths: list, body) -> int:
    """Several cameras: one capture thread per source, paired by capture time (a CaptureSet); the synthetic
    views are the rig's, one loop per view rendered from the same poses, on one clock."""
    from ...camera.camera import Camera
    from ...eval.rigs import RIG_OF_VIEWS, rig
    from ..capture import CaptureSet, synthetic_views
    from ..progress import ProgressBar
    from ..video import read_image

    n = len(sources)
    backgrounds = None
    if sources[0] == "synthetic":
        name = RIG_OF_VIEWS[n]
        synths = synthetic_views(
            rig(name).cameras,
            fps=args.synthetic_fps,
            cache_dir=args.cache_dir,
            progress=ProgressBar(f"rendering the synthetic loop of each of {n} views (once, cached)", "frames"),
        )
        cameras = [Camera.load(p) for p in camera_paths] if camera_paths else [s.camera for s in synths]
        backgrounds = [s.background for s in synths]
        capture = CaptureSet.of(
            [f"synthetic view {v}" for v in range(n)], openers=[lambda spec, loop, s=s: s for s in synths]
        )
        label = f"synthetic scene, {n} views of the rig {name}"
    else:
        cameras = [Camera.load(p) for p in camera_paths]
        capture = CaptureSet.of(sources, loop=not args.no_loop)
        label = f"{n} sources {', '.join(sources)}"
    if background_paths:
        backgrounds = [read_image(p) for p in background_paths]
    return _serve_with(args, listener, cameras, capture, backgrounds, body, label)


def _serve_with(args, listener, camera, capture, background, body, label: str) -> int:
    """The matcher, the recordings and the server for ``camera`` (a Camera, or a list with several)."""
    from ...poses.poseset import PoseSet
    from ..exports import Recorder
    from ..recording_job import RecordingJob
    from ..serve import ServerState, run_server
    from ..smoothing import PoseFilter

    poses = PoseSet.load(args.poses) if args.poses else None

    def factory():
        return matcher_of(args, camera, body, poses)

    state = ServerState(
        matcher_factory=factory,
        capture=capture,
        pose_filter=PoseFilter(min_cutoff=args.smooth_cutoff, beta=args.smooth_beta) if args.smooth else None,
        smooth_cutoff=args.smooth_cutoff,  # what the page's smoothing switch starts from
        smooth_beta=args.smooth_beta,
        token=args.token,
        max_frames=args.max_frames,
    )
    print("preparing the matcher (the first run builds the template library)...", file=sys.stderr)
    state.matcher = factory()
    state.body_fit = _body_fit_job(args, state, camera, poses)
    if background is not None:
        state.set_background(background)
    recorder = None  # last: the recordings are opened (and, with --force, replaced) only once all else is ready
    if any(getattr(args, o) for o in ("record_jsonl", "record_csv", "record_bvh", "record_video")):
        recorder = Recorder(
            body=body,
            fps=args.fps,
            jsonl=args.record_jsonl,
            csv_path=args.record_csv,
            bvh=args.record_bvh,
            video=args.record_video,
        )
    state.recorder = recorder
    state.recording = RecordingJob(
        args.record_dir, body_of=lambda: state.matcher.body if state.matcher is not None else body, fps=args.fps
    )
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"warning: serving on {args.host}: anyone who can reach this machine can watch the camera"
            + ("" if args.token else "; consider --token"),
            file=sys.stderr,
        )

    def ready(port):
        print(f"serving http://{args.host}:{port}/ ({label}; Ctrl-C stops)", flush=True)

    run_server(state, sock=listener, ready=ready)
    if recorder is not None:
        print(f"recorded {recorder.count} frames", file=sys.stderr)
    return 0


def _body_fit_job(args, state, camera, poses):
    """The page's "Fit body": a fit from the body being served, then a matcher of the fitted body."""
    from ..bodyfit_job import BodyFitJob
    from .common import matcher_options

    def make_matcher(body, progress):
        return matcher_of(args, camera, body, poses, progress=progress)

    options = {k: v for k, v in matcher_options(args).items() if k not in ("refine", "track")}
    return BodyFitJob(state, make_matcher, {**options, "poses": poses})


def add_serve(sub) -> None:
    c = add_command(
        sub,
        "serve",
        "live camera to arm poses: a web page, a WebSocket stream of results, exports",
        "Serves a live page with the overlay, a WebSocket stream of results, /health and /metrics, and\n"
        "records JSONL, CSV, BVH and video while it runs (docs/serving.md). The port is bound before\n"
        "anything is built or written.",
        "  armpose-gpu serve --source synthetic\n"
        "  armpose-gpu serve --source 0 --camera camera.json --background bg.png --record-jsonl live.jsonl\n"
        "  armpose-gpu serve --host 0.0.0.0 --port 8443 --token s3cret --camera camera.json\n"
        "  armpose-gpu serve --camera a.json --source 0 --camera b.json --source 1\n"
        "  armpose-gpu serve --source synthetic --views 2",
    )
    c.add_argument(
        "--source",
        action="append",
        help=(
            "camera index, device path, video file, stream URL, or 'synthetic' "
            "(default: camera 0 if attached, else synthetic); several cameras: one per --camera, in the same order"
        ),
    )
    c.add_argument(
        "--camera",
        action="append",
        help="camera.json (needed for a real source); several cameras: repeat it, one per --source, in pairs "
        "(--camera a.json --source 0 --camera b.json --source 1)",
    )
    c.add_argument(
        "--views",
        type=number(int, low=1, high=3),
        help="--source synthetic: the synthetic scene seen by 1 camera (frontal), 2 (adds one 45 degrees to the "
        "subject's left and 0.35 m higher) or 3 (one more on the right): the rigs front+45 and three of "
        "armpose_gpu.eval.rigs, as demo --views; with real sources, if given, the number of --source (default: 1)",
    )
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    c.add_argument(
        "--background",
        action="append",
        help="an image of the scene without the subject (or POST /background later); several cameras: one per "
        "--camera, in the same order",
    )
    c.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, this machine only)")
    c.add_argument("--port", type=port_number, default=8080, help="port (default: 8080; 0 picks a free one)")
    c.add_argument("--token", help="require this token (?token= or Authorization: Bearer) for everything but /health")
    c.add_argument("--no-loop", action="store_true", help="do not loop a video file source")
    c.add_argument(
        "--synthetic-fps",
        type=frame_rate,
        default=30.0,
        help="frames/s --source synthetic plays, a camera's rate; more shows the matcher's top rate",
    )
    c.add_argument("--record-jsonl", help="record the results as JSON lines")
    c.add_argument("--record-csv", help="record the joint angles as CSV")
    c.add_argument("--record-bvh", help="record the arm motion as BVH (written when the server stops)")
    c.add_argument("--record-video", help="record the overlay video (.mp4)")
    c.add_argument(
        "--record-dir",
        default="recordings",
        help="folder of the recordings started from the page, one new folder each (default: ./recordings)",
    )
    c.add_argument("--fps", type=frame_rate, default=30.0, help="frame rate written into the BVH and video")
    smoothing_options(c, "One Euro filter the estimates (off: the raw stream)")
    c.add_argument("--max-frames", type=positive_int, help="stop after this many results (tests, benchmarks)")
    c.add_argument(
        "--force", action="store_true", help="replace existing recording files (when the server stops; never an input)"
    )
    matching_options(c)
    c.set_defaults(func=cmd_serve)
