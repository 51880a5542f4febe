#!/usr/bin/env python3
"""Generate the pose set that ships inside the package (src/armpose_gpu/data/poses_default.npz).

    python tools/make_default_poses.py [--clips data/mocap/train] [--n 4796]

Retargets every BVH clip of the folder (real CMU motion capture; see
SOURCES.md there) except the held-out ones, mirrors each frame, drops poses
outside the joint limits and farthest-point samples N poses. The held-out
clips (one per motion family) are never in the pose set: the accuracy
benchmark and the demo play them, so they measure motion the library has not
seen. The provenance (clips with their SHA-256, counts, parameters, the held-out
clips, the CMU acknowledgement) is stored in the file. It also writes the
first 150 frames of the demo's held-out clip to src/armpose_gpu/data/.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from armpose_gpu.poses.mocap import bvh_clips, clip_name, read_bvh_text
from armpose_gpu.poses.poseset import CMU_ACKNOWLEDGEMENT, DEFAULT_POSE_COUNT, PoseSet

ROOT = Path(__file__).resolve().parents[1]
HELD_OUT = [
    "cmu94_14_indian_dance.bvh",
    "cmu_salsaA13_salsa.bvh",
    "cmu05_19_modern_dance.bvh",
    "cmu06_15_basketball_dribble_shoot.bvh",
]
DEMO_CLIP = "cmu94_14_indian_dance.bvh"
DEMO_FRAMES = 150


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--clips",
        type=Path,
        default=ROOT / "data" / "mocap" / "train",
        help="folder of .bvh or .bvh.gz clips (default: the project's copy, data/mocap/train)",
    )
    ap.add_argument("--n", type=int, default=DEFAULT_POSE_COUNT)
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "src" / "armpose_gpu" / "data" / "poses_default.npz")
    args = ap.parse_args()
    every = bvh_clips(args.clips)
    clips = [c for c in every if clip_name(c) not in HELD_OUT]
    if not clips:
        print(f"no .bvh or .bvh.gz files in {args.clips}", file=sys.stderr)
        return 2
    ps = PoseSet.from_clips(clips, n=args.n, mirror=True)
    ps.provenance["held_out"] = [clip_name(c) for c in every if clip_name(c) in HELD_OUT]
    ps.provenance.update(
        {
            "generator": "tools/make_default_poses.py",
            "data": "CMU Graphics Lab Motion Capture Database, BVH conversions (see SOURCES.md beside the clips)",
            "acknowledgement": CMU_ACKNOWLEDGEMENT,
            "licence": "CMU: free for research and commercial use; may not be resold directly, even in converted form",
        }
    )
    sources = args.clips.parent / "SOURCES.md"
    if sources.exists():
        ps.provenance["sources_md_sha256"] = hashlib.sha256(sources.read_bytes()).hexdigest()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    ps.save(args.out)
    demo = next((c for c in every if clip_name(c) == DEMO_CLIP), None)
    if demo is not None:
        head, motion = read_bvh_text(demo).split("MOTION\n", 1)
        lines = motion.splitlines()
        out = args.out.parent / "demo_heldout.bvh"
        out.write_text(
            head
            + "MOTION\n"
            + f"Frames: {DEMO_FRAMES}\n"
            + lines[1]
            + "\n"
            + "\n".join(lines[2 : 2 + DEMO_FRAMES])
            + "\n"
        )
        print(f"demo clip: first {DEMO_FRAMES} frames of held-out {DEMO_CLIP} -> {out}")
    print(
        f"{len(ps)} poses from {len(clips)} clips ({ps.provenance['candidates']} candidates) -> {args.out} "
        f"({args.out.stat().st_size / 1e3:.0f} kB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
