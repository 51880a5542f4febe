"""Labeling (paper 2.4): the skin mask's connected regions, with bounding box, centre of gravity and area,
and what the segmentation hands the matcher (an :class:`ArmInput` per arm in a :class:`Segmentation`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..reference.score import sum_sq
from .config import Status

__all__ = ["ArmInput", "Region", "Segmentation", "chain_disk", "crop_region", "half_resolution", "label_regions"]


@dataclass
class Region:
    """A connected skin region (working pixels)."""

    mask: np.ndarray  # (h, w) bool, cropped to bbox
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive)
    cog: np.ndarray  # (2,) centre of gravity
    area: int
    _pixels: np.ndarray | None = field(default=None, repr=False, compare=False)
    # the mask dilated by the chain's disk (same bbox), where labeling already made it
    dilated: np.ndarray | None = field(default=None, repr=False, compare=False)
    _points: np.ndarray | None = field(default=None, repr=False, compare=False)

    def points(self) -> np.ndarray:
        """(n, 2) float64 working-pixel coordinates (x, y) of every pixel of the region (made once)."""
        if self._points is None:
            ys, xs = np.nonzero(self.mask)
            self._points = np.stack([xs + self.bbox[0], ys + self.bbox[1]], axis=1).astype(np.float64)
        return self._points

    def full_mask(self, size: tuple[int, int]) -> np.ndarray:
        m = np.zeros((size[1], size[0]), bool)
        x0, y0, x1, y1 = self.bbox
        m[y0:y1, x0:x1] = self.mask
        return m

    def distance_to(self, point: np.ndarray) -> float:
        """Distance from ``point`` to the region's nearest skin pixel (0 on the region)."""
        x0, y0, x1, y1 = self.bbox
        ix, iy = int(round(point[0])), int(round(point[1]))
        if x0 <= ix < x1 and y0 <= iy < y1 and self.mask[iy - y0, ix - x0]:
            return 0.0
        if self._pixels is None:
            # from outside, the nearest pixel is on the region's boundary: only those are kept
            m = np.ascontiguousarray(self.mask).view(np.uint8)
            inner = cv2.erode(m, None, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            ys, xs = np.nonzero(m > inner)
            self._pixels = np.stack([xs + x0, ys + y0], axis=1).astype(np.float64)
        d = self._pixels - point
        return float(np.sqrt(np.min(np.einsum("ij,ij->i", d, d))))


@dataclass
class ArmInput:
    """One arm of the input, ready for the prefilter (eq.3-7) and eq.(2)."""

    side: int  # 0 left, 1 right
    status: Status
    region: Region | None = None
    graded: np.ndarray | None = None  # (h, w) uint8 cropped to its nonzero bbox
    bbox: tuple[int, int, int, int] | None = None  # of graded, working pixels
    sum_p2: float = 0.0
    best_effort: bool = False  # MERGED, and given its part of the shared region (face taken away, or split)

    @property
    def found(self) -> bool:
        return self.status == Status.FOUND

    def set_graded(self, graded: tuple[np.ndarray, tuple[int, int, int, int]]) -> None:
        """Take a graded crop (image, bbox) and its sum of squares (eq.(2)'s self term)."""
        self.graded, self.bbox = graded
        self.sum_p2 = sum_sq(self.graded)

    @property
    def usable(self) -> bool:
        """Found, or merged with the face but separable (a best effort): worth matching."""
        return (self.found or self.best_effort) and self.graded is not None

    @property
    def aspect(self) -> float:
        if self.bbox is None:
            return 0.0
        x0, y0, x1, y1 = self.bbox
        return (x1 - x0) / max(y1 - y0, 1)

    @property
    def centre(self) -> np.ndarray | None:
        if self.bbox is None:
            return None
        x0, y0, x1, y1 = self.bbox
        return np.array([(x0 + x1 - 1) / 2.0, (y0 + y1 - 1) / 2.0])


@dataclass
class Segmentation:
    """What the matcher needs from one frame."""

    left: ArmInput
    right: ArmInput
    face: Region | None
    skin: np.ndarray  # (h, w) bool skin mask at the working resolution
    regions: list[Region]
    thresholds: dict
    timings: dict = field(default_factory=dict)
    shared: Region | None = None  # the region both arms were in, once it has been split

    @property
    def arms(self) -> tuple[ArmInput, ArmInput]:
        return (self.left, self.right)


def crop_region(mask: np.ndarray, bbox: tuple) -> Region:
    """A Region of the True pixels of ``mask`` (placed at ``bbox``'s corner), cropped to them."""
    ys, xs = np.nonzero(mask)
    x0, y0 = int(xs.min()), int(ys.min())
    sub = mask[y0 : ys.max() + 1, x0 : xs.max() + 1]
    bx, by = bbox[0] + x0, bbox[1] + y0
    return Region(
        sub,
        (bx, by, bx + sub.shape[1], by + sub.shape[0]),
        np.array([xs.mean() + bbox[0], ys.mean() + bbox[1]]),
        int(len(ys)),
    )


def half_resolution(region: Region) -> Region:
    """The region as a camera of half the resolution would see it (area-averaged mask >= 1/2)."""
    x0, y0, x1, y1 = region.bbox
    ex, ey = x0 - x0 % 2, y0 - y0 % 2
    w = (x1 - ex + 1) // 2 * 2
    h = (y1 - ey + 1) // 2 * 2
    full = np.zeros((h, w), np.float32)
    full[y0 - ey : y1 - ey, x0 - ex : x1 - ex] = region.mask
    half = cv2.resize(full, (w // 2, h // 2), interpolation=cv2.INTER_AREA) >= 0.5
    if not half.any():
        return Region(np.zeros((1, 1), bool), (ex // 2, ey // 2, ex // 2 + 1, ey // 2 + 1), region.cog / 2, 0)
    return crop_region(half, (ex // 2, ey // 2))


def chain_disk(r: int) -> np.ndarray:
    """The operator chain's digital disk dx^2 + dy^2 <= r^2, (2r+1, 2r+1) uint8.

    cv2's MORPH_ELLIPSE is a little larger; with this disk a labeled region of
    the dilated skin is exactly the chain's dilated mask.
    """
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx * xx + yy * yy <= r * r).astype(np.uint8)


def label_regions(skin: np.ndarray, disk: np.ndarray, min_area: float) -> list[Region]:
    """Connected regions after the paper's expansion; each holds its own skin pixels.

    ``skin`` (h, w) uint8 0/1; ``disk`` the expansion (:func:`chain_disk`);
    regions of fewer than ``min_area`` skin pixels are dropped. Each region
    keeps its expanded mask as ``dilated`` (the chain's dilation of it).
    """
    bx, by, bw, bh = cv2.boundingRect(skin)  # work only where there is skin
    if bw == 0 or bh == 0:
        return []
    r = disk.shape[0] // 2 + 1
    ih, iw = skin.shape
    ox, oy = max(bx - r, 0), max(by - r, 0)
    roi = skin[oy : min(by + bh + r, ih), ox : min(bx + bw + r, iw)]
    grown = cv2.dilate(roi, disk)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    skin = roi
    out = []
    for k in range(1, n):
        x, y, w, h, grown_area = stats[k]
        if grown_area < min_area:  # the skin in it is smaller still
            continue
        grown_k = labels[y : y + h, x : x + w] == k
        sub = grown_k & (skin[y : y + h, x : x + w] > 0)
        mo = cv2.moments(sub.view(np.uint8), binaryImage=True)
        area = int(mo["m00"])
        if area < min_area:
            continue
        x, y = x + ox, y + oy
        cog = np.array([mo["m10"] / area + x, mo["m01"] / area + y])
        region = Region(sub, (int(x), int(y), int(x + w), int(y + h)), cog, area, dilated=grown_k)
        out.append(region)
    return out
