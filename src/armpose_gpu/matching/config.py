"""Matching (paper 2.5): the bounding-box prefilter of eq.(3)-(7) and the choice of the best template.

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

from dataclasses import dataclass

import numpy as np

__all__ = ["MatchConfig", "prefilter", "bbox_iou"]


@dataclass(frozen=True, kw_only=True)
class MatchConfig:
    """Thresholds of the prefilter and the refinement schedule (see docs/algorithm.md for how they were chosen)."""

    min_iou: float = 0.45
    max_aspect_diff: float = 0.45
    max_centre_dist: float = 30.0
    relax_factor: float = 1.6
    max_relax_steps: int = 8
    min_candidates: int = 8
    # refinement (paper 2.6): at most refine_iterations, the first coarse_iterations of
    # them at half the working resolution (4x fewer pixels), the rest at full
    refine_iterations: int = 5
    # the refinement's model image: "bone" draws each perturbed pose's bone (the skeleton
    # thinning would leave, armpose_gpu.matching.bone) and scores all 32 in one dispatch, about 20x
    # cheaper a step; "silhouette" renders, thins and grades them like the templates
    refine_model: str = "bone"
    coarse_iterations: int = 4  # "silhouette" only (at most refine_iterations of them)
    shoulder_step: float = 0.10  # radians about each axis
    elbow_step: float = 0.05  # radians; the 8 elbow steps are +-1..4 of it
    step_shrink: float = 0.5
    min_step_fraction: float = 0.2  # an arm stops when its step is below this fraction of the first
    # tracking: the previous frame's refined pose starts the refinement without a full
    # search when its eq.(2) score is at most this
    track_score: float = 0.25

    def __post_init__(self) -> None:
        if self.refine_model not in ("bone", "silhouette"):
            raise ValueError(f"MatchConfig.refine_model must be 'bone' or 'silhouette', got {self.refine_model!r}")
        for name in ("min_iou", "max_aspect_diff", "max_centre_dist", "shoulder_step", "elbow_step", "track_score"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"MatchConfig.{name} must be a finite number >= 0, got {v}")
        if self.relax_factor <= 1:
            raise ValueError("MatchConfig.relax_factor must be > 1")
        if not (0 < self.step_shrink < 1):
            raise ValueError("MatchConfig.step_shrink must be in (0, 1)")
        if self.refine_iterations < 0:
            raise ValueError("MatchConfig.refine_iterations must be >= 0")
        if self.coarse_iterations < 0:
            raise ValueError("MatchConfig.coarse_iterations must be >= 0")


def bbox_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) with many (T, 4), boxes x0, y0, x1, y1 (exclusive)."""
    ix = np.clip(np.minimum(boxes[:, 2], box[2]) - np.maximum(boxes[:, 0], box[0]), 0, None)
    iy = np.clip(np.minimum(boxes[:, 3], box[3]) - np.maximum(boxes[:, 1], box[1]), 0, None)
    inter = ix.astype(np.float64) * iy
    area = (boxes[:, 2] - boxes[:, 0]).astype(np.float64) * (boxes[:, 3] - boxes[:, 1])
    union = area + (box[2] - box[0]) * (box[3] - box[1]) - inter
    return np.divide(inter, union, out=np.zeros(len(boxes)), where=union > 0)


def _side_table(library, side: int):
    """Per arm, made once per library: visible templates, their boxes, log aspect ratios, centres."""
    cache = library.__dict__.setdefault("_prefilter_tables", {})
    if side not in cache:
        sel = np.flatnonzero((library.arm == side) & library.valid)
        cache[side] = (sel, library.bbox[sel].astype(np.float64), np.log(np.maximum(library.aspect[sel], 1e-6)),
                       library.centre[sel])
    return cache[side]


def prefilter(library, side: int, bbox, config: MatchConfig, *, enabled: bool = True) -> tuple[np.ndarray, int]:
    """Template indices of arm ``side`` whose boxes pass eq.(3)-(7) for the input ``bbox``.

    Returns (indices, relaxation steps used). With ``enabled=False`` every
    visible template of the arm is returned (exhaustive search).
    """
    sel, boxes, log_aspect, centre = _side_table(library, side)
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
