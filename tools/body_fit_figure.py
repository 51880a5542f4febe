#!/usr/bin/env python3
"""The guided sequence's picture for docs/body-fit.md: one frame of each step, side by side.

python tools/body_fit_figure.py [-o docs/images/guided_sequence.jpg]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from armpose_gpu.bodyfit import GUIDED_STEPS, guided_sequence
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", type=Path, default=ROOT / "docs" / "images" / "guided_sequence.jpg")
    args = p.parse_args(argv)
    poses = guided_sequence(hold=0.4, lag=0.0)
    steps = len(GUIDED_STEPS) - 1
    scene = SceneRenderer(default_camera((640, 480)), seed=2, noise_sigma=0.0)
    tiles = []
    for k, (name, _, _) in enumerate(GUIDED_STEPS[1:-1], start=1):
        i = int(round(k / steps * (len(poses) - 1) + 0.2 * len(poses) / steps))  # inside the hold
        i = min(i, len(poses) - 1)
        img = scene.render(poses[i]).frame[30:450].copy()
        cv2.putText(img, f"{k}. {name}", (14, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 3, cv2.LINE_AA)
        cv2.putText(
            img, f"t = {i / 30:.1f} s", (14, 400), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (230, 230, 230), 2, cv2.LINE_AA
        )
        tiles.append(cv2.resize(img, (320, 210), interpolation=cv2.INTER_AREA))
    row = np.concatenate([np.concatenate(tiles[:3], axis=1), np.concatenate(tiles[3:], axis=1)], axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), row, [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"{args.out} ({row.shape[1]}x{row.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
