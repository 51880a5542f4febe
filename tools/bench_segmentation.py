#!/usr/bin/env python3
"""Benchmark: extracting face and arms from a frame (host segmentation + GPU grading) against the NumPy chain.

    python tools/bench_segmentation.py [--size 640x480] [--frames 60] [--look paper] [--renderer mesh] [--json out.json]

Renders synthetic frames (mocap-like procedural motion, sensor noise 2, in
one look of armpose_gpu.eval.appearance; ``--renderer mesh``: the independent mesh body of
tools/mesh_scene.py, noise 3), warms up, then times
Segmenter.segment per frame in the same process for: the wgpu back-end, the
numpy back-end (same host steps, NumPy reference kernels for
dilate/thin/grade), and the paper's segmentation on wgpu
(SegmentationConfig.paper(): background difference and brightness, no
colour model), the baseline of the host steps. Reports the median and the
10-90 % spread per stage; ``host_ms`` is skin + regions (what runs on the
host), ``grade_ms`` the graded chain.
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
from armpose_gpu.eval.appearance import APPEARANCES
from armpose_gpu.eval.bench import metadata
from armpose_gpu.eval.scene import SceneRenderer, procedural_motion
from armpose_gpu.gpu import get_gpu
from armpose_gpu.segmentation import Segmenter


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="640x480")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--look", default="paper", choices=sorted(APPEARANCES))
    p.add_argument("--renderer", default="capsule", choices=("capsule", "mesh"))
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    cam = default_camera((w, h))
    body = ap.BodyModel()
    if args.renderer == "mesh":
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from mesh_scene import MeshScene

        scene = MeshScene(cam, body, noise_sigma=3.0, seed=1, appearance=APPEARANCES[args.look])
    else:
        scene = SceneRenderer(cam, body, noise_sigma=2.0, seed=1, appearance=APPEARANCES[args.look])
    frames = [scene.render(q).frame for q in procedural_motion(args.frames, seed=3)]
    gpu = get_gpu()
    out = {
        "benchmark": "segmentation",
        "size": [w, h],
        "frames": len(frames),
        "look": args.look,
        "renderer": args.renderer,
        "meta": metadata(gpu),
        "armpose_gpu": ap.__version__,
    }
    print(f"adapter: {out['meta']['adapter']} ({out['meta']['driver']}); {len(frames)} frames at {w}x{h}")
    runs = {
        "wgpu": dict(backend="wgpu"),
        "numpy": dict(backend="numpy"),
        "paper_wgpu": dict(backend="wgpu", config=ap.SegmentationConfig.paper()),
    }
    for backend, kw in runs.items():
        seg = Segmenter(cam, body, **kw)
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
        row["host_ms"] = float(np.median(np.add(stages["skin_ms"], stages["regions_ms"])))
        out[backend] = row
        print(
            f"  {backend:10s} {row['total_ms']:6.2f} ms median (p10 {row['p10_ms']:.2f}, p90 {row['p90_ms']:.2f})  "
            + "  ".join(f"{k} {row[k]:.2f}" for k in (*stages, "host_ms"))
        )
    out["speedup_vs_numpy"] = out["numpy"]["total_ms"] / out["wgpu"]["total_ms"]
    out["grade_speedup_vs_numpy"] = out["numpy"]["grade_ms"] / out["wgpu"]["grade_ms"]
    out["host_vs_paper"] = out["wgpu"]["host_ms"] / out["paper_wgpu"]["host_ms"]
    print(
        f"  whole extraction {out['speedup_vs_numpy']:.2f}x faster on the GPU; "
        f"grading {out['grade_speedup_vs_numpy']:.2f}x; the host steps {out['host_vs_paper']:.2f}x the paper's"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
