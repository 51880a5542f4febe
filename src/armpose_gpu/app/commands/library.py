"""`armpose-gpu poses` and `armpose-gpu build-library`: the pose set and the template library made ahead of a run."""

from __future__ import annotations

from pathlib import Path

from .common import (
    FORCE_HELP,
    CliError,
    add_command,
    count,
    library_options,
    no_repeats,
    output_paths,
    positive_int,
)


def cmd_poses(args) -> int:
    from ...poses.mocap import read_joint_map
    from ...poses.poseset import PoseSet
    from ..outputs import OutputFile

    no_repeats("clips", args.clips)
    if Path(args.out).suffix.lower() != ".npz":
        raise CliError(f"-o {args.out}: a pose set is written as .npz; give a name such as poses.npz")
    out = output_paths(args, {"-o": args.out}, inputs=[*args.clips, args.joint_map])["-o"]
    joint_map = read_joint_map(args.joint_map) if args.joint_map else None
    ps = PoseSet.from_clips(args.clips, n=args.n, mirror=not args.no_mirror, seed=args.seed, joint_map=joint_map)
    ps.provenance["generator"] = "armpose-gpu poses"
    with OutputFile(out) as temp:
        ps.save(temp)
    print(f"{len(ps)} poses from {len(args.clips)} clip(s) ({ps.provenance['candidates']} candidate frames) -> {out}")
    if len(ps) < args.n:
        print(f"note: only {len(ps)} distinct poses inside the joint limits, fewer than the {args.n} asked for")
    return 0


def add_poses(sub) -> None:
    c = add_command(
        sub,
        "poses",
        "build a pose set from BVH motion-capture clips",
        "Retargets BVH clips to the 8-DOF arm model, drops poses outside the joint limits and samples\n"
        "N distinct poses (farthest-point sampling); the pose set records where it came from.",
        "  armpose-gpu poses walk.bvh dance.bvh.gz -o poses.npz\n"
        "  armpose-gpu poses rig.bvh -o poses.npz --n 2000 --joint-map map.json",
    )
    c.add_argument("clips", nargs="+", help="BVH files (.bvh or .bvh.gz)")
    c.add_argument("-o", "--out", required=True, help="output .npz")
    c.add_argument("--n", type=positive_int, default=4796, help="number of poses (4796 as in the paper)")
    c.add_argument("--no-mirror", action="store_true", help="do not add the left-right mirror of each frame")
    c.add_argument(
        "--joint-map",
        help='JSON naming the arm joints of another skeleton, e.g. {"left shoulder": "LeftArm"} '
        "(keys: left/right shoulder, elbow, wrist)",
    )
    c.add_argument("--seed", type=count, default=0, help="seed of the sampling's first pose")
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.set_defaults(func=cmd_poses)


def _load_inputs(args):
    from ...camera.camera import Camera
    from ...model.body import BodyModel
    from ...poses.poseset import PoseSet

    camera = Camera.load(args.camera)
    if camera.image_size is None:
        raise CliError(f'{args.camera} has no image_size; add "image_size": [width, height] to it')
    body = BodyModel.load(args.body) if args.body else BodyModel()
    poses = PoseSet.load(args.poses) if args.poses else PoseSet.default()
    return camera, body, poses


def cmd_build_library(args) -> int:
    from ...matching.matcher import Matcher
    from ..progress import ProgressBar

    camera, body, poses = _load_inputs(args)
    bar = ProgressBar("building templates", "templates")
    # the matcher's own rule for the working resolution, so `run`, `demo` and `serve` find this library
    matcher = Matcher(
        camera,
        body,
        poses=poses,
        refine=False,
        track=False,
        working_width=args.width,
        cache_dir=args.cache_dir,
        progress=bar,
    )
    lib, path, built, cam = matcher.library, matcher.library_path, matcher.library_built, matcher.work_camera
    size = path.stat().st_size
    what = (
        f"built in {lib.build_seconds:.1f} s ({len(lib) / max(lib.build_seconds, 1e-9):.0f} templates/s)"
        if built
        else "was already cached (same camera, body, poses and radii)"
    )
    print(f"{len(lib)} templates ({len(poses)} poses x 2 arms) at {cam.image_size[0]}x{cam.image_size[1]} {what}")
    print(f"library: {path} ({size / 1e6:.1f} MB on disk, {lib.nbytes / 1e6:.1f} MB in memory)")
    return 0


def add_build_library(sub) -> None:
    c = add_command(
        sub,
        "build-library",
        "render and grade the template library (cached)",
        "Renders and grades both arms of every pose for a camera and body, and caches the library where\n"
        "`run`, `demo` and `serve` look it up (the same working width rule as theirs).",
        "  armpose-gpu build-library --camera camera.json\n"
        "  armpose-gpu build-library --camera camera.json --body body.json --poses poses.npz --width 480",
    )
    c.add_argument("--camera", required=True, help="camera.json (from armpose-gpu calibrate)")
    c.add_argument("--body", help="body.json (default: adult defaults)")
    c.add_argument("--poses", help="pose set .npz from `armpose-gpu poses` (default: the shipped CMU pose set)")
    library_options(c)
    c.set_defaults(func=cmd_build_library)
