"""Matching (paper 2.5): the bounding-box prefilter of eq.(3)-(7).

A template is scored by eq.(2) only if its bounding box resembles the input's:

* eq.(3)-(4): the IoU of the two boxes is at least ``min_iou``;
* eq.(5)-(6): the aspect ratios differ by at most ``max_aspect_diff``
  (as ``|log(a_t / a_i)|``, symmetric in the two);
* eq.(7): the box centres are at most ``max_centre_dist`` apart (pixels at
  640 px width, scaled with the working width).

When no template passes, the thresholds are relaxed by ``relax_factor`` per
step (IoU divided, the others multiplied) rather than returning nothing.
"""

from __future__ import annotations

import numpy as np

from ..templates.library import TemplateLibrary
from .config import MatchConfig

__all__ = ["prefilter", "bbox_iou"]


def bbox_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) with many (T, 4), boxes x0, y0, x1, y1 (exclusive)."""
    ix = np.clip(np.minimum(boxes[:, 2], box[2]) - np.maximum(boxes[:, 0], box[0]), 0, None)
    iy = np.clip(np.minimum(boxes[:, 3], box[3]) - np.maximum(boxes[:, 1], box[1]), 0, None)
    inter = ix.astype(np.float64) * iy
    area = (boxes[:, 2] - boxes[:, 0]).astype(np.float64) * (boxes[:, 3] - boxes[:, 1])
    union = area + (box[2] - box[0]) * (box[3] - box[1]) - inter
    return np.divide(inter, union, out=np.zeros(len(boxes)), where=union > 0)


def prefilter(
    library: TemplateLibrary, side: int, bbox, config: MatchConfig, *, enabled: bool = True
) -> tuple[np.ndarray, int]:
    """Template indices of arm ``side`` whose boxes pass eq.(3)-(7) for the input ``bbox``.

    Returns (indices, relaxation steps used). With ``enabled=False`` every
    visible template of the arm is returned (exhaustive search).
    """
    sel, boxes, log_aspect, centre = library.prefilter_table(side)
    if not enabled or len(sel) == 0:
        return sel, 0
    box = np.asarray(bbox, dtype=np.float64)
    iou = bbox_iou(box, boxes)
    a_in = (box[2] - box[0]) / max(box[3] - box[1], 1)
    aspect = np.abs(log_aspect - np.log(max(a_in, 1e-6)))
    c_in = np.array([(box[0] + box[2] - 1) / 2, (box[1] + box[3] - 1) / 2])
    d = centre - c_in
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    scale = library.image_size[0] / 640.0
    t_iou, t_asp, t_dist = config.min_iou, config.max_aspect_diff, config.max_centre_dist * scale
    for step in range(config.max_relax_steps + 1):
        ok = (iou >= t_iou) & (aspect <= t_asp) & (dist <= t_dist)
        if ok.sum() >= min(config.min_candidates, len(sel)):
            return sel[ok], step
        t_iou /= config.relax_factor
        t_asp *= config.relax_factor
        t_dist *= config.relax_factor
    return sel, config.max_relax_steps + 1
