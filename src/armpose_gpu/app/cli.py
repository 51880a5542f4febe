"""The ``armpose-gpu`` command line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .outputs import VIDEO_SUFFIXES

__all__ = ["main"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and examples as written; every option's default shown (unless its help says it)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error on one line (with where to look) and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind, *, low=None, high=None, low_open=False, what=""):
    """An argparse type: a finite ``kind`` (int or float) in [low, high] (``low_open``: above low)."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}{what}, got {text!r}") from None
        if kind is float and not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if low is not None and (v <= low if low_open else v < low):
            raise argparse.ArgumentTypeError(f"must be {'above' if low_open else 'at least'} {low}{what}, got {text!r}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be at most {high}{what}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


_positive_int = _number(int, low=1)
_count = _number(int, low=0)
_positive_float = _number(float, low=0, low_open=True)
_nonnegative_float = _number(float, low=0)
_width = _number(int, low=64, high=8192, what=" pixels")
_port = _number(int, low=0, high=65535)
_fps = _number(float, low=0, low_open=True, high=1000.0, what=" frames/s")
_cutoff = _number(float, low=0, low_open=True, high=1000.0, what=" Hz")
_beta = _number(float, low=0, high=1000.0)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w < 128 or h < 96 or w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError(f"size must be from 128x96 to 8192x8192, got {text!r}")
    return w, h


def _prepare_output_dir(path: Path, force: bool, command: str = "the command") -> None:
    import os

    if path.exists() and not path.is_dir():
        raise CliError(f"{path} exists and is not a folder; choose another --out")
    if path.exists() and any(path.iterdir()) and not force:
        raise CliError(f"{path} is not empty; choose another --out, or pass --force to overwrite the files {command} writes there")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create the output folder {path}: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise CliError(f"the output folder {path} is not writable; choose another --out")


def _no_repeats(option: str, paths) -> None:
    """Refuse the same input file given twice (it would count twice: frames of a clip, photos of a placement)."""
    seen = {}
    for p in paths:
        key = Path(p).resolve()
        if key in seen:
            raise CliError(f"{option}: {p} is given twice (also as {seen[key]}); give each file once")
        seen[key] = p


def _plan_outputs(args, outputs: dict, inputs=(), videos=()) -> dict:
    """The command's outputs checked before any work (see :mod:`.outputs`): option -> Path or None."""
    from .outputs import plan_outputs

    planned = plan_outputs(outputs, inputs=inputs, force=getattr(args, "force", False), videos=videos)
    return {k: (v.path if v is not None else None) for k, v in planned.items()}


def process_video(matcher, source, *, jsonl: Path | None, overlay: Path | None, truth=None, label: str = "matching",
                  csv_path: Path | None = None, bvh: Path | None = None, smooth=None, allow_partial: bool = False):
    """Run ``matcher`` over every frame of ``source``; returns (results, seconds per frame).

    The outputs replace their targets only when every frame was processed: an
    error, or a video that decodes to fewer frames than its container says
    (unless ``allow_partial``), leaves the targets as they were.
    """
    from .exports import Recorder
    from .overlay import draw_result
    from .progress import ProgressBar

    bar = ProgressBar(label, "frames")
    results, times = [], []
    rec = Recorder(body=matcher.body, fps=source.fps, jsonl=jsonl, csv_path=csv_path, bvh=bvh, video=overlay)
    committed = False
    try:
        for i, frame in enumerate(source):
            t = time.perf_counter()
            r = matcher.match_frame(frame)
            times.append(time.perf_counter() - t)
            if smooth is not None:
                r = smooth(r, i / source.fps, matcher.body, matcher.frame_camera)
            results.append(r)
            drawn = None
            if overlay:
                fps = 1.0 / np.median(times[-30:]) if times else None
                drawn = draw_result(frame, r, fps=fps, truth2d=None if truth is None else truth[i],
                                    segmentation=matcher.last_segmentation, camera=matcher.frame_camera)
            rec.write(r, time=i / source.fps, overlay=drawn)
            bar(i + 1, source.count or i + 1)
        expected = source.count
        # containers estimate their frame count; one frame short is within that estimate
        if expected is not None and len(results) < expected - 1:
            from .progress import end_line

            end_line()
            if not allow_partial:
                raise CliError(f"{source.path} decoded to {len(results)} of the {expected} frames its container lists "
                               "(a truncated or damaged file); nothing was written. Pass --allow-partial to keep the "
                               "frames that decode")
            print(f"warning: {source.path} decoded to {len(results)} of the {expected} frames its container lists; "
                  "kept them (--allow-partial)", file=sys.stderr)
        rec.close()
        committed = True
    finally:
        if not committed:
            rec.close(commit=False)
    if results and (source.count is None or len(results) < source.count):
        bar(len(results), len(results))
    return results, times


def _make_matcher(args, camera, body, poses=None):
    from ..matching.matcher import Matcher
    from .progress import ProgressBar

    return Matcher(camera, body, refine=not args.no_refine, track=not args.no_track, poses=poses, config=_match_config(args),
                   working_width=args.width, cache_dir=args.cache_dir, progress=ProgressBar("building templates", "templates"))


def _match_config(args):
    from ..matching.config import MatchConfig

    return MatchConfig(refine_model=args.refine_model)


def cmd_run(args) -> int:
    from ..model.body import BodyModel
    from ..camera.camera import Camera
    from ..poses.poseset import PoseSet
    from .video import FrameSource, read_image

    out = _plan_outputs(args, {"-o": args.out, "--overlay": args.overlay, "--csv": args.csv, "--bvh": args.bvh},
                        inputs=[args.video, args.camera, args.body, args.background, args.poses], videos=("--overlay",))
    jsonl, overlay, csv_path, bvh = out["-o"], out["--overlay"], out["--csv"], out["--bvh"]
    camera = Camera.load(args.camera)
    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else None
    background = read_image(args.background)
    source = FrameSource(args.video)
    matcher = _make_matcher(args, camera, body, poses)
    matcher.set_background(background)
    smooth = None
    if args.smooth:
        from .smoothing import PoseFilter

        smooth = PoseFilter(min_cutoff=args.smooth_cutoff, beta=args.smooth_beta)
    try:
        results, times = process_video(matcher, source, jsonl=jsonl, overlay=overlay, csv_path=csv_path, bvh=bvh, smooth=smooth,
                                       allow_partial=args.allow_partial)
    finally:
        source.close()
    if not results:
        raise CliError(f"{args.video} gave no frames")
    found = np.mean([[a.found for a in r.arms] for r in results], axis=0)
    print(f"{len(results)} frames: left arm found in {found[0]:.0%}, right arm in {found[1]:.0%}; "
          f"{1.0 / np.median(times):.1f} frames/s (median)")
    print(f"poses: {jsonl}" + "".join(f"\n{k}: {v}" for k, v in (("overlay", overlay), ("csv", csv_path), ("bvh", bvh)) if v))
    return 0


def _add_run(sub) -> None:
    c = _command(sub, "run", "estimate arm poses in a video file (or a folder of images)",
                 "Estimates both arms' joint angles in every frame of a video (or of a folder of images, sorted by\n"
                 "name) and writes one JSON line per frame; optionally CSV, BVH and an overlay video. Outputs are\n"
                 "written to temporary files and replace their targets only when every frame was processed.",
                 "  armpose-gpu run clip.mp4 --camera camera.json --background bg.png -o poses.jsonl\n"
                 "  armpose-gpu run frames/ --camera camera.json --background bg.png -o poses.jsonl \\\n"
                 "      --overlay overlay.mp4 --csv angles.csv --bvh arms.bvh --smooth")
    c.add_argument("video", help="video file or folder of images")
    c.add_argument("--camera", required=True, help="camera.json (from armpose-gpu calibrate)")
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument("--background", required=True, help="an image of the scene without the subject")
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    c.add_argument("-o", "--out", required=True, help="JSON lines output, one result per frame")
    c.add_argument("--overlay", help=f"write a video with the fitted arms drawn on it ({', '.join(VIDEO_SUFFIXES)})")
    c.add_argument("--csv", help="also write the joint angles as CSV")
    c.add_argument("--bvh", help="also write the arm motion as BVH (Blender and other animation tools import it)")
    c.add_argument("--smooth", action="store_true", help="One Euro filter the estimates before writing them")
    c.add_argument("--smooth-cutoff", type=_cutoff, default=1.0, help="One Euro min cut-off in Hz")
    c.add_argument("--smooth-beta", type=_beta, default=0.05, help="One Euro speed coefficient")
    c.add_argument("--allow-partial", action="store_true",
                   help="keep the results of a video that decodes to fewer frames than its container lists")
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    _matching_options(c)
    c.set_defaults(func=cmd_run)


def cmd_demo(args) -> int:
    from .outputs import staged_folder

    out = Path(args.out)
    _prepare_output_dir(out, args.force, "the demo")
    with staged_folder(out) as work:  # the demo's files replace those in out together, when it succeeds
        return _demo_in(args, out, work)


def _demo_in(args, out: Path, work: Path) -> int:
    from importlib import resources

    import cv2

    from ..model.body import BodyModel
    from ..eval.metrics import ArmErrors, arm_errors, summarise
    from ..gpu.device import get_gpu
    from ..model.mesh import body_mesh
    from ..poses.mocap import read_bvh, retarget
    from ..model.solids import Label
    from ..eval.scene import SceneRenderer
    from ..camera import default_camera
    from .video import FrameSource

    camera = default_camera(args.size)
    body = BodyModel()
    gpu = get_gpu()
    print(f"adapter: {gpu.info.get('device')} ({gpu.info.get('backend_type')})")

    # 1. a synthetic video of held-out motion capture (not in the shipped pose set)
    with resources.as_file(resources.files("armpose_gpu").joinpath("data/demo_heldout.bvh")) as clip:
        truth = retarget(read_bvh(clip))[:: args.step][: args.frames]
    scene = SceneRenderer(camera, body, noise_sigma=args.noise, seed=args.seed)
    camera.save(work / "camera.json")
    body.save(work / "body.json")
    cv2.imwrite(str(work / "background.png"), scene.background)
    video = work / "demo.mkv"  # FFV1: lossless, so the matcher sees the rendered pixels
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 30.0 / args.step, camera.image_size)
    if not writer.isOpened():
        raise CliError(f"OpenCV cannot write {video} (no FFV1 encoder in this OpenCV build)")
    truth2d, visible = [], []
    with open(work / "truth.jsonl", "w") as f:
        for fr in scene.render_sequence(truth):
            writer.write(fr.frame)
            truth2d.append(fr.joints2d)
            visible.append(tuple(bool((fr.labels == lab).sum() >= 30) for lab in (Label.LEFT, Label.RIGHT)))
            f.write(json.dumps({"frame": fr.index, "pose": fr.pose.tolist(), "joints2d": fr.joints2d.tolist(),
                                "joints3d": fr.joints3d.tolist()}) + "\n")
    writer.release()
    body_mesh(body, truth[0]).export(work / "body.glb")
    print(f"rendered {len(truth)} frames of held-out motion capture at {camera.image_size[0]}x{camera.image_size[1]} -> {out / video.name}")

    # 2. the main job on it, exactly as `armpose-gpu run` does
    matcher = _make_matcher(args, camera, body)
    matcher.set_background(cv2.imread(str(work / "background.png")))
    source = FrameSource(video)
    results, times = process_video(matcher, source, jsonl=work / "poses.jsonl", overlay=work / "overlay.mp4", truth=truth2d)
    source.close()

    errors = [ArmErrors(), ArmErrors()]
    for t, r, vis in zip(truth, results, visible):
        arm_errors(errors, t, r.pose_array(), body, camera, vis)
    print(f"accuracy on {len(results)} frames (refine={not args.no_refine}, track={not args.no_track}):")
    for s, side in enumerate(("left", "right")):
        m = summarise(errors[s])
        def f(v):  # None: the arm was found in no frame
            return "n/a" if v is None else f"{v:.1f}"

        print(f"  {side:5s} arm: found {m['found_rate']:.0%}, wrist error {f(m['wrist_2d_px']['median'])} px median "
              f"({f(m['wrist_2d_px']['p90'])} p90), elbow error {f(m['elbow_2d_px']['median'])} px, "
              f"elbow angle error {f(m['elbow_angle_deg']['median'])} deg median")
    steady = times[1:] if len(times) > 1 else times
    print(f"speed: {1.0 / np.median(steady):.1f} frames/s median ({np.median(steady) * 1e3:.0f} ms per frame) on {gpu.info.get('device')}")
    print("wrote:")
    for name in ("demo.mkv", "background.png", "camera.json", "body.json", "truth.jsonl", "poses.jsonl", "overlay.mp4", "body.glb"):
        print(f"  {out / name}")
    return 0


