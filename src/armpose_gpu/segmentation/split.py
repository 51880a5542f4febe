"""Best efforts for both arms in one skin region (hands touching, arms crossed): split the region in two.

With an estimate of the pose (the previous frame's, or a first estimate of
this one) each pixel goes to the arm whose projected links are nearer
(:func:`split_merged`); with none, each arm is grown from its shoulder inside
the region (:func:`split_merged_at_shoulders`). Either way the halves are
graded and given to the arms, marked ``best_effort``, and the shared region is
kept on the :class:`~.regions.Segmentation` so that a later estimate can draw
the line again.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from .config import Status
from .projection import ProjectedBody
from .regions import Region, Segmentation, crop_region

__all__ = [
    "Grader",
    "grow_from_shoulders",
    "labels_by_links",
    "merged_region",
    "segment_distance",
    "split_merged",
    "split_merged_at_shoulders",
    "use_split",
]

# regions -> their graded crops (image, bbox), None where a region is None or grades to nothing
Grader = Callable[[list[Region | None]], list[tuple[np.ndarray, tuple] | None]]


def merged_region(seg: Segmentation, view: ProjectedBody) -> Region | None:
    """The region both arms are in (the face's expected pixels taken away), or None if they are apart."""
    if seg.shared is not None:
        return seg.shared
    a, b = seg.left, seg.right
    if not (a.status == b.status == Status.MERGED and a.region is not None and a.region is b.region):
        return None
    return view.without_face(a.region)  # the face may be in the same region


def split_merged(seg: Segmentation, joints2d: np.ndarray, view: ProjectedBody, grade: Grader) -> bool:
    """Best effort for both arms in one region: split it by an estimate of the pose.

    ``joints2d`` (2, 4, 2): the pose's joints in working pixels (the previous
    frame's, or a first estimate of this one). Each pixel of the shared
    region goes to the arm whose projected links (shoulder-elbow-wrist-hand)
    are nearer. Returns True if both halves are usable; the arms then carry
    ``best_effort`` with their graded halves.
    """
    region = merged_region(seg, view)
    if region is None:
        return False
    return use_split(seg, region, labels_by_links(region, joints2d), view.min_area, grade)


def segment_distance(pts: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(n,) distances of the points ``pts`` (n, 2) from the segment ``p0``-``p1``."""
    d = p1 - p0
    t = np.clip(((pts - p0) @ d) / max(d @ d, 1e-9), 0, 1)
    return np.linalg.norm(pts - (p0 + t[:, None] * d), axis=1)


def labels_by_links(region: Region, joints2d: np.ndarray) -> np.ndarray:
    """(h, w) uint8 over the region's bbox: 1 where the left arm's links (``joints2d[0]``, 4 joints) are
    nearer to a pixel of the region, 2 where the right arm's are, 0 off the region."""
    pts = region.points()
    dist = np.full((2, len(pts)), np.inf)
    for s in range(2):
        for k in range(3):
            dist[s] = np.minimum(dist[s], segment_distance(pts, joints2d[s, k], joints2d[s, k + 1]))
    mine = np.zeros(region.mask.shape, np.uint8)
    mine[np.nonzero(region.mask)] = np.where(dist[0] <= dist[1], 1, 2)
    return mine


def split_merged_at_shoulders(seg: Segmentation, view: ProjectedBody, grade: Grader, dilate_radius: int) -> bool:
    """Best effort for both arms in one region with no estimate to split it by.

    Each arm is grown from the region's pixels nearest its shoulder, one
    pixel a step and only inside the region, so that a pixel goes to the
    shoulder it is nearer to along the region (hands touching are cut where
    they touch). A first split for matching; :func:`split_merged` with the
    estimate it gives draws the line again (crossed arms).
    """
    region = merged_region(seg, view)
    if region is None:
        return False
    # grow through the whole region, the face included (an arm across the face goes on
    # beyond it), from seeds outside the face; the face's pixels are dropped afterwards
    whole = seg.left.region if seg.shared is None else region  # not split yet: the arms share it
    labels = grow_from_shoulders(whole, region, view.shoulder_px, max(2.0, dilate_radius))
    if labels is None:
        return False
    return use_split(seg, region, labels, view.min_area, grade)


def grow_from_shoulders(
    whole: Region, region: Region, shoulder_px: np.ndarray, seed_radius: float
) -> np.ndarray | None:
    """Labels 1 (left) and 2 (right) over ``region``'s bbox, grown through ``whole`` (which holds ``region``).

    The seeds are ``region``'s pixels within ``seed_radius`` of its pixel
    nearest each shoulder (``shoulder_px`` (2, 2)); a pixel equally near both
    fronts goes to the left arm. None if the seeds of both shoulders touch
    (they reach the region at one place: nothing to grow from).
    """
    x0, y0, x1, y1 = whole.bbox
    mask = whole.mask.astype(np.uint8)
    outside = np.zeros_like(mask, dtype=bool)
    rx0, ry0, rx1, ry1 = region.bbox
    outside[ry0 - y0 : ry1 - y0, rx0 - x0 : rx1 - x0] = region.mask
    ys, xs = np.nonzero(outside)
    pts = np.stack([xs + x0, ys + y0], axis=1).astype(np.float64)
    labels = np.zeros(mask.shape, np.uint8)
    for s in range(2):
        d = np.linalg.norm(pts - shoulder_px[s], axis=1)
        near = np.linalg.norm(pts - pts[np.argmin(d)], axis=1) <= seed_radius
        labels[ys[near], xs[near]] = np.where(labels[ys[near], xs[near]] == 0, s + 1, 255)
    if (labels == 1).sum() == 0 or (labels == 2).sum() == 0 or np.any(labels == 255):
        return None  # both shoulders reach the region at one place: nothing to grow from
    kernel = np.ones((3, 3), np.uint8)
    while True:
        free = (labels == 0) & (mask > 0)
        grow = [cv2.dilate((labels == s + 1).astype(np.uint8), kernel).astype(bool) & free for s in range(2)]
        if not (grow[0].any() or grow[1].any()):
            break
        labels[grow[0] & ~grow[1]] = 1
        labels[grow[1] & ~grow[0]] = 2
        both = grow[0] & grow[1]
        if both.any():  # equally near both: the first arm's, so that the fronts stop
            labels[both] = 1
    labels[~outside] = 0
    return labels[ry0 - y0 : ry1 - y0, rx0 - x0 : rx1 - x0]


def use_split(seg: Segmentation, region: Region, labels: np.ndarray, min_area: float, grade: Grader) -> bool:
    """Give each arm the pixels of ``region`` labelled 1 (left) and 2 (right), graded.

    False, and ``seg`` unchanged, if a part has fewer than ``min_area`` pixels
    or grades to nothing.
    """
    parts = []
    for lab in (1, 2):
        keep = (labels == lab) & region.mask
        if np.count_nonzero(keep) < min_area:
            return False
        parts.append(crop_region(keep, region.bbox))
    graded = grade(parts)
    if graded[0] is None or graded[1] is None:
        return False
    for arm, part, g in zip(seg.arms, parts, graded):
        arm.region = part
        arm.set_graded(g)
        arm.best_effort = True
    seg.shared = region
    return True
