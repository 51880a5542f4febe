"""`armpose-gpu run` and `armpose-gpu demo`: poses from a video, and the same on a rendered one with its accuracy."""

from __future__ import annotations

import itertools
import json
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from ..outputs import VIDEO_SUFFIXES
from .common import (
    FORCE_HELP,
    CliError,
    add_command,
    allow_partial_option,
    count,
    frame_size,
    matcher_of,
    matching_options,
    nonnegative_float,
    number,
    output_paths,
    positive_int,
    prepare_output_dir,
    smoothing_options,
)

frame_offset = number(int)  # frames; negative: the first video starts earlier


def process_video(
    matcher,
    source,
    *,
    jsonl: Path | None,
    overlay: Path | None,
    truth=None,
    label: str = "matching",
    csv_path: Path | None = None,
    bvh: Path | None = None,
    smooth=None,
    allow_partial: bool = False,
    labels=None,
):
    """Run ``matcher`` over every frame of ``source``; returns (results, seconds per frame).

    The outputs replace their targets only when every frame was processed: an
    error, or a video that decodes to fewer frames than its container says
    (unless ``allow_partial``), leaves the targets as they were.

    A matcher of several cameras takes a :class:`~armpose_gpu.app.video.PairedFrames` (a list of frames per
    step); its overlay shows the views side by side, each named by ``labels[v]``, and ``truth[i]`` is then
    a list of each view's 2D truth.
    """
    from ..exports import Recorder
    from ..progress import ProgressBar

    bar = ProgressBar(label, "frames")
    rec = Recorder(body=matcher.body, fps=source.fps, jsonl=jsonl, csv_path=csv_path, bvh=bvh, video=overlay)
    committed = False
    try:
        results, times = _match_frames(
            matcher, source, rec, bar, smooth=smooth, draw=bool(overlay), truth=truth, labels=labels
        )
        _check_frame_count(source, len(results), allow_partial)
        rec.close()
        committed = True
    finally:
        if not committed:
            rec.close(commit=False)
    if results and (source.count is None or len(results) < source.count):
        bar(len(results), len(results))
    return results, times


def _match_frames(matcher, source, rec, bar, *, smooth, draw: bool, truth, labels):
    """The per-frame loop: each frame matched, smoothed, drawn (``draw``) and recorded; returns (results, seconds
    per frame)."""
    results, times = [], []
    read = deque()  # the frames read, the next one ahead of its result (Matcher.match_frames)

    def frames():
        for frame in source:
            read.append(frame)
            yield frame

    matched = matcher.match_frames(frames())
    for i in itertools.count():
        t = time.perf_counter()
        r = next(matched, None)
        if r is None:
            break
        times.append(time.perf_counter() - t)
        frame = read.popleft()
        if smooth is not None:
            r = smooth(r, i / source.fps, matcher.body, _frame_cameras(matcher))
        results.append(r)
        drawn = _draw_frame(matcher, frame, r, times, None if truth is None else truth[i], labels) if draw else None
        rec.write(r, time=i / source.fps, overlay=drawn)
        bar(i + 1, source.count or i + 1)
    return results, times


def _frame_cameras(matcher):
    """The camera (one view) or the cameras (several) that ``matcher``'s last frame was matched through."""
    return matcher.frame_cameras if getattr(matcher, "multiview", False) else matcher.frame_camera


def _draw_frame(matcher, frame, result, times, truth2d, labels):
    """The overlay of one step: the fitted arms drawn on the frame, or on each view side by side."""
    from ..overlay import draw_result, draw_views

    fps = 1.0 / np.median(times[-30:])  # over the last 30 frames
    if getattr(matcher, "multiview", False):
        segmentations = [v.last_segmentation for v in matcher.views]
        return draw_views(
            frame,
            result,
            fps=fps,
            truth2d=truth2d,
            segmentations=segmentations,
            cameras=matcher.frame_cameras,
            labels=labels,
        )
    return draw_result(
        frame, result, fps=fps, truth2d=truth2d, segmentation=matcher.last_segmentation, camera=matcher.frame_camera
    )