def _add_demo(sub) -> None:
    c = _command(sub, "demo", "render held-out motion capture as a synthetic video, run the matcher on it, print accuracy and speed",
                 "Renders a held-out CMU clip (motion the template library has never seen) as a video, runs\n"
                 "`armpose-gpu run`'s code path on it and prints the accuracy against the truth and the frame rate.",
                 "  armpose-gpu demo\n  armpose-gpu demo -o demo2 --frames 120 --size 1280x720")
    c.add_argument("-o", "--out", default="armpose-demo", help="output folder")
    c.add_argument("--frames", type=_positive_int, default=60, help="number of frames")
    c.add_argument("--step", type=_positive_int, default=2, help="take every step-th frame of the 30 fps clip")
    c.add_argument("--size", type=_size, default="640x480", help="frame size WIDTHxHEIGHT")
    c.add_argument("--noise", type=_nonnegative_float, default=2.0, help="sensor noise sigma in grey levels")
    c.add_argument("--seed", type=_count, default=0, help="seed of the sensor noise")
    c.add_argument("--force", action="store_true", help="write into a non-empty output folder (replacing the demo's own files)")
    _matching_options(c)
    c.set_defaults(func=cmd_demo)


def cmd_poses(args) -> int:
    from ..poses.poseset import PoseSet

    from ..poses.mocap import read_joint_map
    from .outputs import OutputFile

    _no_repeats("clips", args.clips)
    if Path(args.out).suffix.lower() != ".npz":
        raise CliError(f"-o {args.out}: a pose set is written as .npz; give a name such as poses.npz")
    out = _plan_outputs(args, {"-o": args.out}, inputs=[*args.clips, args.joint_map])["-o"]
    joint_map = read_joint_map(args.joint_map) if args.joint_map else None
    ps = PoseSet.from_clips(args.clips, n=args.n, mirror=not args.no_mirror, seed=args.seed, joint_map=joint_map)
    ps.provenance["generator"] = "armpose-gpu poses"
    with OutputFile(out) as temp:
        ps.save(temp)
    print(f"{len(ps)} poses from {len(args.clips)} clip(s) ({ps.provenance['candidates']} candidate frames) -> {out}")
    if len(ps) < args.n:
        print(f"note: only {len(ps)} distinct poses inside the joint limits, fewer than the {args.n} asked for")
    return 0


