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