def _check_frame_count(source, decoded: int, allow_partial: bool) -> None:
    """Refuse (or, with ``allow_partial``, warn of) a source that decoded to fewer frames than it lists."""
    expected = source.count
    # containers estimate their frame count; one frame short is within that estimate
    if expected is None or decoded >= expected - 1:
        return
    from ..progress import end_line

    end_line()
    # several videos: the one that ended first, and the frames the containers' counts pair
    short = getattr(source, "ended", None) or source
    lists = "its container lists" if short is source else "the containers' counts pair"
    if not allow_partial:
        raise CliError(
            f"{short.path} decoded to {decoded} of the {expected} frames {lists} "
            "(a truncated or damaged file); nothing was written. Pass --allow-partial to keep the "
            "frames that decode"
        )
    print(
        f"warning: {short.path} decoded to {decoded} of the {expected} frames {lists}; kept them (--allow-partial)",
        file=sys.stderr,
    )


def _make_matcher(args, camera, body, poses=None):
    from ..progress import ProgressBar

    return matcher_of(args, camera, body, poses, progress=ProgressBar("building templates", "templates"))


def cmd_run(args) -> int:
    videos, cameras, backgrounds = args.video, args.camera, args.background
    if not len(videos) == len(cameras) == len(backgrounds):
        raise CliError(
            "the videos, --camera and --background pair up in order, one of each per camera (video v is seen by "
            f"camera v against background v): got {len(videos)} video{'s' * (len(videos) != 1)}, "
            f"{len(cameras)} --camera and {len(backgrounds)} --background; pass as many of each"
        )
    offsets = args.frame_offset or []
    if offsets and len(offsets) != len(videos) - 1:
        raise CliError(
            f"--frame-offset takes one integer per video after the first (frames of that video to skip so that "
            f"its frame K+i pairs with the first video's frame i): {len(videos)} video"
            f"{'s take' if len(videos) != 1 else ' takes'} {len(videos) - 1}, got {len(offsets)}"
        )
    if len(videos) > 1:
        return _run_views(args)
    return _run_one(args, videos[0], cameras[0], backgrounds[0])


# -- the steps `run` takes with one camera and with several ---------------------------------------------------------
def _plan_outputs(args, inputs: list) -> dict:
    """The output files (``-o``, ``--overlay``, ``--csv``, ``--bvh``), each checked against ``inputs``."""
    return output_paths(
        args,
        {"-o": args.out, "--overlay": args.overlay, "--csv": args.csv, "--bvh": args.bvh},
        inputs=inputs,
        videos=("--overlay",),
    )


def _load_body_and_poses(args):
    """``--body`` (default: adult defaults) and ``--poses`` (default: None, the shipped pose set)."""
    from ...model.body import BodyModel
    from ...poses.poseset import PoseSet

    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else None
    return body, poses


def _match_video(args, matcher, source, out: dict, labels=None):
    """:func:`process_video` with the run's outputs, ``--smooth`` and ``--allow-partial``."""
    smooth = None
    if args.smooth:
        from ..smoothing import PoseFilter

        smooth = PoseFilter(min_cutoff=args.smooth_cutoff, beta=args.smooth_beta)
    return process_video(
        matcher,
        source,
        jsonl=out["-o"],
        overlay=out["--overlay"],
        csv_path=out["--csv"],
        bvh=out["--bvh"],
        smooth=smooth,
        allow_partial=args.allow_partial,
        labels=labels,
    )


def _print_found(results, times, of_views: str = "") -> None:
    """How often each arm was found, and the median frame rate."""
    found = np.mean([[a.found for a in r.arms] for r in results], axis=0)
    print(
        f"{len(results)} frames{of_views}: left arm found in {found[0]:.0%}, right arm in {found[1]:.0%}; "
        f"{1.0 / np.median(times):.1f} frames/s (median)"
    )