def _add_poses(sub) -> None:
    c = _command(sub, "poses", "build a pose set from BVH motion-capture clips",
                 "Retargets BVH clips to the 8-DOF arm model, drops poses outside the joint limits and samples\n"
                 "N distinct poses (farthest-point sampling); the pose set records where it came from.",
                 "  armpose-gpu poses walk.bvh dance.bvh.gz -o poses.npz\n"
                 "  armpose-gpu poses rig.bvh -o poses.npz --n 2000 --joint-map map.json")
    c.add_argument("clips", nargs="+", help="BVH files (.bvh or .bvh.gz)")
    c.add_argument("-o", "--out", required=True, help="output .npz")
    c.add_argument("--n", type=_positive_int, default=4796, help="number of poses (4796 as in the paper)")
    c.add_argument("--no-mirror", action="store_true", help="do not add the left-right mirror of each frame")
    c.add_argument("--joint-map", help='JSON naming the arm joints of another skeleton, e.g. {"left shoulder": "LeftArm"} '
                   "(keys: left/right shoulder, elbow, wrist)")
    c.add_argument("--seed", type=_count, default=0, help="seed of the sampling's first pose")
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.set_defaults(func=cmd_poses)


def _load_inputs(args):
    from ..model.body import BodyModel
    from ..camera.camera import Camera
    from ..poses.poseset import PoseSet

    camera = Camera.load(args.camera)
    if camera.image_size is None:
        raise CliError(f"{args.camera} has no image_size; add \"image_size\": [width, height] to it")
    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else PoseSet.default()
    return camera, body, poses


