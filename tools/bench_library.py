#!/usr/bin/env python3
"""Benchmark: building the template library on the adapter in use, against the NumPy reference.

    python tools/bench_library.py [--size 640x480] [--poses N] [--repeat 3] [--numpy-templates 64] [--json out.json]

Times TemplateLibrary.build (the GPU path: silhouette mask, dilate, thin,
grade, crop) over the default pose set, the median of --repeat runs after a
warm-up, and the NumPy reference on a subset in the same process; reports
templates/s for both, their ratio, and the library's size in memory and on disk.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.bench import metadata
from armpose_gpu.gpu import get_gpu
from armpose_gpu.poses.poseset import PoseSet
from armpose_gpu.templates.library import TemplateLibrary


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="640x480")
    p.add_argument("--poses", type=int, default=None, help="first N poses of the default set (default: all 4796)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--numpy-templates", type=int, default=64)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    camera = default_camera((w, h))
    body = ap.BodyModel()
    poses = PoseSet.default()
    if args.poses:
        poses = PoseSet(poses.poses[: args.poses])
    gpu = get_gpu()

    TemplateLibrary.build(camera, body, PoseSet(poses.poses[:8]))  # warm-up: pipelines compiled
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        lib = TemplateLibrary.build(camera, body, poses)
        times.append(time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as d:
        disk = lib.save(Path(d) / "lib.npz").stat().st_size

    sub = PoseSet(poses.poses[: max(1, args.numpy_templates // 2)])
    t = time.perf_counter()
    ref = TemplateLibrary.build(camera, body, sub, backend="numpy")
    np_time = time.perf_counter() - t

    med = statistics.median(times)
    gpu_rate = len(lib) / med
    np_rate = len(ref) / np_time
    result = {
        "benchmark": "template library build",
        "size": [w, h],
        "poses": len(poses),
        "templates": len(lib),
        "gpu_seconds_median": med,
        "gpu_seconds_all": times,
        "gpu_templates_per_s": gpu_rate,
        "numpy_templates": len(ref),
        "numpy_seconds": np_time,
        "numpy_templates_per_s": np_rate,
        "speedup_vs_numpy": gpu_rate / np_rate,
        "memory_mb": lib.nbytes / 1e6,
        "disk_mb": disk / 1e6,
        "meta": metadata(gpu),
        "armpose_gpu": ap.__version__,
    }
    print(f"adapter: {result['meta']['adapter']} ({result['meta']['driver']})")
    print(f"library {w}x{h}: {len(poses)} poses, {len(lib)} templates")
    print(
        f"  GPU build   {med:7.2f} s median of {args.repeat} (spread {min(times):.2f}-{max(times):.2f})  "
        f"{gpu_rate:8.1f} templates/s"
    )
    print(f"  NumPy ref   {np_time:7.2f} s for {len(ref)} templates                 {np_rate:8.1f} templates/s")
    print(f"  speed-up    {gpu_rate / np_rate:7.1f}x")
    print(f"  size        {lib.nbytes / 1e6:.1f} MB in memory, {disk / 1e6:.1f} MB on disk")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
