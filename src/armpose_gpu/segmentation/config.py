"""The segmentation's settings, and what it says of each arm."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import Enum

import numpy as np

__all__ = ["SegmentationConfig", "Status"]


class Status(str, Enum):
    """What the segmentation found of one arm."""

    FOUND = "found"  # a region of its own
    MISSING = "missing"  # no region near its shoulder
    MERGED = "merged"  # in one region with the other arm or with the face


@dataclass(frozen=True, kw_only=True)
class SegmentationConfig:
    """Thresholds; ``None`` chooses automatically (see :mod:`armpose_gpu.segmentation.segmenter`)."""

    diff_threshold: float | None = None  # grey levels, largest channel difference
    brightness_threshold: float | None = None  # grey level separating skin from the black shirt
    min_area_at_640: float = 60.0  # pixels at 640 px width, scaled by (width/640)^2
    noise_factor: float = 4.5  # auto diff threshold = max(min_diff, noise_factor * sigma)
    min_diff: float = 18.0
    # a face region this much larger than the head (or with a quarter of an arm's skin outside the
    # head's expected place) is merged with an arm
    face_area_factor: float = 1.4
    reach_factor: float = 1.6  # how far (x the sleeve end's projected distance) an arm may start from its shoulder
    # regions within reach of a shoulder compete by their distance to it minus this times the
    # square root of their area, so that a speck of noise at the shoulder does not beat the arm
    # a little farther away
    size_weight: float = 0.5
    # a region nearest to both shoulders holds both arms, unless another region of at least this
    # fraction of a whole arm's skin (as the camera sees it) can take one side
    split_area_fraction: float = 0.1

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.name in ("diff_threshold", "brightness_threshold"):
                continue
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"SegmentationConfig.{f.name} must be a finite number >= 0, got {v!r}")