def cmd_build_library(args) -> int:
    from ..matching.matcher import Matcher
    from .progress import ProgressBar

    camera, body, poses = _load_inputs(args)
    bar = ProgressBar("building templates", "templates")
    # the matcher's own rule for the working resolution, so `run`, `demo` and `serve` find this library
    matcher = Matcher(camera, body, poses=poses, refine=False, track=False, working_width=args.width,
                      cache_dir=args.cache_dir, progress=bar)
    lib, path, built, cam = matcher.library, matcher.library_path, matcher.library_built, matcher.work_camera
    size = path.stat().st_size
    what = f"built in {lib.build_seconds:.1f} s ({len(lib) / max(lib.build_seconds, 1e-9):.0f} templates/s)" if built else "was already cached (same camera, body, poses and radii)"
    print(f"{len(lib)} templates ({len(poses)} poses x 2 arms) at {cam.image_size[0]}x{cam.image_size[1]} {what}")
    print(f"library: {path} ({size / 1e6:.1f} MB on disk, {lib.nbytes / 1e6:.1f} MB in memory)")
    return 0


def _add_build_library(sub) -> None:
    c = _command(sub, "build-library", "render and grade the template library (cached)",
                 "Renders and grades both arms of every pose for a camera and body, and caches the library where\n"
                 "`run`, `demo` and `serve` look it up (the same working width rule as theirs).",
                 "  armpose-gpu build-library --camera camera.json\n"
                 "  armpose-gpu build-library --camera camera.json --body body.json --poses poses.npz --width 480")
    c.add_argument("--camera", required=True, help="camera.json (from armpose-gpu calibrate)")
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    _library_options(c)
    c.set_defaults(func=cmd_build_library)


def cmd_calibration_target(args) -> int:
    import cv2

    from ..camera.calibration import CalibrationBox

    out = Path(args.out)
    # everything is checked and drawn before anything is written
    box = CalibrationBox(size=tuple(args.size), grid=tuple(args.grid), centre=tuple(args.centre), yaw_deg=args.yaw)
    px_per_m = args.dpi / 0.0254
    pages = {}
    for face in box.faces:
        cell, _, _ = box._cell(face)
        side = cell * box.marker_fraction * px_per_m
        w, h = box.face_size(face)
        if w * h * px_per_m**2 > 200e6:
            raise CliError(f"at --dpi {args.dpi:g} the {face} page would be {w * px_per_m:.0f} x {h * px_per_m:.0f} px, "
                           "over 200 megapixels; lower --dpi (150-300 is plenty) or the box --size")
        if side < 28:
            raise CliError(f"at --dpi {args.dpi:g} the markers would be {side:.0f} px wide, too few to print sharply "
                           "(at least 28, 4 per marker bit): raise --dpi or the box --size")
        pages[face] = box.page_image(face, px_per_m)
    from .outputs import staged_folder

    _prepare_output_dir(out, args.force, "calibration-target")
    with staged_folder(out) as work:  # box.json and the pages replace those in out together
        box.save(work / "box.json")
        for face in box.faces:
            if not cv2.imwrite(str(work / f"face_{face}.png"), pages[face]):
                raise CliError(f"OpenCV could not write the page {out / f'face_{face}.png'}")
    print(f"box {box.size[0]} x {box.size[1]} x {box.size[2]} m, {box.dictionary}, {box.grid[0]}x{box.grid[1]} markers per face")
    for face in box.faces:
        w, h = box.face_size(face)
        path = out / f"face_{face}.png"
        print(f"  {path}: print at exactly {w * 1000:.0f} x {h * 1000:.0f} mm ({args.dpi:g} dpi) and glue on the {face} face")
    print(f"  {out / 'box.json'}: the box description (edit centre / yaw_deg / placements to where the box stands)")
    return 0