def _print_written(out: dict) -> None:
    jsonl, overlay, csv_path, bvh = out["-o"], out["--overlay"], out["--csv"], out["--bvh"]
    print(
        f"poses: {jsonl}"
        + "".join(f"\n{k}: {v}" for k, v in (("overlay", overlay), ("csv", csv_path), ("bvh", bvh)) if v)
    )


def _run_one(args, video, camera_path, background_path) -> int:
    """One camera: the run as it has always been."""
    from ...camera.camera import Camera
    from ..video import FrameSource, read_image

    out = _plan_outputs(args, [video, camera_path, args.body, background_path, args.poses])
    camera = Camera.load(camera_path)
    body, poses = _load_body_and_poses(args)
    background = read_image(background_path)
    source = FrameSource(video)
    matcher = _make_matcher(args, camera, body, poses)
    matcher.set_background(background)
    try:
        results, times = _match_video(args, matcher, source, out)
    finally:
        source.close()
    if not results:
        raise CliError(f"{video} gave no frames")
    _print_found(results, times)
    _print_written(out)
    return 0


def _run_views(args) -> int:
    """Several cameras: the videos paired by frame index (after --frame-offset), matched together."""
    from ...camera.camera import Camera
    from ..video import read_image
    from .common import no_repeats

    videos, camera_paths, background_paths = args.video, args.camera, args.background
    no_repeats("video", videos)
    no_repeats("--camera", camera_paths)
    out = _plan_outputs(args, [*videos, *camera_paths, args.body, *background_paths, args.poses])
    cameras = [Camera.load(p) for p in camera_paths]
    body, poses = _load_body_and_poses(args)
    backgrounds = [read_image(p) for p in background_paths]
    sizes = _view_sizes(cameras, camera_paths, backgrounds, background_paths)
    source = _open_paired(videos, args.frame_offset, sizes, camera_paths)
    try:
        _check_paired(source, sizes, camera_paths)
        matcher = _make_matcher(args, cameras, body, poses)
        matcher.set_background(backgrounds)
        _note_shortest(source)
        labels = [f"view {v}: {Path(p).name}" for v, p in enumerate(camera_paths)]
        results, times = _match_video(args, matcher, source, out, labels=labels)
    finally:
        source.close()
    if not results:
        raise CliError(f"{', '.join(str(v) for v in videos)} gave no frames that pair")
    _print_found(results, times, f" of {len(videos)} views")
    _print_views_seen(results, camera_paths)
    _print_written(out)
    return 0


def _view_sizes(cameras, camera_paths, backgrounds, background_paths) -> list:
    """Each view's frame size (its camera's, else its background's); a background of another size is refused."""
    sizes = []
    for cam, cam_path, bg, bg_path in zip(cameras, camera_paths, backgrounds, background_paths):
        size = (bg.shape[1], bg.shape[0])
        if cam.image_size is not None and tuple(cam.image_size) != size:
            raise CliError(
                f"--background {bg_path} is {size[0]}x{size[1]} but its camera {cam_path} is calibrated for "
                f"{cam.image_size[0]}x{cam.image_size[1]}; give the backgrounds in the order of the --camera files"
            )
        sizes.append(tuple(cam.image_size) if cam.image_size is not None else size)
    return sizes


def _open_paired(videos, frame_offset, sizes, camera_paths):
    """The videos opened and paired by frame index after ``--frame-offset`` (every one closed if one fails)."""
    from ..video import FrameSource, PairedFrames

    offsets = [0, *(frame_offset or [0] * (len(videos) - 1))]
    skips = [k - min(offsets) for k in offsets]  # a negative offset: the first video starts earlier
    sources = []
    try:
        for v in videos:
            sources.append(FrameSource(v))
    except BaseException:
        for src in sources:
            src.close()
        raise
    return PairedFrames(sources, skips, sizes=sizes, names=camera_paths)


