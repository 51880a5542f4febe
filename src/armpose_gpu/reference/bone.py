"""NumPy reference of score.wgsl's ``bones_main``: eq.(2) of a drawn bone against an input.

The model image is graded from segments (the arm's bone, its links' visible
stretches, see :mod:`armpose_gpu.matching.bone`) instead of a thinned silhouette:
``m = 255 (R + 1 - d) / (R + 1)`` within ``d <= R`` of the nearest segment,
``d`` the Euclidean distance of the pixel centre (x, y) to it, 0 elsewhere
(the grade of :mod:`armpose_gpu.reference.morphology` without its rounding to
u8). A segment at ``EMPTY`` is absent. Pixels are those of the pose's box
(already clipped to the image).
"""

from __future__ import annotations

import numpy as np

from .score import eq2

__all__ = ["grade_bone", "score_bone", "polyline", "EMPTY"]

EMPTY = np.array([-1.0e6, -1.0e6])  # both ends of an absent (hidden) segment


def polyline(points: np.ndarray) -> np.ndarray:
    """Segments (k - 1, 2, 2) joining consecutive points (k, 2)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[:-1], p[1:]], axis=1)


def grade_bone(segments: np.ndarray, box, radius: int) -> np.ndarray:
    """Graded image (float64, box-sized) of ``segments`` (k, 2, 2): (start, end) pixels each."""
    x0, y0, x1, y1 = (int(v) for v in box)
    r = float(radius)
    if x1 <= x0 or y1 <= y0:
        return np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)))
    ys, xs = np.mgrid[y0:y1, x0:x1]
    px = np.stack([xs, ys], axis=-1).astype(np.float64)
    d2 = np.full(xs.shape, np.inf)
    for a, b in np.asarray(segments, dtype=np.float64):
        if a[0] <= EMPTY[0] / 2:
            continue
        d = b - a
        t = np.clip(((px - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        q = a + t[..., None] * d
        d2 = np.minimum(d2, np.sum((px - q) ** 2, axis=-1))
    dist = np.sqrt(d2)
    return np.where(dist <= r, 255.0 * (r + 1.0 - dist) / (r + 1.0), 0.0)


def score_bone(p: np.ndarray | None, p_box, sum_p2: float, segments: np.ndarray, box, radius: int) -> float:
    """eq.(2) of the input crop ``p`` at ``p_box`` against the bone ``segments`` graded in ``box``."""
    m = grade_bone(segments, box, radius)
    sum_m2 = float(np.sum(m * m))
    if p is None or m.size == 0:
        return eq2(0.0, sum_p2 if p is not None else 0.0, sum_m2)
    x0, y0 = max(p_box[0], box[0]), max(p_box[1], box[1])
    x1, y1 = min(p_box[2], box[2]), min(p_box[3], box[3])
    cross = 0.0
    if x1 > x0 and y1 > y0:
        a = p[y0 - p_box[1] : y1 - p_box[1], x0 - p_box[0] : x1 - p_box[0]].astype(np.float64)
        b = m[y0 - box[1] : y1 - box[1], x0 - box[0] : x1 - box[0]]
        cross = float(np.sum(a * b))
    return eq2(cross, sum_p2, sum_m2)