def _add_calibration_target(sub) -> None:
    c = _command(sub, "calibration-target", "write the printable pages and the description of a calibration box",
                 "Writes one printable page of ArUco markers per face of the calibration box (face_front.png,\n"
                 "face_top.png, face_left.png, face_right.png) and box.json, the box's description that\n"
                 "`armpose-gpu calibrate` reads (every field written; edit centre, yaw_deg and placements to where\n"
                 "the box stands, docs/calibration.md). Nothing is written when an option is out of range.",
                 "  armpose-gpu calibration-target -o calibration-box\n"
                 "  armpose-gpu calibration-target -o box40 --size 0.4 0.4 0.4 --grid 2 2 --dpi 300")
    c.add_argument("-o", "--out", default="calibration-box", help="output folder")
    c.add_argument("--size", type=_number(float, low=0.05, high=5.0, what=" metres"), nargs=3, default=(0.5, 0.5, 0.5),
                   metavar=("W", "H", "D"), help="box width (X), height (Y), depth (Z) in metres")
    c.add_argument("--grid", type=_number(int, low=1, high=20), nargs=2, default=(3, 3), metavar=("COLS", "ROWS"),
                   help="markers per face")
    c.add_argument("--centre", type=_number(float, low=-10.0, high=10.0, what=" metres"), nargs=3, default=(0.0, 0.25, 0.0),
                   metavar=("X", "Y", "Z"), help="box centre in world metres (origin: the subject's waist centre)")
    c.add_argument("--yaw", type=_number(float, low=-360.0, high=360.0, what=" degrees"), default=40.0,
                   help="box rotation about +Y in degrees (40: two side faces seen)")
    c.add_argument("--dpi", type=_number(float, low=0, low_open=True, high=2400.0, what=" dpi"), default=150.0,
                   help="resolution of the printable pages")
    c.add_argument("--force", action="store_true", help="write into a non-empty output folder (replacing its box files)")
    c.set_defaults(func=cmd_calibration_target)


def _show_paths(show: str, n: int) -> list[Path]:
    """One check image per photo: the name itself for one photo, NAME_0.png, NAME_1.png, ... for several."""
    show = Path(show)
    if n <= 1:
        return [show]
    return [show.with_name(f"{show.stem}_{k}{show.suffix or '.png'}") for k in range(n)]


def _draw_check(img, result, k, box) -> np.ndarray:
    """Photo ``k`` with its detected corners (blue), their reprojection through the fitted lens (green; red
    over 1 px) and the box's edges (yellow)."""
    import cv2

    def pt(v):
        return tuple(int(round(c)) for c in v)

    cam = result.camera
    mine = np.ones(len(result.points3d), bool) if result.photos is None else result.photos == k
    for p, e in zip(cam.project(result.points3d[mine], distort=True), result.errors[mine]):
        cv2.circle(img, pt(p), 3, (0, 255, 0) if e < 1 else (0, 0, 255), 1, cv2.LINE_AA)
    for q in result.points2d[mine]:
        cv2.drawMarker(img, pt(q), (255, 0, 0), cv2.MARKER_CROSS, 6, 1)
    if box is not None:
        for a, b in box.edges():
            s = np.linspace(0, 1, 24)[:, None]
            line = cam.project(a + s * (b - a), distort=True)  # curved through the lens
            cv2.polylines(img, [np.round(line).astype(np.int32).reshape(-1, 1, 2)], False, (0, 255, 255), 1, cv2.LINE_AA)
    return img