def _check_paired(source, sizes, camera_paths) -> None:
    """A video of another size than its camera is refused; frame rates that differ are a warning."""
    for src, size, cam_path in zip(source.sources, sizes, camera_paths):
        got = src.frame_size()
        if got is not None and got != size:
            raise CliError(
                f"{src.path} is {got[0]}x{got[1]} but its camera {cam_path} is calibrated for {size[0]}x{size[1]}; "
                "give the videos in the order of the --camera files, each at its camera's size"
            )
    for src in source.sources[1:]:
        if abs(src.fps - source.fps) > 0.01 * source.fps:
            print(
                f"warning: {src.path} is {src.fps:g} frames/s and {source.path} {source.fps:g}; the frames are "
                f"paired by index and timed at {source.fps:g} frames/s",
                file=sys.stderr,
            )


def _note_shortest(source) -> None:
    """A note where the videos pair fewer frames than the longest has: the run stops at the shortest."""
    short = source.shortest()
    if short is not None:
        print(
            f"note: {short[0].path} ends first: {short[1]} frames pair"
            f"{' after --frame-offset' if any(source.skips) else ''} (the longest video has {short[2]}); "
            "the run stops there",
            file=sys.stderr,
        )


def _print_views_seen(results, camera_paths) -> None:
    """How often each view sees each arm (has a score for it)."""
    for v, path in enumerate(camera_paths):
        seen = np.mean(
            [[a.view_scores is not None and a.view_scores[v] is not None for a in r.arms] for r in results], 0
        )
        print(f"  view {v} ({path}): sees the left arm in {seen[0]:.0%}, the right arm in {seen[1]:.0%}")


def add_run(sub) -> None:
    c = add_command(
        sub,
        "run",
        "estimate arm poses in a video file (or a folder of images)",
        "Estimates both arms' joint angles in every frame of a video (or of a folder of images, sorted by\n"
        "name) and writes one JSON line per frame; optionally CSV, BVH and an overlay video. Outputs are\n"
        "written to temporary files and replace their targets only when every frame was processed.",
        "  armpose-gpu run clip.mp4 --camera camera.json --background bg.png -o poses.jsonl\n"
        "  armpose-gpu run frames/ --camera camera.json --background bg.png -o poses.jsonl \\\n"
        "      --overlay overlay.mp4 --csv angles.csv --bvh arms.bvh --smooth\n"
        "  armpose-gpu run A.mp4 B.mp4 --camera a.json --camera b.json \\\n"
        "      --background bg_a.png --background bg_b.png -o poses.jsonl --overlay both.mp4 --frame-offset 3",
    )
    c.add_argument(
        "video",
        nargs="+",
        help="video file or folder of images; several cameras: one per --camera, in the same order, paired by "
        "frame index (the run stops at the shortest)",
    )
    c.add_argument(
        "--camera",
        required=True,
        action="append",
        help="camera.json (from armpose-gpu calibrate); repeat it for several cameras calibrated on one placement "
        "of the box, one per video",
    )
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument(
        "--background",
        required=True,
        action="append",
        help="an image of the scene without the subject; several cameras: one per --camera, in the same order",
    )
    c.add_argument(
        "--frame-offset",
        type=frame_offset,
        action="append",
        metavar="K",
        help="several videos: frames to skip at the start of the second (third, ...) video so that its frame K+i "
        "pairs with the first video's frame i (negative: the first video's first -K frames are skipped); give it "
        "once per video after the first (default: 0)",
    )
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    c.add_argument("-o", "--out", required=True, help="JSON lines output, one result per frame")
    c.add_argument(
        "--overlay",
        help=f"write a video with the fitted arms drawn on it ({', '.join(VIDEO_SUFFIXES)}); several cameras: the "
        "views side by side",
    )
    c.add_argument("--csv", help="also write the joint angles as CSV")
    c.add_argument("--bvh", help="also write the arm motion as BVH (Blender and other animation tools import it)")
    smoothing_options(c, "One Euro filter the estimates before writing them")
    allow_partial_option(c)
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    matching_options(c)
    c.set_defaults(func=cmd_run)


def cmd_demo(args) -> int:
    from ..outputs import staged_folder

    out = Path(args.out)
    prepare_output_dir(out, args.force, "the demo")
    with staged_folder(out) as work:  # the demo's files replace those in out together, when it succeeds
        return _demo_in(args, out, work)


