#!/usr/bin/env python3
"""Throughput of `armpose-gpu batch` with 1 and 2 workers, beside `armpose-gpu run`, and its cost per chunk.

python tools/bench_batch.py [--frames 600] [--sessions 2] [--repeat 3] [--json out.json]

Renders ``--sessions`` synthetic sessions of ``--frames`` frames each (held-out motion capture, 640x480,
one camera, FFV1), then times, alternating, ``--repeat`` times each:

* ``run`` on each session in turn (the baseline: one process, one matcher);
* ``batch`` with 1 worker and with 2 workers, chunks of ``--chunk-frames``;
* ``batch`` with 1 worker and chunks of ``--small-chunk`` frames: the extra time per extra chunk
  is the cost of a chunk (its warm-up frames, its task, its record).

Every time is a whole command's wall clock (start-up included); the report gives medians. The library is
built once before the timings (in ``--cache-dir``, default a folder of this run).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def render_sessions(root: Path, n_sessions: int, frames: int) -> Path:
    import armpose_gpu as ap
    from armpose_gpu.camera import default_camera
    from armpose_gpu.eval.scene import SceneRenderer
    from armpose_gpu.poses.mocap import read_bvh, retarget

    camera = default_camera((640, 480))
    body = ap.BodyModel()
    camera.save(root / "camera.json")
    body.save(root / "body.json")
    clip = retarget(read_bvh(Path(ap.__file__).parent / "data" / "demo_heldout.bvh"))
    sessions = []
    for k in range(n_sessions):
        scene = SceneRenderer(camera, body, noise_sigma=2.0, seed=k)
        idx = (np.arange(frames) + 37 * k) % (2 * len(clip) - 2)
        idx = np.where(idx < len(clip), idx, 2 * len(clip) - 2 - idx)  # back and forth through the clip
        w = cv2.VideoWriter(str(root / f"s{k}.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, camera.image_size)
        for fr in scene.render_sequence(clip[idx]):
            w.write(fr.frame)
        w.release()
        cv2.imwrite(str(root / f"bg{k}.png"), scene.background)
        sessions.append(
            {
                "name": f"s{k}",
                "videos": [f"s{k}.mkv"],
                "cameras": ["camera.json"],
                "backgrounds": [f"bg{k}.png"],
                "body": "body.json",
            }
        )
    manifest = root / "sessions.json"
    manifest.write_text(json.dumps({"sessions": sessions}, indent=1))
    return manifest


def timed(argv: list) -> float:
    from armpose_gpu.app.cli import main

    t = time.perf_counter()
    rc = main([str(a) for a in argv])
    if rc != 0:
        raise SystemExit(f"{argv[0]} failed ({rc})")
    return time.perf_counter() - t


STARTUP: list = []  # batch's start-up of each timed job: Ray, and the first worker's matcher and library
FIXUPS: list = []  # (fix-ups, frames they matched again) of each timed job


def timed_batch(argv: list, out: Path) -> float:
    t = timed(argv)
    report = json.loads((out / "batch-report.json").read_text())
    STARTUP.append(report["timings"].get("first_prepare_done_s", 0.0))
    FIXUPS.append((sum(s["fixups"] for s in report["sessions"]), sum(s["fixup_frames"] for s in report["sessions"])))
    return t


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--sessions", type=int, default=2)
    p.add_argument("--chunk-frames", type=int, default=150)
    p.add_argument("--small-chunk", type=int, default=60)
    p.add_argument("--warmup", type=int, default=30)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cache-dir")
    p.add_argument("--json")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        cache = args.cache_dir or str(root / "cache")
        manifest = render_sessions(root, args.sessions, args.frames)
        sessions = json.loads(manifest.read_text())["sessions"]
        total = args.sessions * args.frames

        def run_all(k):
            return sum(
                timed(
                    [
                        "run",
                        root / s["videos"][0],
                        "--camera",
                        root / "camera.json",
                        "--background",
                        root / s["backgrounds"][0],
                        "--body",
                        root / "body.json",
                        "--cache-dir",
                        cache,
                        "-o",
                        root / f"run{k}_{s['name']}.jsonl",
                    ]
                )
                for s in sessions
            )

        def batch(k, workers, chunk):
            out = root / f"batch{k}_{workers}_{chunk}"
            return timed_batch(
                [
                    "batch",
                    manifest,
                    "-o",
                    out,
                    "--workers",
                    workers,
                    "--chunk-frames",
                    chunk,
                    "--warmup",
                    args.warmup,
                    "--cache-dir",
                    cache,
                ],
                out,
            )

        run_all("warm")  # builds the library
        small = f"batch, 1 worker, chunks of {args.small_chunk}"
        modes = {
            "run": run_all,
            "batch, 1 worker": lambda k: batch(k, 1, args.chunk_frames),
            "batch, 2 workers": lambda k: batch(k, 2, args.chunk_frames),
            small: lambda k: batch(k, 1, args.small_chunk),
        }
        times = {m: [] for m in modes}
        for k in range(args.repeat):
            for m, f in modes.items():
                times[m].append(f(k))
                print(f"  rep {k}: {m}: {times[m][-1]:.1f} s", file=sys.stderr)
    med = {m: float(np.median(v)) for m, v in times.items()}
    n_big = args.sessions * max(1, round(args.frames / args.chunk_frames))
    n_small = args.sessions * max(1, round(args.frames / args.small_chunk))
    per_chunk = (med[small] - med["batch, 1 worker"]) / (n_small - n_big)
    startup = float(np.median(STARTUP))
    print(
        f"{args.sessions} sessions of {args.frames} frames (640x480, one camera), chunks of {args.chunk_frames} "
        f"frames, warm-up {args.warmup}, median of {args.repeat} (whole commands, start-up included):"
    )
    for m, t in med.items():
        print(f"  {m:36s} {t:6.1f} s  {total / t:5.1f} frames/s  {med['run'] / t:4.2f}x run")
    warm_ms = args.warmup * med["run"] / total * 1e3
    print(
        f"  cost of a chunk (1 worker, {n_small} against {n_big} chunks): {per_chunk * 1e3:.0f} ms, of which its "
        f"{args.warmup} warm-up frames are {warm_ms:.0f} ms at run's speed"
    )
    print(
        f"  batch's start-up (Ray, the first worker's matcher): {startup:.1f} s median; fix-ups: "
        f"{sum(f for f, _ in FIXUPS)} in {len(FIXUPS)} jobs, {sum(n for _, n in FIXUPS)} frames matched again"
    )
    for m in ("batch, 1 worker", "batch, 2 workers"):
        print(f"  {m:36s} after its start-up: {total / (med[m] - startup):5.1f} frames/s")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "frames": args.frames,
                    "sessions": args.sessions,
                    "chunk_frames": args.chunk_frames,
                    "small_chunk": args.small_chunk,
                    "warmup": args.warmup,
                    "times": times,
                    "median_s": med,
                    "per_chunk_s": per_chunk,
                    "startup_s": STARTUP,
                    "fixups": FIXUPS,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