def cmd_calibrate(args) -> int:
    import cv2

    from ..camera.calibration import CalibrationBox, CalibrationError, calibrate, calibrate_images, read_correspondences
    from .video import read_image

    from .outputs import OutputFile

    _no_repeats("images", args.images)
    inputs = [*args.images, args.box, args.csv]
    n_shows = (1 if args.csv else len(args.images)) if args.show else 0
    if args.show and Path(args.show).suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"):
        raise CliError(f"--show {args.show}: check images are written as .png (or .jpg); give a name such as check.png")
    shows = _show_paths(args.show, n_shows) if args.show else []
    planned = _plan_outputs(args, {"-o": args.out, **{f"--show ({p.name})": p for p in shows}}, inputs=inputs)
    out = planned["-o"]
    distortion = not args.no_distortion
    if args.csv:
        if args.images or args.box:
            raise CliError("give either photos with --box or --csv points, not both")
        if not args.image_size:
            raise CliError("--csv needs --image-size W H, the frame size the pixels were measured in "
                           "(camera.json records it, and the fit is checked against it)")
        X, x = read_correspondences(args.csv)
        size = tuple(args.image_size)
        images, boxes = [], []
        result = calibrate(X, x, image_size=size, distortion=distortion)
    else:
        if not args.box:
            raise CliError("give --box BOX_FILE (from armpose-gpu calibration-target) or --csv POINTS")
        if not args.images:
            raise CliError("give at least one image of the calibration box")
        box = CalibrationBox.load(args.box)
        images = [read_image(p, strict=True) for p in args.images]  # a truncated photo is refused
        result = calibrate_images(images, box, distortion=distortion, names=[Path(p).name for p in args.images])
        boxes = box.placed() if len(box.placed()) > 1 else box.placed() * len(images)
    problems = result.problems(boxes[:1] if len(set(map(id, boxes))) == 1 else boxes, max_rms=args.max_rms)
    if problems:
        why = ("the fit is implausible: " + "; ".join(problems) + ". Check that the photos are given in the order of "
               "box.json's placements (one photo per placement), that box.json lists every placement the box was moved "
               "to, and its size (docs/calibration.md)")
        if not args.accept_implausible:  # refused on one line: the report of a fit that is not a camera means nothing
            raise CalibrationError(why + "; nothing was written (--accept-implausible writes it anyway)")
    print(result.summary())
    if result.n_outliers:
        bad = np.flatnonzero(result.outliers)
        print(f"outliers (left out): points {bad.tolist()[:20]}{' ...' if len(bad) > 20 else ''} with errors "
              f"{np.round(result.errors[bad][:20], 2).tolist()} px")
    if problems:
        print(f"warning: {why}; written anyway (--accept-implausible)")
    for w in result.warnings:
        print(f"warning: {w}")
    if result.rms > 1.0 and not problems:
        print("warning: the reprojection error is large; see docs/calibration.md (focus, flat pages, the box file's placement)")
    files = []  # every file is drawn and written to its temporary first, then all are moved into place
    try:
        camera_file = OutputFile(out, "-o")
        files.append(camera_file)
        result.camera.save(camera_file.open_temp())
        if shows:
            if not images:
                w, h = result.camera.image_size or (int(np.ceil(result.points2d[:, 0].max())) + 1, int(np.ceil(result.points2d[:, 1].max())) + 1)
                images = [np.zeros((h, w, 3), np.uint8)]
            for k, (path, img) in enumerate(zip(shows, images)):
                check = OutputFile(path, "--show")
                files.append(check)
                if not cv2.imwrite(str(check.open_temp()), _draw_check(img.copy(), result, k, boxes[k] if boxes else None)):
                    raise CliError(f"--show {path}: OpenCV could not write the check image")
        for f in files:
            f.commit()
    finally:
        for f in files:
            f.discard()
    print(f"camera: {out}")
    if shows:
        print(f"check image{'s' if len(shows) > 1 else ''}: {', '.join(map(str, shows))} "
              "(blue: detected, green: reprojected, red: over 1 px off, yellow: box edges)")
    return 0


def _add_calibrate(sub) -> None:
    c = _command(sub, "calibrate", "find the camera matrix C and the lens distortion from images of the calibration box (or a CSV of 3D-2D points)",
                 "Detects the box's markers in each photo, fits C (3x4, world metres -> pixels) and the lens\n"
                 "distortion k1 k2 p1 p2 k3, and prints the reprojection RMS, the expected error in the working\n"
                 "volume and what the photos leave under-determined. Photo i shows the box at box.json's placement i.\n"
                 "Refused, with nothing written: a photo that does not decode completely, a box.json that does not\n"
                 "match its schema, a fit that cannot be a real camera (RMS over --max-rms, a non-positive focal\n"
                 "length, the camera inside the box, ...; --accept-implausible writes it anyway). docs/calibration.md.",
                 "  armpose-gpu calibrate p0.jpg p1.jpg p2.jpg p3.jpg --box calibration-box/box.json -o camera.json\n"
                 "  armpose-gpu calibrate photo.png --box box.json -o camera.json --show check.png --no-distortion\n"
                 "  armpose-gpu calibrate --csv points.csv --image-size 1280 720 -o camera.json")
    c.add_argument("images", nargs="*", help="photo(s) of the box from the fixed camera, one per placement in box.json, in order")
    c.add_argument("--box", help="box.json from calibration-target")
    c.add_argument("--csv", help="instead of images: X,Y,Z,x,y correspondences measured by hand")
    c.add_argument("--image-size", type=_number(int, low=16, high=16384), nargs=2, metavar=("W", "H"), help="frame size for --csv")
    c.add_argument("-o", "--out", required=True, help="camera.json to write")
    c.add_argument("--show", help="write check images with each photo's detected and reprojected points: this name for "
                   "one photo, NAME_0.png, NAME_1.png, ... (one per photo, in order) for several")
    c.add_argument("--no-distortion", action="store_true", help="fit the paper's 3x4 C only (no lens distortion)")
    c.add_argument("--max-rms", type=_positive_float, default=2.0, help="refuse a fit whose reprojection RMS is above this (pixels)")
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.add_argument("--accept-implausible", action="store_true",
                   help="write a fit that fails the plausibility checks (RMS over --max-rms, a non-positive focal length, ...)")
    c.set_defaults(func=cmd_calibrate)


