"""NumPy reference of shaders/score.wgsl: the paper's eq.(2).

    eval = sum (p - m)^2 / sum (p^2 + m^2) = 1 - 2 sum(p m) / (sum p^2 + sum m^2)

Images are graded crops placed at their bounding boxes in the working image
(both 0 outside); the cross term needs only the boxes' intersection.
"""

from __future__ import annotations

import numpy as np

__all__ = ["eq2", "cross_term", "score_library", "sum_sq"]


def sum_sq(image: np.ndarray) -> float:
    """sum(p^2) of a graded image (u8), in float64: the self term of eq.(2) (0 for an empty image)."""
    return float(np.sum(image.astype(np.float64) ** 2))


def cross_term(p: np.ndarray, p_box, m: np.ndarray, m_box) -> float:
    """sum(p m) of two crops at boxes (x0, y0, x1, y1) of one image."""
    x0, y0 = max(p_box[0], m_box[0]), max(p_box[1], m_box[1])
    x1, y1 = min(p_box[2], m_box[2]), min(p_box[3], m_box[3])
    if x1 <= x0 or y1 <= y0:
        return 0.0
    a = p[y0 - p_box[1] : y1 - p_box[1], x0 - p_box[0] : x1 - p_box[0]].astype(np.float64)
    b = m[y0 - m_box[1] : y1 - m_box[1], x0 - m_box[0] : x1 - m_box[0]].astype(np.float64)
    return float(np.sum(a * b))


def eq2(cross: float, sum_p2: float, sum_m2: float) -> float:
    """eq.(2) from its three sums; 1 when both images are empty."""
    denom = sum_p2 + sum_m2
    if denom <= 0:
        return 1.0
    return float(min(max(1.0 - 2.0 * cross / denom, 0.0), 1.0))


def score_library(p: np.ndarray, p_box, sum_p2: float, library, candidates) -> np.ndarray:
    """eq.(2) of one graded input against library templates ``candidates`` (T,)."""
    out = np.empty(len(candidates))
    for k, t in enumerate(np.asarray(candidates)):
        out[k] = eq2(cross_term(p, p_box, library.template(t), library.bbox[t]), sum_p2, library.sum_m2[t])
    return out
