"""The ``armpose-gpu`` command line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"size must be at least 16x16, got {text!r}")
    return w, h


def _prepare_output_dir(path: Path, force: bool) -> None:
    if path.exists() and not path.is_dir():
        raise CliError(f"{path} exists and is not a folder; choose another --out")
    if path.exists() and any(path.iterdir()) and not force:
        raise CliError(f"{path} is not empty; choose another --out, or pass --force to overwrite the files the demo writes there")
    path.mkdir(parents=True, exist_ok=True)


def _check_output_file(path: Path, force: bool) -> Path:
    path = Path(path)
    if path.exists() and not force:
        raise CliError(f"{path} exists; choose another name or pass --force to replace it")
    if not path.parent.exists():
        raise CliError(f"folder {path.parent} does not exist")
    return path


def process_video(matcher, source, *, jsonl: Path | None, overlay: Path | None, truth=None, label: str = "matching",
                  csv_path: Path | None = None, bvh: Path | None = None, smooth=None):
    """Run ``matcher`` over every frame of ``source``; returns (results, seconds per frame)."""
    from .exports import Recorder
    from .overlay import draw_result
    from .progress import ProgressBar

    bar = ProgressBar(label, "frames")
    results, times = [], []
    rec = Recorder(body=matcher.body, fps=source.fps, jsonl=jsonl, csv_path=csv_path, bvh=bvh, video=overlay)
    try:
        for i, frame in enumerate(source):
            t = time.perf_counter()
            r = matcher.match_frame(frame)
            times.append(time.perf_counter() - t)
            if smooth is not None:
                r = smooth(r, i / source.fps, matcher.body, matcher.full_camera)
            results.append(r)
            drawn = None
            if overlay:
                fps = 1.0 / np.median(times[-30:]) if times else None
                drawn = draw_result(frame, r, fps=fps, truth2d=None if truth is None else truth[i],
                                    segmentation=matcher.last_segmentation)
            rec.write(r, time=i / source.fps, overlay=drawn)
            bar(i + 1, source.count or i + 1)
    finally:
        rec.close()
    if results and source.count is None:
        bar(len(results), len(results))
    return results, times


def _make_matcher(args, camera, body, poses=None):
    from .matcher import Matcher
    from .progress import ProgressBar

    return Matcher(camera, body, refine=not args.no_refine, track=not args.no_track, poses=poses, config=_match_config(args),
                   working_width=args.width, cache_dir=args.cache_dir, progress=ProgressBar("building templates", "templates"))


def _match_config(args):
    from .matching import MatchConfig

    return MatchConfig(refine_model=args.refine_model)


def cmd_run(args) -> int:
    from .body import BodyModel
    from .camera import Camera
    from .poseset import PoseSet
    from .video import FrameSource, read_image

    jsonl = _check_output_file(args.out, args.force)
    overlay = _check_output_file(args.overlay, args.force) if args.overlay else None
    csv_path = _check_output_file(args.csv, args.force) if args.csv else None
    bvh = _check_output_file(args.bvh, args.force) if args.bvh else None
    camera = Camera.load(args.camera)
    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else None
    background = read_image(args.background)
    source = FrameSource(args.video)
    matcher = _make_matcher(args, camera, body, poses)
    matcher.set_background(background)
    smooth = None
    if args.smooth:
        from .filters import PoseFilter

        smooth = PoseFilter(min_cutoff=args.smooth_cutoff, beta=args.smooth_beta)
    results, times = process_video(matcher, source, jsonl=jsonl, overlay=overlay, csv_path=csv_path, bvh=bvh, smooth=smooth)
    source.close()
    if not results:
        raise CliError(f"{args.video} gave no frames")
    found = np.mean([[a.found for a in r.arms] for r in results], axis=0)
    print(f"{len(results)} frames: left arm found in {found[0]:.0%}, right arm in {found[1]:.0%}; "
          f"{1.0 / np.median(times):.1f} frames/s (median)")
    print(f"poses: {jsonl}" + "".join(f"\n{k}: {v}" for k, v in (("overlay", overlay), ("csv", csv_path), ("bvh", bvh)) if v))
    return 0


def cmd_demo(args) -> int:
    from importlib import resources

    import cv2

    from .body import BodyModel
    from .evaluation import ArmErrors, arm_errors, summarise
    from .gpu.device import get_gpu
    from .mesh import body_mesh
    from .mocap import read_bvh, retarget
    from .primitives import Label
    from .scene import SceneRenderer, default_camera
    from .video import FrameSource

    out = Path(args.out)
    _prepare_output_dir(out, args.force)
    camera = default_camera(args.size)
    body = BodyModel()
    gpu = get_gpu()
    print(f"adapter: {gpu.info.get('device')} ({gpu.info.get('backend_type')})")

    # 1. a synthetic video of held-out motion capture (not in the shipped pose set)
    with resources.as_file(resources.files("armpose_gpu").joinpath("data/demo_heldout.bvh")) as clip:
        truth = retarget(read_bvh(clip))[:: args.step][: args.frames]
    scene = SceneRenderer(camera, body, noise_sigma=args.noise, seed=args.seed)
    camera.save(out / "camera.json")
    body.save(out / "body.json")
    cv2.imwrite(str(out / "background.png"), scene.background)
    video = out / "demo.mkv"  # FFV1: lossless, so the matcher sees the rendered pixels
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 30.0 / args.step, camera.image_size)
    if not writer.isOpened():
        raise CliError(f"OpenCV cannot write {video} (no FFV1 encoder in this OpenCV build)")
    truth2d, visible = [], []
    with open(out / "truth.jsonl", "w") as f:
        for fr in scene.render_sequence(truth):
            writer.write(fr.frame)
            truth2d.append(fr.joints2d)
            visible.append(tuple(bool((fr.labels == lab).sum() >= 30) for lab in (Label.LEFT, Label.RIGHT)))
            f.write(json.dumps({"frame": fr.index, "pose": fr.pose.tolist(), "joints2d": fr.joints2d.tolist(),
                                "joints3d": fr.joints3d.tolist()}) + "\n")
    writer.release()
    body_mesh(body, truth[0]).export(out / "body.glb")
    print(f"rendered {len(truth)} frames of held-out motion capture at {camera.image_size[0]}x{camera.image_size[1]} -> {video}")

    # 2. the main job on it, exactly as `armpose-gpu run` does
    matcher = _make_matcher(args, camera, body)
    matcher.set_background(cv2.imread(str(out / "background.png")))
    source = FrameSource(video)
    results, times = process_video(matcher, source, jsonl=out / "poses.jsonl", overlay=out / "overlay.mp4", truth=truth2d)
    source.close()

    errors = [ArmErrors(), ArmErrors()]
    for t, r, vis in zip(truth, results, visible):
        arm_errors(errors, t, r.pose_array(), body, camera, vis)
    print(f"accuracy on {len(results)} frames (refine={not args.no_refine}, track={not args.no_track}):")
    for s, side in enumerate(("left", "right")):
        m = summarise(errors[s])
        print(f"  {side:5s} arm: found {m['found_rate']:.0%}, wrist error {m['wrist_2d_px']['median']:.1f} px median "
              f"({m['wrist_2d_px']['p90']:.1f} p90), elbow error {m['elbow_2d_px']['median']:.1f} px, "
              f"elbow angle error {m['elbow_angle_deg']['median']:.1f} deg median")
    steady = times[1:] if len(times) > 1 else times
    print(f"speed: {1.0 / np.median(steady):.1f} frames/s median ({np.median(steady) * 1e3:.0f} ms per frame) on {gpu.info.get('device')}")
    print("wrote:")
    for name in ("demo.mkv", "background.png", "camera.json", "body.json", "truth.jsonl", "poses.jsonl", "overlay.mp4", "body.glb"):
        print(f"  {out / name}")
    return 0


def cmd_poses(args) -> int:
    from .poseset import PoseSet

    out = _check_output_file(args.out, args.force)
    ps = PoseSet.from_clips(args.clips, n=args.n, mirror=not args.no_mirror, seed=args.seed)
    ps.provenance["generator"] = "armpose-gpu poses"
    ps.save(out)
    print(f"{len(ps)} poses from {len(args.clips)} clip(s) ({ps.provenance['candidates']} candidate frames) -> {out}")
    if len(ps) < args.n:
        print(f"note: only {len(ps)} distinct poses inside the joint limits, fewer than the {args.n} asked for")
    return 0


def _load_inputs(args):
    from .body import BodyModel
    from .camera import Camera
    from .poseset import PoseSet

    camera = Camera.load(args.camera)
    if camera.image_size is None:
        raise CliError(f"{args.camera} has no image_size; add \"image_size\": [width, height] to it")
    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else PoseSet.default()
    return camera, body, poses


def _working_camera(camera, width: int | None):
    if width is None or width == camera.image_size[0]:
        return camera
    return camera.scaled(width / camera.image_size[0])


def cmd_build_library(args) -> int:
    from .library import TemplateLibrary, default_cache_dir
    from .progress import ProgressBar

    camera, body, poses = _load_inputs(args)
    cam = _working_camera(camera, args.width)
    bar = ProgressBar("building templates", "templates")
    lib, path, built = TemplateLibrary.load_or_build(cam, body, poses, cache_dir=args.cache_dir or default_cache_dir(), progress=bar)
    size = path.stat().st_size
    what = f"built in {lib.build_seconds:.1f} s ({len(lib) / max(lib.build_seconds, 1e-9):.0f} templates/s)" if built else "was already cached (same camera, body, poses and radii)"
    print(f"{len(lib)} templates ({len(poses)} poses x 2 arms) at {cam.image_size[0]}x{cam.image_size[1]} {what}")
    print(f"library: {path} ({size / 1e6:.1f} MB on disk, {lib.nbytes / 1e6:.1f} MB in memory)")
    return 0


def cmd_calibration_target(args) -> int:
    import cv2

    from .calibration import CalibrationBox

    out = Path(args.out)
    _prepare_output_dir(out, args.force)
    box = CalibrationBox(size=tuple(args.size), grid=tuple(args.grid), centre=tuple(args.centre), yaw_deg=args.yaw)
    box.save(out / "box.json")
    print(f"box {box.size[0]} x {box.size[1]} x {box.size[2]} m, {box.dictionary}, {box.grid[0]}x{box.grid[1]} markers per face")
    for face in box.faces:
        w, h = box.face_size(face)
        path = out / f"face_{face}.png"
        cv2.imwrite(str(path), box.page_image(face, args.dpi / 0.0254))
        print(f"  {path}: print at exactly {w * 1000:.0f} x {h * 1000:.0f} mm ({args.dpi} dpi) and glue on the {face} face")
    print(f"  {out / 'box.json'}: the box description (edit centre / yaw_deg / placements to where the box stands)")
    return 0


def cmd_calibrate(args) -> int:
    import cv2

    from .calibration import CalibrationBox, calibrate, calibrate_images, read_correspondences
    from .video import read_image

    out = _check_output_file(args.out, args.force)
    if args.csv:
        X, x = read_correspondences(args.csv)
        size = tuple(args.image_size) if args.image_size else None
        result = calibrate(X, x, image_size=size)
        images, box = [], None
    else:
        if not args.box:
            raise CliError("give --box BOX_FILE (from armpose-gpu calibration-target) or --csv POINTS")
        if not args.images:
            raise CliError("give at least one image of the calibration box")
        box = CalibrationBox.load(args.box)
        images = [read_image(p) for p in args.images]
        result = calibrate_images(images, box)
    print(result.summary())
    if result.n_outliers:
        bad = np.flatnonzero(result.outliers)
        print(f"outliers (left out): points {bad.tolist()[:20]}{' ...' if len(bad) > 20 else ''} with errors "
              f"{np.round(result.errors[bad][:20], 2).tolist()} px")
    if result.rms > 1.0:
        print("warning: the reprojection error is large; see docs/calibration.md (focus, flat pages, the box file's placement)")
    result.camera.save(out)
    print(f"camera: {out}")
    if args.show:
        img = images[0].copy() if images else np.zeros((result.camera.image_size[1], result.camera.image_size[0], 3), np.uint8)
        for p, e in zip(result.camera.project(result.points3d), result.errors):
            cv2.circle(img, tuple(int(round(v)) for v in p), 3, (0, 255, 0) if e < 1 else (0, 0, 255), 1, cv2.LINE_AA)
        for q in result.points2d:
            cv2.drawMarker(img, tuple(int(round(v)) for v in q), (255, 0, 0), cv2.MARKER_CROSS, 6, 1)
        if box is not None:
            for a, b in box.placed()[0].edges():
                pa, pb = result.camera.project(np.stack([a, b]))
                cv2.line(img, tuple(int(round(v)) for v in pa), tuple(int(round(v)) for v in pb), (0, 255, 255), 1, cv2.LINE_AA)
        cv2.imwrite(str(args.show), img)
        print(f"check image: {args.show} (blue: detected, green: reprojected, yellow: box edges)")
    return 0


def cmd_bench(args) -> int:
    from .bench import compare, print_report, run

    if args.compare:
        compare(*args.compare)
        return 0
    res = run(size=args.size, poses=args.poses, candidates=args.candidates, frames=args.frames, repeat=args.repeat,
              quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
    print_report(res)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
        print(f"json: {args.json}")
    return 0


def _default_source() -> str:
    """Camera 0 when one is attached, else the synthetic scene."""
    import cv2

    cap = cv2.VideoCapture(0)
    ok = cap.isOpened()
    cap.release()
    return "0" if ok else "synthetic"


def cmd_serve(args) -> int:
    from .body import BodyModel

    source = args.source or _default_source()
    if source != "synthetic" and not args.camera:
        raise CliError("--camera camera.json is needed for a real source (only --source synthetic has its own)")
    for opt in ("record_jsonl", "record_csv", "record_bvh", "record_video"):
        if getattr(args, opt):
            _check_output_file(getattr(args, opt), args.force)
    body = BodyModel.load(args.body) if args.body else BodyModel()
    # the port first: a taken port fails before the matcher is built or any recording is opened
    listener = _bind_serve_port(args.host, args.port)
    try:
        return _serve_on(args, listener, source, body)
    finally:
        listener.close()  # closed by the server already when it ran; here when something failed before


def _bind_serve_port(host: str, port: int):
    import errno
    import socket

    from .serve import bind_socket

    where = f"port {port} on {host}"
    try:
        return bind_socket(host, port)
    except socket.gaierror:
        raise CliError(f"--host {host!r} is not an address of this machine or a name that resolves; "
                       "use 127.0.0.1 (this machine only) or 0.0.0.0 (all interfaces)") from None
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise CliError(f"{where} is in use; choose another --port (0 picks a free one)") from None
        if exc.errno == errno.EACCES:
            raise CliError(f"{where} needs more privileges (ports below 1024); choose --port 1024 or above (0 picks a free one)") from None
        if exc.errno == errno.EADDRNOTAVAIL:
            raise CliError(f"--host {host} is not an address of this machine; use 127.0.0.1 or 0.0.0.0") from None
        if exc.errno == errno.EINVAL:
            raise CliError(f"--port {port} is not a port: use 0..65535 (0 picks a free one)") from None
        raise CliError(f"cannot listen on {where}: {exc.strerror or exc}") from None


def _serve_on(args, listener, source: str, body) -> int:
    from .camera import Camera
    from .capture import CaptureThread, SyntheticSource
    from .exports import Recorder
    from .filters import PoseFilter
    from .matcher import Matcher
    from .poseset import PoseSet
    from .progress import ProgressBar
    from .serve import ServerState, run_server
    from .video import read_image

    background = None
    if source == "synthetic":
        synth = SyntheticSource(cache_dir=args.cache_dir, progress=ProgressBar("rendering the synthetic loop (once, cached)", "frames"))
        camera = Camera.load(args.camera) if args.camera else synth.camera
        background = synth.background
        capture = CaptureThread(source, opener=lambda spec, loop: synth)
    else:
        camera = Camera.load(args.camera)
        capture = CaptureThread(source, loop=not args.no_loop)
    if args.background:
        background = read_image(args.background)
    poses = PoseSet.load(args.poses) if args.poses else None

    def factory():
        return Matcher(camera, body, refine=not args.no_refine, track=not args.no_track, poses=poses, config=_match_config(args),
                       working_width=args.width, cache_dir=args.cache_dir)

    state = ServerState(matcher_factory=factory, capture=capture,
                        pose_filter=PoseFilter(min_cutoff=args.smooth_cutoff, beta=args.smooth_beta) if args.smooth else None,
                        token=args.token, max_frames=args.max_frames)
    print("preparing the matcher (the first run builds the template library)...", file=sys.stderr)
    state.matcher = factory()
    if background is not None:
        state.set_background(background)
    recorder = None  # last: the recordings are opened (and, with --force, replaced) only once all else is ready
    if any(getattr(args, o) for o in ("record_jsonl", "record_csv", "record_bvh", "record_video")):
        recorder = Recorder(body=body, fps=args.fps, jsonl=args.record_jsonl, csv_path=args.record_csv,
                            bvh=args.record_bvh, video=args.record_video)
    state.recorder = recorder
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"warning: serving on {args.host}: anyone who can reach this machine can watch the camera"
              + ("" if args.token else "; consider --token"), file=sys.stderr)

    def ready(port):
        print(f"serving http://{args.host}:{port}/ (source {source}; Ctrl-C stops)", flush=True)

    run_server(state, sock=listener, ready=ready)
    if recorder is not None:
        print(f"recorded {recorder.count} frames", file=sys.stderr)
    return 0


def cmd_info(args) -> int:
    from .gpu.device import print_info

    print_info()
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="armpose-gpu", description="Arm pose estimation by GPU template matching.")
    sub = p.add_subparsers(dest="command", required=True)

    def matching_options(p):
        p.add_argument("--no-refine", action="store_true", help="best template only (no section-2.6 refinement)")
        p.add_argument("--no-track", action="store_true", help="full search on every frame")
        p.add_argument("--refine-model", choices=("bone", "silhouette"), default="bone",
                       help="refinement's model images: drawn bones (default, fast) or rendered silhouettes (6x slower)")
        p.add_argument("--width", type=int, default=640, help="working width in pixels (default 640)")
        p.add_argument("--cache-dir", help="where template libraries are kept (default: ~/.cache/armpose-gpu or $ARMPOSE_GPU_CACHE)")

    d = sub.add_parser("demo", help="render held-out motion capture as a synthetic video, run the matcher on it, print accuracy and speed")
    d.add_argument("-o", "--out", default="armpose-demo", help="output folder (default: ./armpose-demo)")
    d.add_argument("--frames", type=int, default=60, help="number of frames (default 60)")
    d.add_argument("--step", type=int, default=2, help="take every step-th frame of the 30 fps clip (default 2)")
    d.add_argument("--size", type=_size, default=(640, 480), help="frame size WIDTHxHEIGHT (default 640x480)")
    d.add_argument("--noise", type=float, default=2.0, help="sensor noise sigma in grey levels (default 2)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    matching_options(d)
    d.set_defaults(func=cmd_demo)

    r = sub.add_parser("run", help="estimate arm poses in a video file (or a folder of images)")
    r.add_argument("video", help="video file or folder of images")
    r.add_argument("--camera", required=True, help="camera.json (from armpose-gpu calibrate)")
    r.add_argument("--body", help="body.json (default: adult defaults)")
    r.add_argument("--background", required=True, help="an image of the scene without the subject")
    r.add_argument("--poses", help="poses.npz (default: the shipped CMU pose set)")
    r.add_argument("-o", "--out", required=True, help="JSON lines output, one result per frame")
    r.add_argument("--overlay", help="write a video with the fitted arms drawn on it (.mp4)")
    r.add_argument("--csv", help="also write the joint angles as CSV")
    r.add_argument("--bvh", help="also write the arm motion as BVH (Blender and other animation tools import it)")
    r.add_argument("--smooth", action="store_true", help="One Euro filter the estimates before writing them")
    r.add_argument("--smooth-cutoff", type=float, default=1.0, help="One Euro min cut-off in Hz (default 1)")
    r.add_argument("--smooth-beta", type=float, default=0.05, help="One Euro speed coefficient (default 0.05)")
    r.add_argument("--force", action="store_true", help="replace existing output files")
    matching_options(r)
    r.set_defaults(func=cmd_run)

    ps = sub.add_parser("poses", help="build a pose set from BVH motion-capture clips")
    ps.add_argument("clips", nargs="+", help="BVH files")
    ps.add_argument("-o", "--out", required=True, help="output .npz")
    ps.add_argument("--n", type=int, default=4796, help="number of poses (default 4796, as in the paper)")
    ps.add_argument("--no-mirror", action="store_true", help="do not add the left-right mirror of each frame")
    ps.add_argument("--seed", type=int, default=0)
    ps.add_argument("--force", action="store_true", help="replace an existing output file")
    ps.set_defaults(func=cmd_poses)

    bl = sub.add_parser("build-library", help="render and grade the template library (cached)")
    bl.add_argument("--camera", required=True, help="camera.json (from armpose-gpu calibrate)")
    bl.add_argument("--body", help="body.json (default: adult defaults)")
    bl.add_argument("--poses", help="poses.npz (default: the shipped CMU pose set)")
    bl.add_argument("--width", type=int, help="working width in pixels (default: the camera's full width)")
    bl.add_argument("--cache-dir", help="where libraries are kept (default: ~/.cache/armpose-gpu or $ARMPOSE_GPU_CACHE)")
    bl.set_defaults(func=cmd_build_library)

    ct = sub.add_parser("calibration-target", help="write the printable pages and the description of a calibration box")
    ct.add_argument("-o", "--out", default="calibration-box", help="output folder")
    ct.add_argument("--size", type=float, nargs=3, default=(0.5, 0.5, 0.5), metavar=("W", "H", "D"), help="box size in metres (default 0.5 0.5 0.5)")
    ct.add_argument("--grid", type=int, nargs=2, default=(3, 3), metavar=("COLS", "ROWS"), help="markers per face (default 3 3)")
    ct.add_argument("--centre", type=float, nargs=3, default=(0.0, 0.25, 0.0), metavar=("X", "Y", "Z"), help="box centre in world metres")
    ct.add_argument("--yaw", type=float, default=40.0, help="box rotation about +Y in degrees (default 40: two side faces seen)")
    ct.add_argument("--dpi", type=float, default=150.0, help="resolution of the printable pages")
    ct.add_argument("--force", action="store_true")
    ct.set_defaults(func=cmd_calibration_target)

    ca = sub.add_parser("calibrate", help="find the camera matrix C from images of the calibration box (or a CSV of 3D-2D points)")
    ca.add_argument("images", nargs="*", help="image(s) of the box from the fixed camera")
    ca.add_argument("--box", help="box.json from calibration-target")
    ca.add_argument("--csv", help="instead of images: X,Y,Z,x,y correspondences measured by hand")
    ca.add_argument("--image-size", type=int, nargs=2, metavar=("W", "H"), help="frame size for --csv")
    ca.add_argument("-o", "--out", required=True, help="camera.json to write")
    ca.add_argument("--show", help="write a check image with the detected and reprojected points")
    ca.add_argument("--force", action="store_true")
    ca.set_defaults(func=cmd_calibrate)

    be = sub.add_parser("bench", help="time every kernel and match_frame against NumPy and the adapter's ceilings")
    be.add_argument("--size", type=_size, default=(640, 480), help="working resolution (default 640x480)")
    be.add_argument("--poses", type=int, default=64, help="poses per batch for the render and chain kernels")
    be.add_argument("--candidates", type=int, default=512, help="candidates for the eq.(2) kernel")
    be.add_argument("--frames", type=int, default=20, help="frames for match_frame")
    be.add_argument("--repeat", type=int, default=5, help="timed repetitions per kernel (after one warm-up)")
    be.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test (seconds)")
    be.add_argument("--json", help="also write the results as JSON")
    be.add_argument("--compare", nargs=2, metavar=("A.json", "B.json"), help="print the ratios between two runs")
    be.set_defaults(func=cmd_bench)

    sv = sub.add_parser("serve", help="live camera to arm poses: a web page, a WebSocket stream of results, exports")
    sv.add_argument("--source", help="camera index, device path, video file, stream URL, or 'synthetic' (default: camera 0 if attached, else synthetic)")
    sv.add_argument("--camera", help="camera.json (needed for a real source)")
    sv.add_argument("--body", help="body.json (default: adult defaults)")
    sv.add_argument("--poses", help="poses.npz (default: the shipped CMU pose set)")
    sv.add_argument("--background", help="an image of the scene without the subject (or POST /background later)")
    sv.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    sv.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    sv.add_argument("--token", help="require this token (?token= or Authorization: Bearer) for everything but /health")
    sv.add_argument("--no-loop", action="store_true", help="do not loop a video file source")
    sv.add_argument("--record-jsonl", help="record the results as JSON lines")
    sv.add_argument("--record-csv", help="record the joint angles as CSV")
    sv.add_argument("--record-bvh", help="record the arm motion as BVH (written when the server stops)")
    sv.add_argument("--record-video", help="record the overlay video (.mp4)")
    sv.add_argument("--fps", type=float, default=30.0, help="frame rate written into the BVH and video (default 30)")
    sv.add_argument("--smooth", action="store_true", help="One Euro filter the estimates (off: the raw stream)")
    sv.add_argument("--smooth-cutoff", type=float, default=1.0, help="One Euro min cut-off in Hz (default 1)")
    sv.add_argument("--smooth-beta", type=float, default=0.05, help="One Euro speed coefficient (default 0.05)")
    sv.add_argument("--max-frames", type=int, help="stop after this many results (tests, benchmarks)")
    sv.add_argument("--force", action="store_true", help="replace existing recording files")
    matching_options(sv)
    sv.set_defaults(func=cmd_serve)

    i = sub.add_parser("info", help="print the wgpu adapter in use")
    i.set_defaults(func=cmd_info)
    return p


def main(argv: list[str] | None = None) -> int:
    from .calibration import CalibrationError
    from .gpu.device import GPUUnavailableError

    args = build_parser().parse_args(argv)
    for opt in ("frames", "step"):
        if getattr(args, opt, 1) <= 0:
            print(f"armpose-gpu: error: --{opt} must be positive", file=sys.stderr)
            return 2
    try:
        return args.func(args)
    except (CliError, ValueError, CalibrationError, GPUUnavailableError) as exc:
        print(f"armpose-gpu: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