def cmd_bench(args) -> int:
    from ..eval.bench import compare, print_report, run

    from .outputs import write_text_atomic

    if args.compare:
        compare(*args.compare)
        return 0
    out = _plan_outputs(args, {"--json": args.json})["--json"]
    res = run(size=args.size, poses=args.batch, candidates=args.candidates, frames=args.frames, repeat=args.repeat,
              quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
    print_report(res)
    if out:
        write_text_atomic(out, json.dumps(res, indent=2) + "\n")
        print(f"json: {out}")
    return 0


def _add_bench(sub) -> None:
    c = _command(sub, "bench", "time every kernel and match_frame against NumPy and the adapter's ceilings",
                 "Times each WGSL kernel against its NumPy reference and match_frame per mode, with the adapter's\n"
                 "copy and arithmetic ceilings; medians of --repeat runs after a warm-up (docs/benchmarks.md).",
                 "  armpose-gpu bench --quick\n  armpose-gpu bench --json today.json\n"
                 "  armpose-gpu bench --compare before.json today.json")
    c.add_argument("--size", type=_size, default="640x480", help="working resolution WIDTHxHEIGHT")
    c.add_argument("--batch", type=_positive_int, default=64, help="poses per batch for the render and chain kernels")
    c.add_argument("--candidates", type=_positive_int, default=512, help="candidates for the eq.(2) kernel")
    c.add_argument("--frames", type=_positive_int, default=20, help="frames for match_frame")
    c.add_argument("--repeat", type=_positive_int, default=5, help="timed repetitions per kernel (after one warm-up)")
    c.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test (seconds)")
    c.add_argument("--json", help="also write the results as JSON")
    c.add_argument("--compare", nargs=2, metavar=("A.json", "B.json"), help="print the ratios between two runs (runs nothing)")
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.set_defaults(func=cmd_bench)


def _default_source() -> str:
    """Camera 0 when one is attached, else the synthetic scene."""
    import cv2

    cap = cv2.VideoCapture(0)
    ok = cap.isOpened()
    cap.release()
    return "0" if ok else "synthetic"


def cmd_serve(args) -> int:
    from ..model.body import BodyModel

    source = args.source or _default_source()
    if source != "synthetic" and not args.camera:
        raise CliError("--camera camera.json is needed for a real source (only --source synthetic has its own)")
    source_path = None
    if source != "synthetic" and not source.isdigit() and "://" not in source and not source.startswith("/dev/"):
        source_path = Path(source)  # a video file: it must be there now (a camera or stream may come back later)
        if source_path.is_dir():
            raise CliError(f"--source {source} is a folder; serve plays a camera, a stream or a video file "
                           "(`armpose-gpu run` takes a folder of images)")
        if not source_path.is_file():
            raise CliError(f"--source {source}: no such video file (give a camera index such as 0, a stream URL, "
                           "a video file or 'synthetic')")
        from .video import FrameSource

        FrameSource(source_path).close()  # refuses a file OpenCV cannot open as a video
    if source.isdigit():  # a camera must be there at the start (the capture thread reconnects it later)
        _check_camera_opens(int(source))
    records = {"--record-jsonl": args.record_jsonl, "--record-csv": args.record_csv, "--record-bvh": args.record_bvh,
               "--record-video": args.record_video}
    _plan_outputs(args, records, inputs=[source_path, args.camera, args.body, args.background, args.poses],
                  videos=("--record-video",))
    body = BodyModel.load(args.body) if args.body else BodyModel()
    # the port first: a taken port fails before the matcher is built or any recording is opened
    listener = _bind_serve_port(args.host, args.port)
    try:
        return _serve_on(args, listener, source, body)
    finally:
        listener.close()  # closed by the server already when it ran; here when something failed before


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
        raise CliError(f"--source {index}: camera {index} cannot be opened (not connected, or in use by another "
                       "program?); on Linux `ls /dev/video*` lists the cameras")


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
    from ..camera.camera import Camera
    from .capture import CaptureThread, SyntheticSource
    from .exports import Recorder
    from .smoothing import PoseFilter
    from ..matching.matcher import Matcher
    from ..poses.poseset import PoseSet
    from .progress import ProgressBar
    from .serve import ServerState, run_server
    from .video import read_image

    background = None
    if source == "synthetic":
        synth = SyntheticSource(fps=args.synthetic_fps, cache_dir=args.cache_dir,
                                progress=ProgressBar("rendering the synthetic loop (once, cached)", "frames"))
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


def _add_serve(sub) -> None:
    c = _command(sub, "serve", "live camera to arm poses: a web page, a WebSocket stream of results, exports",
                 "Serves a live page with the overlay, a WebSocket stream of results, /health and /metrics, and\n"
                 "records JSONL, CSV, BVH and video while it runs (docs/serving.md). The port is bound before\n"
                 "anything is built or written.",
                 "  armpose-gpu serve --source synthetic\n"
                 "  armpose-gpu serve --source 0 --camera camera.json --background bg.png --record-jsonl live.jsonl\n"
                 "  armpose-gpu serve --host 0.0.0.0 --port 8443 --token s3cret --camera camera.json")
    c.add_argument("--source", help="camera index, device path, video file, stream URL, or 'synthetic' (default: camera 0 if attached, else synthetic)")
    c.add_argument("--camera", help="camera.json (needed for a real source)")
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    c.add_argument("--background", help="an image of the scene without the subject (or POST /background later)")
    c.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, this machine only)")
    c.add_argument("--port", type=_port, default=8080, help="port (default: 8080; 0 picks a free one)")
    c.add_argument("--token", help="require this token (?token= or Authorization: Bearer) for everything but /health")
    c.add_argument("--no-loop", action="store_true", help="do not loop a video file source")
    c.add_argument("--synthetic-fps", type=_fps, default=30.0,
                   help="frames/s --source synthetic plays, a camera's rate; more shows the matcher's top rate")
    c.add_argument("--record-jsonl", help="record the results as JSON lines")
    c.add_argument("--record-csv", help="record the joint angles as CSV")
    c.add_argument("--record-bvh", help="record the arm motion as BVH (written when the server stops)")
    c.add_argument("--record-video", help="record the overlay video (.mp4)")
    c.add_argument("--fps", type=_fps, default=30.0, help="frame rate written into the BVH and video")
    c.add_argument("--smooth", action="store_true", help="One Euro filter the estimates (off: the raw stream)")
    c.add_argument("--smooth-cutoff", type=_cutoff, default=1.0, help="One Euro min cut-off in Hz")
    c.add_argument("--smooth-beta", type=_beta, default=0.05, help="One Euro speed coefficient")
    c.add_argument("--max-frames", type=_positive_int, help="stop after this many results (tests, benchmarks)")
    c.add_argument("--force", action="store_true", help="replace existing recording files (when the server stops; never an input)")
    _matching_options(c)
    c.set_defaults(func=cmd_serve)


