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


def cmd_demo(args) -> int:
    import cv2

    from .body import BodyModel
    from .gpu.device import get_gpu
    from .gpu.silhouette import SilhouetteKernel
    from .mesh import body_mesh
    from .primitives import Label
    from .scene import SceneRenderer, default_camera, procedural_motion

    out = Path(args.out)
    _prepare_output_dir(out, args.force)
    camera = default_camera(args.size)
    body = BodyModel()
    scene = SceneRenderer(camera, body, noise_sigma=args.noise, seed=args.seed)
    poses = procedural_motion(args.frames, seed=args.seed)

    gpu = get_gpu()
    print(f"adapter: {gpu.info.get('device')} ({gpu.info.get('backend_type')})")
    kernel = SilhouetteKernel(gpu)

    camera.save(out / "camera.json")
    body.save(out / "body.json")
    cv2.imwrite(str(out / "background.png"), scene.background)
    (out / "frames").mkdir(exist_ok=True)
    video_path = out / "demo.mp4"
    writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, camera.image_size)
    if not writer.isOpened():
        raise CliError(f"OpenCV cannot write {video_path} (no mp4v encoder); the PNG frames are still written")

    t0 = time.perf_counter()
    ious = []
    with open(out / "truth.jsonl", "w") as truth:
        for fr in scene.render_sequence(poses):
            cv2.imwrite(str(out / "frames" / f"{fr.index:05d}.png"), fr.frame)
            writer.write(fr.frame)
            truth.write(json.dumps({
                "frame": fr.index,
                "pose": fr.pose.tolist(),
                "joints3d": {side: {j: fr.joints3d[s, k].tolist() for k, j in enumerate(("shoulder", "elbow", "wrist", "hand_tip"))} for s, side in enumerate(("left", "right"))},
                "joints2d": {side: {j: fr.joints2d[s, k].tolist() for k, j in enumerate(("shoulder", "elbow", "wrist", "hand_tip"))} for s, side in enumerate(("left", "right"))},
            }) + "\n")
            gpu_labels = kernel.render(camera, body, fr.pose, size=camera.image_size)[0]
            for lab in (Label.LEFT, Label.RIGHT):
                a, b = fr.labels == lab, gpu_labels == lab
                union = np.logical_or(a, b).sum()
                ious.append(np.logical_and(a, b).sum() / union if union else 1.0)
    writer.release()
    elapsed = time.perf_counter() - t0
    body_mesh(body, poses[0]).export(out / "body.glb")

    print(f"rendered {len(poses)} frames at {camera.image_size[0]}x{camera.image_size[1]} in {elapsed:.1f} s")
    print(f"GPU silhouette vs scene arms: mean IoU {np.mean(ious):.4f} (min {np.min(ious):.4f})")
    print("wrote:")
    for name in ("demo.mp4", "frames/", "background.png", "truth.jsonl", "camera.json", "body.json", "body.glb"):
        print(f"  {out / name}")
    return 0


def cmd_poses(args) -> int:
    from .poseset import PoseSet

    out = Path(args.out)
    if out.exists() and not args.force:
        raise CliError(f"{out} exists; choose another -o or pass --force to replace it")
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


def cmd_info(args) -> int:
    from .gpu.device import print_info

    print_info()
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="armpose-gpu", description="Arm pose estimation by GPU template matching.")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="render a synthetic sequence (video + PNGs + ground truth) and check the GPU silhouettes")
    d.add_argument("-o", "--out", default="armpose-demo", help="output folder (default: ./armpose-demo)")
    d.add_argument("--frames", type=int, default=60, help="number of frames (default 60)")
    d.add_argument("--size", type=_size, default=(640, 480), help="frame size WIDTHxHEIGHT (default 640x480)")
    d.add_argument("--noise", type=float, default=2.0, help="sensor noise sigma in grey levels (default 2)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    d.set_defaults(func=cmd_demo)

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

    i = sub.add_parser("info", help="print the wgpu adapter in use")
    i.set_defaults(func=cmd_info)
    return p


def main(argv: list[str] | None = None) -> int:
    from .gpu.device import GPUUnavailableError

    args = build_parser().parse_args(argv)
    if getattr(args, "frames", 1) <= 0:
        print("armpose-gpu: error: --frames must be positive", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (CliError, ValueError, GPUUnavailableError) as exc:
        print(f"armpose-gpu: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
