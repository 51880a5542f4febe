#!/usr/bin/env python3
"""Accuracy benchmark of the segmentation in ordinary clothes, skin tones, light and scene changes.

    python tools/bench_appearance.py [--looks paper,shirt_white,...] [--renderers capsule,mesh]
                                     [--frames-per-clip 8] [--windows 2] [--step 3]
                                     [--paper-everywhere] [--json out.json]

Plays stretches of the held-out CMU clips (as tools/bench_accuracy.py does) in
every look of ``armpose_gpu.eval.appearance`` (shirts, skin tones, warm, cool
and side light, exposure +-10 %, a 1 px shake, a moved object, a bright room,
and a shirt of the skin's colour), rendered by the package's capsule scene and
by the independent mesh body (tools/mesh_scene.py). For each, with the default
matcher (refinement and tracking): the found rate of the arms the frame shows,
the wrist and elbow 2D errors (median, p90), the elbow-angle error, the median
IoU of each shown arm's segmented mask against the true arm pixels (0 where
the segmentation gave it no region), the skin
step's time, and the wrist median as a ratio of the paper look's (black shirt,
the renderer's own skin) on the same renderer. The baseline in the same run is
the paper's segmentation (``SegmentationConfig.paper()``: background difference
and brightness threshold) on the paper look, or on every look with
``--paper-everywhere``. A look in ``LOW_CONTRAST`` must give no arms: its row
reports the share of arm-frames reported ``low_contrast``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.appearance import APPEARANCES, LOW_CONTRAST
from armpose_gpu.eval.bench import metadata
from armpose_gpu.eval.metrics import ArmErrors, arm_errors, summarise
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.gpu import get_gpu
from armpose_gpu.model.solids import Label

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_accuracy import held_out_sequences, visible  # noqa: E402
from mesh_scene import MeshScene  # noqa: E402

RENDERERS = {
    "capsule": lambda cam, body, look: SceneRenderer(cam, body, noise_sigma=2.0, seed=11, appearance=look),
    "mesh": lambda cam, body, look: MeshScene(cam, body, noise_sigma=3.0, seed=11, appearance=look),
}


def arm_iou(seg, labels: np.ndarray, side: int) -> float:
    """IoU of an arm's segmented region (working pixels; merged arms their share of the region, or all of
    it) against the true arm pixels; 0 where the segmentation gave the arm no region."""
    arm = seg.arms[side]
    if arm.region is None:
        return 0.0
    h, w = seg.skin.shape
    truth = labels == (Label.LEFT if side == 0 else Label.RIGHT)
    if truth.shape != (h, w):
        truth = cv2.resize(truth.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    mask = arm.region.full_mask((w, h))
    return float(np.count_nonzero(mask & truth) / max(np.count_nonzero(mask | truth), 1))


def run_look(m, scene, seqs, body, cam) -> dict:
    m.set_background(scene.background)
    errs = [ArmErrors(), ArmErrors()]
    ious, skin_ms, low = [], [], []
    for seq in seqs:
        m.reset_tracking()
        for truth in seq:
            fr = scene.render(truth)
            r = m.match_frame(fr.frame)
            vis = visible(fr.labels)
            arm_errors(errs, truth, r.pose_array(), body, cam, vis)
            seg = m.last_segmentation
            skin_ms.append(seg.timings["skin_ms"])
            for s in range(2):
                if vis[s]:
                    low.append(r.arms[s].status == "low_contrast")
                    ious.append(arm_iou(seg, fr.labels, s))
    out = {side: summarise(errs[s]) for s, side in enumerate(("left", "right"))}
    both = ArmErrors()
    for e in errs:
        for k in vars(both):
            getattr(both, k).extend(getattr(e, k))
    out["both"] = summarise(both)
    out["iou_median"] = float(np.median(ious)) if ious else None
    out["iou_p10"] = float(np.percentile(ious, 10)) if ious else None
    out["skin_ms"] = float(np.median(skin_ms))
    out["low_contrast_rate"] = float(np.mean(low)) if low else 0.0
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--looks", default=",".join(APPEARANCES), help="comma-separated names of eval.appearance")
    p.add_argument("--renderers", default="capsule,mesh")
    p.add_argument("--frames-per-clip", type=int, default=8)
    p.add_argument("--windows", type=int, default=2)
    p.add_argument("--step", type=int, default=3)
    p.add_argument("--paper-everywhere", action="store_true", help="the paper's segmentation on every look too")
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    looks = [s for s in args.looks.split(",") if s]
    bad = [s for s in looks if s not in APPEARANCES]
    if bad:
        p.error(f"unknown look(s) {', '.join(bad)}; choose from {', '.join(APPEARANCES)}")
    renderers = [s for s in args.renderers.split(",") if s]
    if any(r not in RENDERERS for r in renderers):
        p.error(f"--renderers: choose from {', '.join(RENDERERS)}")
    size = (640, 480)
    cam = default_camera(size)
    body = ap.BodyModel()
    seqs = held_out_sequences(args.frames_per_clip, args.step, args.windows)
    gpu = get_gpu()
    out = {
        "benchmark": "appearance",
        "frames_per_look": int(sum(len(s) for s in seqs)),
        "meta": metadata(gpu),
        "armpose_gpu": ap.__version__,
        "renderers": {},
    }
    print(f"adapter: {out['meta']['adapter']}; {out['frames_per_look']} held-out frames per look at 640x480")
    colour = ap.Matcher(cam, body)
    paper = ap.Matcher(cam, body, segmentation=ap.SegmentationConfig.paper())
    t_start = time.perf_counter()
    for rname in renderers:
        rows = {}
        for look in looks:
            scene = RENDERERS[rname](cam, body, APPEARANCES[look])
            rows[look] = {"colour": run_look(colour, scene, seqs, body, cam)}
            if args.paper_everywhere or look == "paper":
                rows[look]["paper_segmentation"] = run_look(paper, scene, seqs, body, cam)
        ref = rows.get("paper", {}).get("colour", {}).get("both", {}).get("wrist_2d_px", {}).get("median")
        print(f"\n{rname}  (wrist 2D px median/p90 over both arms; ratio to the paper look's median)")
        print(
            f"  {'look':22s} {'found':>6s} {'wrist':>12s} {'ratio':>6s} {'elbow deg':>9s} {'IoU':>5s} {'skin ms':>7s}"
        )
        for look, row in rows.items():
            for mode, r in row.items():
                b = r["both"]
                w = b["wrist_2d_px"]
                ratio = w["median"] / ref if (w["median"] is not None and ref) else None
                r["wrist_ratio_to_paper_look"] = ratio
                name = look if mode == "colour" else "  paper segmentation"
                if look in LOW_CONTRAST and mode == "colour":
                    print(f"  {name:22s} low_contrast on {100 * r['low_contrast_rate']:.0f} % of arm-frames")
                    continue
                fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
                print(
                    f"  {name:22s} {100 * b['found_rate']:5.1f}% {fmt(w['median'], '5.1f')}/{fmt(w['p90'], '<6.1f')}"
                    f" {fmt(ratio, '6.2f')} {fmt(b['elbow_angle_deg']['median'], '9.1f')}"
                    f" {fmt(r['iou_median'], '5.2f')} {r['skin_ms']:7.2f}"
                )
        out["renderers"][rname] = rows
    out["seconds"] = time.perf_counter() - t_start
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