def cmd_info(args) -> int:
    from ..gpu.device import print_info

    print_info()
    return 0


def _add_info(sub) -> None:
    c = _command(sub, "info", "print the wgpu adapter in use",
                 "Prints the wgpu adapter the kernels run on (ARMPOSE_GPU_ADAPTER picks one by name), or how to\n"
                 "install Mesa's software Vulkan driver when there is none.",
                 "  armpose-gpu info\n  ARMPOSE_GPU_ADAPTER=llvmpipe armpose-gpu info")
    c.set_defaults(func=cmd_info)


def _command(sub, name: str, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """A subcommand with its description, examples and --debug."""
    c = sub.add_parser(name, help=help, description=description, epilog="examples:\n" + examples,
                       formatter_class=_HelpFormatter)
    c.add_argument("--debug", action="store_true", help="show the Python traceback of an error (also ARMPOSE_GPU_DEBUG=1)")
    return c


FORCE_HELP = "replace existing output files (only when the command succeeds; never one of its inputs)"
WIDTH_HELP = ("working width in pixels: frames, templates and the template library are processed at this width, "
              "or at the frame's own width if it is smaller (default: 640)")


def _matching_options(p) -> None:
    """The options of the commands that match frames (run, demo, serve)."""
    p.add_argument("--no-refine", action="store_true", help="best template only (no section-2.6 refinement)")
    p.add_argument("--no-track", action="store_true", help="full search on every frame")
    p.add_argument("--refine-model", choices=("bone", "silhouette"), default="bone",
                   help="refinement's model images: drawn bones (fast) or rendered silhouettes (6x slower)")
    _library_options(p)


def _library_options(p) -> None:
    """Where the template library is built and kept (build-library and every command that matches)."""
    p.add_argument("--width", type=_width, default=640, help=WIDTH_HELP)
    p.add_argument("--cache-dir", help="where template libraries are kept (default: ~/.cache/armpose-gpu or $ARMPOSE_GPU_CACHE)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="armpose-gpu", description="Arm pose estimation by GPU template matching.", formatter_class=_HelpFormatter,
                epilog="Run `armpose-gpu COMMAND --help` for a command's options and examples.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for add in (_add_demo, _add_run, _add_poses, _add_build_library,
                _add_calibration_target, _add_calibrate, _add_bench, _add_serve, _add_info):
        add(sub)
    return p


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``finally`` runs: a run discards its temporary outputs,
    serve stops as on Ctrl-C and keeps its recordings."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status: 0 done, 2 a user error (one line on stderr), 1 an internal error."""
    import os

    from ..camera.calibration import CalibrationError
    from ..gpu.device import GPUUnavailableError
    from .progress import end_line

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error, already printed on one line (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    debug = getattr(args, "debug", False) or os.environ.get("ARMPOSE_GPU_DEBUG") == "1"
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except (CliError, ValueError, CalibrationError, GPUUnavailableError, OSError) as exc:
        end_line()
        if debug:
            raise
        if isinstance(exc, OSError) and exc.filename is not None:
            msg = f"{exc.filename}: {exc.strerror or _one_line(exc)}"
        else:
            msg = _one_line(exc)
        print(f"armpose-gpu: error: {msg}", file=sys.stderr)
        return 2
    except _Terminated:
        end_line()
        print("armpose-gpu: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        end_line()
        print("armpose-gpu: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, the traceback with --debug
        end_line()
        if debug:
            raise
        print(f"armpose-gpu: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(rerun with --debug for the traceback, and please report it)", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