def _demo_in(args, out: Path, work: Path) -> int:
    if args.views > 1:
        return _demo_views(args, out, work)
    import cv2

    from ...camera import default_camera
    from ...gpu.device import get_gpu
    from ...model.body import BodyModel
    from ..video import FrameSource

    camera = default_camera(args.size)
    body = BodyModel()
    gpu = get_gpu()
    print(f"adapter: {gpu.info.get('device')} ({gpu.info.get('backend_type')})")

    # 1. a synthetic video of held-out motion capture (not in the shipped pose set)
    truth, truth2d, visible, video = _render_heldout(args, camera, body, work, out)

    # 2. the main job on it, exactly as `armpose-gpu run` does
    matcher = _make_matcher(args, camera, body)
    matcher.set_background(cv2.imread(str(work / "background.png")))
    source = FrameSource(video)
    results, times = process_video(
        matcher, source, jsonl=work / "poses.jsonl", overlay=work / "overlay.mp4", truth=truth2d
    )
    source.close()

    _print_accuracy(args, truth, results, visible, body, camera)
    _print_speed(times, gpu)
    print("wrote:")
    for name in (
        "demo.mkv",
        "background.png",
        "camera.json",
        "body.json",
        "truth.jsonl",
        "poses.jsonl",
        "overlay.mp4",
        "body.glb",
    ):
        print(f"  {out / name}")
    return 0


def _render_heldout(args, camera, body, work: Path, out: Path):
    """The held-out clip rendered into ``work``: the video, its background, camera, body, truth and mesh.

    Returns (the true poses, their 2D joints, whether each arm is visible per frame, the video's path).
    """
    from importlib import resources

    import cv2

    from ...eval.scene import SceneRenderer
    from ...model.mesh import body_mesh
    from ...model.solids import Label
    from ...poses.mocap import read_bvh, retarget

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
            f.write(
                json.dumps(
                    {
                        "frame": fr.index,
                        "pose": fr.pose.tolist(),
                        "joints2d": fr.joints2d.tolist(),
                        "joints3d": fr.joints3d.tolist(),
                    }
                )
                + "\n"
            )
    writer.release()
    body_mesh(body, truth[0]).export(work / "body.glb")
    print(
        f"rendered {len(truth)} frames of held-out motion capture at {camera.image_size[0]}x{camera.image_size[1]} "
        f"-> {out / video.name}"
    )
    return truth, truth2d, visible, video


def _print_speed(times, gpu, views: int = 1) -> None:
    """The demo's frame rate: the median over the frames after the first (which warms up)."""
    steady = times[1:] if len(times) > 1 else times
    per = "per frame" if views == 1 else f"per frame of {views} views"
    print(
        f"speed: {1.0 / np.median(steady):.1f} frames/s median ({np.median(steady) * 1e3:.0f} ms {per}) "
        f"on {gpu.info.get('device')}"
    )


def _print_accuracy(args, truth, results, visible, body, camera) -> None:
    """Each arm's found rate and its wrist, elbow and elbow-angle errors against the truth."""
    from ...eval.metrics import ArmErrors, arm_errors, summarise

    errors = [ArmErrors(), ArmErrors()]
    for t, r, vis in zip(truth, results, visible):
        arm_errors(errors, t, r.pose_array(), body, camera, vis)
    print(f"accuracy on {len(results)} frames (refine={not args.no_refine}, track={not args.no_track}):")
    for s, side in enumerate(("left", "right")):
        m = summarise(errors[s])

        def f(v):  # None: the arm was found in no frame
            return "n/a" if v is None else f"{v:.1f}"

        print(
            f"  {side:5s} arm: found {m['found_rate']:.0%}, wrist error {f(m['wrist_2d_px']['median'])} px median "
            f"({f(m['wrist_2d_px']['p90'])} p90), elbow error {f(m['elbow_2d_px']['median'])} px, "
            f"elbow angle error {f(m['elbow_angle_deg']['median'])} deg median"
        )


