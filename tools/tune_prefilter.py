#!/usr/bin/env python3
"""How the prefilter thresholds (eq.3-7) were chosen: recall of the exhaustive winner vs candidates.

    python tools/tune_prefilter.py [--frames-per-clip 12]

On held-out frames (clean synthetic scene), for each arm the exhaustive
search's best template is found; for each threshold setting the script
reports how often that winner passes the prefilter (recall) and the median
number of candidates scored. The default MatchConfig (0.45, 0.45, 30) is one
step looser than the tightest setting that kept every winner, as a margin for
bodies and cameras that differ from the synthetic ones.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from bench_accuracy import held_out_sequences

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.matching.config import MatchConfig
from armpose_gpu.matching.prefilter import prefilter


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames-per-clip", type=int, default=12)
    args = p.parse_args()
    cam = default_camera((640, 480))
    body = ap.BodyModel()
    m = ap.Matcher(cam, body, refine=False, track=False, prefilter=False)
    scene = SceneRenderer(cam, body, noise_sigma=2.0, seed=11)
    m.set_background(scene.background)
    lib = m.library
    cases = []  # (side, input bbox, exhaustive winner)
    for seq in held_out_sequences(args.frames_per_clip, 2):
        for pose in seq:
            seg = m.segmenter.segment(scene.render(pose).frame)
            m.scoring.set_inputs(seg.arms)
            for side, arm in enumerate(seg.arms):
                if not arm.usable:
                    continue
                cand, _ = prefilter(lib, side, arm.bbox, MatchConfig(), enabled=False)
                scores = m.scoring.templates([cand], [side])
                cases.append((side, arm.bbox, int(cand[np.argmin(scores)])))
    print(f"{len(cases)} arm inputs from held-out frames")
    print(" min_iou  max_aspect  max_centre   recall  median candidates")
    for iou, asp, dist in [
        (0.6, 0.3, 20),
        (0.5, 0.4, 25),
        (0.45, 0.45, 30),
        (0.4, 0.5, 35),
        (0.3, 0.6, 45),
        (0.2, 0.8, 60),
    ]:
        cfg = MatchConfig(min_iou=iou, max_aspect_diff=asp, max_centre_dist=dist)
        hit, counts = 0, []
        for side, bbox, win in cases:
            cand, _ = prefilter(lib, side, bbox, cfg)
            counts.append(len(cand))
            hit += win in set(cand.tolist())
        print(f"   {iou:4.2f}      {asp:4.2f}       {dist:4.0f}    {hit / len(cases):6.1%}   {np.median(counts):6.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
