"""Synthetic skin regions for the segmentation's modules tested on their own (no rendering)."""

from __future__ import annotations

import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.segmentation import ProjectedBody, Region, SegmentationConfig
from armpose_gpu.segmentation.regions import crop_region
from armpose_gpu.templates.chain import ChainParams

SIZE = (640, 480)


def projected_body(config: SegmentationConfig | None = None) -> ProjectedBody:
    """The default body as the default 640x480 camera sees it (head near (320, 185), shoulders near
    (366, 240) left and (273, 240) right, an arm's reach about 71 px)."""
    return ProjectedBody(
        default_camera(SIZE), ap.BodyModel(), config or SegmentationConfig(), ChainParams.for_width(SIZE[0])
    )


def canvas() -> np.ndarray:
    return np.zeros((SIZE[1], SIZE[0]), bool)


def box(x0: int, y0: int, x1: int, y1: int, mask: np.ndarray | None = None) -> np.ndarray:
    m = canvas() if mask is None else mask
    m[y0:y1, x0:x1] = True
    return m


def bar(p: tuple[int, int], q: tuple[int, int], width: int, mask: np.ndarray | None = None) -> np.ndarray:
    """A straight limb from pixel ``p`` to ``q``, ``width`` px thick (OpenCV's line)."""
    import cv2

    m = canvas() if mask is None else mask
    u = m.astype(np.uint8)
    cv2.line(u, p, q, 1, width)
    m |= u.astype(bool)
    return m


def ellipse(cx: float, cy: float, ax: float, ay: float, mask: np.ndarray | None = None) -> np.ndarray:
    m = canvas() if mask is None else mask
    yy, xx = np.mgrid[: SIZE[1], : SIZE[0]]
    m |= ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 <= 1
    return m


def region(mask: np.ndarray) -> Region:
    """The region of a full-image mask's True pixels."""
    return crop_region(mask, (0, 0))