def _demo_views(args, out: Path, work: Path) -> int:
    """``demo --views N``: the held-out clip rendered by a rig of N cameras, matched through all of them."""
    import cv2

    from ...eval.rigs import RIG_OF_VIEWS, rig
    from ...gpu.device import get_gpu
    from ...model.body import BodyModel
    from ..video import FrameSource, PairedFrames

    the_rig = rig(RIG_OF_VIEWS[args.views], args.size)
    cameras = list(the_rig.cameras)
    body = BodyModel()
    gpu = get_gpu()
    print(f"adapter: {gpu.info.get('device')} ({gpu.info.get('backend_type')})")
    eyes = ", ".join(f"({', '.join(f'{x:.2f}' for x in c.center)})" for c in cameras)
    print(f"rig {the_rig.name}: {the_rig.description}; cameras at {eyes} m")

    truth, truth2d, visible, videos = _render_heldout_views(args, cameras, body, work, out)

    # exactly as `armpose-gpu run A.mkv B.mkv --camera ... --background ...` does
    matcher = _make_matcher(args, cameras, body)
    matcher.set_background([cv2.imread(str(work / f"background_{v}.png")) for v in range(len(cameras))])
    source = PairedFrames([FrameSource(v) for v in videos], sizes=[c.image_size for c in cameras])
    try:
        results, times = process_video(
            matcher,
            source,
            jsonl=work / "poses.jsonl",
            overlay=work / "overlay.mp4",
            truth=truth2d,
            labels=[f"view {v}" for v in range(len(cameras))],
        )
    finally:
        source.close()

    _print_accuracy_views(args, truth, results, visible, body, cameras)
    _print_speed(times, gpu, views=len(cameras))
    print("wrote:")
    names = [
        f"{kind}_{v}.{ext}"
        for kind, ext in (("demo", "mkv"), ("background", "png"), ("camera", "json"))
        for v in range(len(cameras))
    ]
    for name in [*names, "body.json", "truth.jsonl", "poses.jsonl", "overlay.mp4", "body.glb"]:
        print(f"  {out / name}")
    return 0


def _render_heldout_views(args, cameras, body, work: Path, out: Path):
    """The held-out clip rendered by every camera into ``work``: per view ``demo_V.mkv``, ``background_V.png``,
    ``camera_V.json``; ``truth.jsonl`` (``joints2d`` of view 0 and ``joints2d_views``), body and mesh.

    Returns (the true poses, per frame each view's 2D joints, per frame each view's visible arms, the videos)."""
    from importlib import resources

    import cv2

    from ...eval.multiview import MultiViewScene
    from ...model.mesh import body_mesh
    from ...poses.mocap import read_bvh, retarget

    with resources.as_file(resources.files("armpose_gpu").joinpath("data/demo_heldout.bvh")) as clip:
        truth = retarget(read_bvh(clip))[:: args.step][: args.frames]
    scene = MultiViewScene.capsules(cameras, body, noise_sigma=args.noise, seed=args.seed)
    body.save(work / "body.json")
    videos, writers = [], []
    for v, cam in enumerate(cameras):
        cam.save(work / f"camera_{v}.json")
        cv2.imwrite(str(work / f"background_{v}.png"), scene.backgrounds[v])
        videos.append(work / f"demo_{v}.mkv")
        writers.append(
            cv2.VideoWriter(str(videos[-1]), cv2.VideoWriter_fourcc(*"FFV1"), 30.0 / args.step, cam.image_size)
        )
        if not writers[-1].isOpened():
            raise CliError(f"OpenCV cannot write {videos[-1]} (no FFV1 encoder in this OpenCV build)")
    truth2d, visible = [], []
    with open(work / "truth.jsonl", "w") as f:
        for i, mv in enumerate(scene.render_sequence(truth)):
            for writer, frame in zip(writers, mv.frames):
                writer.write(frame)
            truth2d.append(mv.joints2d)
            visible.append([mv.visible(v) for v in range(len(cameras))])
            f.write(
                json.dumps(
                    {
                        "frame": i,
                        "pose": mv.pose.tolist(),
                        "joints2d": mv.joints2d[0].tolist(),
                        "joints2d_views": [j.tolist() for j in mv.joints2d],
                        "joints3d": mv.joints3d.tolist(),
                    }
                )
                + "\n"
            )
    for writer in writers:
        writer.release()
    body_mesh(body, truth[0]).export(work / "body.glb")
    w, h = cameras[0].image_size
    print(
        f"rendered {len(truth)} frames of held-out motion capture at {w}x{h} in {len(cameras)} views -> "
        + ", ".join(str(out / p.name) for p in videos)
    )
    return truth, truth2d, visible, videos


