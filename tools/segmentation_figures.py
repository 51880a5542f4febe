#!/usr/bin/env python3
"""The pictures of docs/segmentation.md: every look of eval.appearance with what the segmentation found.

    python tools/segmentation_figures.py [-o docs/images]

Writes ``segmentation_looks.jpg`` (one tile per look on the mesh body: the
frame, the subject's left arm outlined in green, the right in red, the face
in blue, the status under it) and ``segmentation_paper_vs_colour.jpg`` (a
light-grey shirt and dark skin: the paper's brightness threshold against the
colour model, the skin mask in white).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.appearance import APPEARANCES
from armpose_gpu.poses.mocap import read_bvh, retarget
from armpose_gpu.segmentation import Segmenter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mesh_scene import MeshScene  # noqa: E402

COLOURS = {"left": (60, 200, 60), "right": (60, 60, 230), "face": (230, 120, 40)}


def outline(img: np.ndarray, region, colour) -> None:
    if region is None:
        return
    mask = region.full_mask((img.shape[1], img.shape[0])).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, contours, -1, colour, 2, cv2.LINE_AA)


def segmented(scene, pose, config=None, warm: int = 3):
    cam, body = scene.camera, scene.body
    seg = Segmenter(cam, body, config=config)
    seg.set_background(scene.background)
    fr = scene.render(pose)
    for _ in range(warm):  # the colours learnt over a few frames, as in a video
        s = seg.segment(fr.frame)
    return fr, s


def tile(scene, pose, title: str, crop) -> np.ndarray:
    fr, s = segmented(scene, pose)
    img = fr.frame.copy()
    for side, arm in zip(("left", "right"), s.arms):
        outline(img, arm.region, COLOURS[side])
    outline(img, s.face, COLOURS["face"])
    x0, y0, x1, y1 = crop
    t = cv2.resize(img[y0:y1, x0:x1], (240, 200), interpolation=cv2.INTER_AREA)
    status = s.left.status.value if s.left.status == s.right.status else f"{s.left.status.value}/{s.right.status.value}"
    band = np.full((34, t.shape[1], 3), 255, np.uint8)
    cv2.putText(band, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(band, status, (4, 29), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (90, 90, 90), 1, cv2.LINE_AA)
    return np.concatenate([t, band])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--out", type=Path, default=Path("docs/images"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    cam, body = default_camera((640, 480)), ap.BodyModel()
    pose = retarget(read_bvh(Path(ap.__file__).parent / "data" / "demo_heldout.bvh"))[45]
    crop = (120, 40, 520, 373)
    tiles = [
        tile(MeshScene(cam, body, seed=3, appearance=look), pose, name, crop) for name, look in APPEARANCES.items()
    ]
    cols = 6
    while len(tiles) % cols:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.concatenate(tiles[i : i + cols], axis=1) for i in range(0, len(tiles), cols)]
    path = args.out / "segmentation_looks.jpg"
    cv2.imwrite(str(path), np.concatenate(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {path}")
    scene = MeshScene(cam, body, seed=3, appearance=APPEARANCES["grey_shirt_dark_skin"])
    panels = []
    for name, config in (("paper: brightness threshold", ap.SegmentationConfig.paper()), ("colour model", None)):
        fr, s = segmented(scene, pose, config)
        x0, y0, x1, y1 = crop
        mask = cv2.cvtColor(s.skin.astype(np.uint8) * 255, cv2.COLOR_GRAY2BGR)[y0:y1, x0:x1]
        both = np.concatenate([fr.frame[y0:y1, x0:x1], mask], axis=1)
        cv2.putText(both, name, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        panels.append(both)
    path = args.out / "segmentation_paper_vs_colour.jpg"
    cv2.imwrite(str(path), cv2.resize(np.concatenate(panels), None, fx=0.6, fy=0.6), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
