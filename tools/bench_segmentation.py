#!/usr/bin/env python3
"""Benchmark: extracting face and arms from a frame (host segmentation + GPU grading) against the NumPy chain.

    python tools/bench_segmentation.py [--size 640x480] [--frames 60] [--json out.json]

Renders synthetic frames (mocap-like procedural motion, sensor noise 2),
warms both back-ends up, then times Segmenter.segment per frame for the
wgpu back-end and the numpy back-end (same host steps, NumPy reference
kernels for dilate/thin/grade) in the same process. Reports the median and
the 10-90 % spread per stage.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.bench import metadata
from armpose_gpu.eval.scene import SceneRenderer, procedural_motion
from armpose_gpu.gpu import get_gpu
from armpose_gpu.segmentation import Segmenter


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="640x480")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    cam = default_camera((w, h))
    body = ap.BodyModel()
    scene = SceneRenderer(cam, body, noise_sigma=2.0, seed=1)
    frames = [scene.render(q).frame for q in procedural_motion(args.frames, seed=3)]
    gpu = get_gpu()
    out = {
        "benchmark": "segmentation",
        "size": [w, h],
        "frames": len(frames),
        "meta": metadata(gpu),
        "armpose_gpu": ap.__version__,
    }
    print(f"adapter: {out['meta']['adapter']} ({out['meta']['driver']}); {len(frames)} frames at {w}x{h}")
    for backend in ("wgpu", "numpy"):
        seg = Segmenter(cam, body, backend=backend)
        seg.set_background(scene.background)
        for f in frames[:3]:
            seg.segment(f)  # warm-up
        total, stages = [], {}
        for f in frames:
            t = time.perf_counter()
            s = seg.segment(f)
            total.append((time.perf_counter() - t) * 1e3)
            for k, v in s.timings.items():
                stages.setdefault(k, []).append(v)
        row = {
            "total_ms": float(np.median(total)),
            "p10_ms": float(np.percentile(total, 10)),
            "p90_ms": float(np.percentile(total, 90)),
        }
        row.update({k: float(np.median(v)) for k, v in stages.items()})
        out[backend] = row
        print(
            f"  {backend:5s} {row['total_ms']:6.2f} ms median (p10 {row['p10_ms']:.2f}, p90 {row['p90_ms']:.2f})  "
            + "  ".join(f"{k} {row[k]:.2f}" for k in stages)
        )
    out["speedup_vs_numpy"] = out["numpy"]["total_ms"] / out["wgpu"]["total_ms"]
    out["grade_speedup_vs_numpy"] = out["numpy"]["grade_ms"] / out["wgpu"]["grade_ms"]
    print(
        f"  whole extraction {out['speedup_vs_numpy']:.2f}x faster on the GPU; "
        f"grading {out['grade_speedup_vs_numpy']:.2f}x"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