def _print_accuracy_views(args, truth, results, visible, body, cameras) -> None:
    """Per view each arm's 2D errors in that view's pixels (frames where the view sees the arm); then, over the
    frames any view sees, the found rate and the view-independent elbow-angle and wrist 3D errors."""
    from ...eval.metrics import ArmErrors, arm_errors, summarise

    def f(v):  # None: the arm was found in no frame
        return "n/a" if v is None else f"{v:.1f}"

    print(
        f"accuracy on {len(results)} frames of {len(cameras)} views "
        f"(refine={not args.no_refine}, track={not args.no_track}):"
    )
    for v, cam in enumerate(cameras):
        errors = [ArmErrors(), ArmErrors()]
        for t, r, vis in zip(truth, results, visible):
            arm_errors(errors, t, r.pose_array(), body, cam, vis[v])
        parts = []
        for s, side in enumerate(("left", "right")):
            m = summarise(errors[s])
            parts.append(
                f"{side} wrist {f(m['wrist_2d_px']['median'])} px median ({f(m['wrist_2d_px']['p90'])} p90), "
                f"elbow {f(m['elbow_2d_px']['median'])} px"
            )
        print(f"  view {v}: " + "; ".join(parts))
    errors = [ArmErrors(), ArmErrors()]
    for t, r, vis in zip(truth, results, visible):
        seen = tuple(any(vv[s] for vv in vis) for s in range(2))
        arm_errors(errors, t, r.pose_array(), body, cameras[0], seen)
    for s, side in enumerate(("left", "right")):
        m = summarise(errors[s])
        print(
            f"  {side:5s} arm: found {m['found_rate']:.0%}, elbow angle error {f(m['elbow_angle_deg']['median'])} deg "
            f"median ({f(m['elbow_angle_deg']['p90'])} p90), wrist 3D error {f(m['wrist_3d_cm']['median'])} cm median"
        )


def add_demo(sub) -> None:
    c = add_command(
        sub,
        "demo",
        "render held-out motion capture as a synthetic video, run the matcher on it, print accuracy and speed",
        "Renders a held-out CMU clip (motion the template library has never seen) as a video, runs\n"
        "`armpose-gpu run`'s code path on it and prints the accuracy against the truth and the frame rate.",
        "  armpose-gpu demo\n  armpose-gpu demo -o demo2 --frames 120 --size 1280x720\n"
        "  armpose-gpu demo --views 2 -o demo-two",
    )
    c.add_argument(
        "--views",
        type=number(int, low=1, high=3),
        default=1,
        help="cameras: 1 frontal; 2 adds one 45 degrees to the subject's left and 0.35 m higher; 3 one more on "
        "the right (armpose_gpu.eval.rigs front+45, three); each view is written, matched together and scored",
    )
    c.add_argument("-o", "--out", default="armpose-demo", help="output folder")
    c.add_argument("--frames", type=positive_int, default=60, help="number of frames")
    c.add_argument("--step", type=positive_int, default=2, help="take every step-th frame of the 30 fps clip")
    c.add_argument("--size", type=frame_size, default="640x480", help="frame size WIDTHxHEIGHT")
    c.add_argument("--noise", type=nonnegative_float, default=2.0, help="sensor noise sigma in grey levels")
    c.add_argument("--seed", type=count, default=0, help="seed of the sensor noise")
    c.add_argument(
        "--force", action="store_true", help="write into a non-empty output folder (replacing the demo's own files)"
    )
    matching_options(c)
    c.set_defaults(func=cmd_demo)
