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
    # the arms cannot be told from the clothes (a shirt of the skin's colour, or too little contrast):
    # no estimate rather than one in the wrong place
    LOW_CONTRAST = "low_contrast"


@dataclass(frozen=True, kw_only=True)
class SegmentationConfig:
    """Thresholds; ``None`` chooses automatically (see :mod:`armpose_gpu.segmentation.segmenter`)."""

    # "colour": skin is what looks more like the subject's skin than like the clothes (any shirt, any
    # skin tone; :mod:`.colour`); "brightness": the paper's, skin is what is brighter than a black shirt
    skin_model: str = "colour"
    diff_threshold: float | None = None  # grey levels, largest channel difference
    brightness_threshold: float | None = None  # skin_model="brightness": grey level separating skin from the shirt
    # the background subtraction: a gain and offset per channel fitted to each frame (exposure, white
    # balance), and a pixel compared with the range of the background within shake_px pixels
    normalise_exposure: bool = True
    shake_px: int = 1
    # foreground farther than this (pixels at 640) from what is connected to the torso and face is not
    # the subject (a moved object) and is dropped; 0 keeps all of it
    person_gap_at_640: float = 16.0
    # the colour models (:class:`~.colour.ColourModel`): how many frames they learn from, the share of
    # the generic skin prior kept, the density floor of a colour unlike both; and the confusion of
    # the face's and the clothes' colours (:mod:`.colour`) above which the arms are LOW_CONTRAST
    colour_frames: int = 12
    colour_prior_share: float = 0.2
    colour_floor: float = 0.5
    low_contrast_confusion: float = 0.3
    min_area_at_640: float = 60.0  # pixels at 640 px width, scaled by (width/640)^2
    # auto diff threshold = max(min_diff, noise_factor * sigma): beyond the background's local range (shake_px),
    # which the noise of the background itself already widens
    noise_factor: float = 3.5
    min_diff: float = 10.0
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

    @classmethod
    def paper(cls, **changes) -> SegmentationConfig:
        """The paper's segmentation, exactly: a plain background difference (no exposure fit, no
        shake range, nothing dropped as apart from the subject) and the brightness threshold, for a
        black shirt and bright skin."""
        base = dict(
            skin_model="brightness",
            normalise_exposure=False,
            shake_px=0,
            person_gap_at_640=0.0,
            noise_factor=4.5,
            min_diff=18.0,
        )
        return cls(**{**base, **changes})

    def __post_init__(self) -> None:
        if self.skin_model not in ("colour", "brightness"):
            raise ValueError(f"SegmentationConfig.skin_model must be 'colour' or 'brightness', got {self.skin_model!r}")
        if self.brightness_threshold is not None and self.skin_model != "brightness":
            raise ValueError(
                "SegmentationConfig.brightness_threshold applies to the paper's skin model only: "
                "give skin_model='brightness' with it, or leave it out for the colour model"
            )
        if not isinstance(self.shake_px, int) or isinstance(self.shake_px, bool) or not 0 <= self.shake_px <= 5:
            raise ValueError(
                f"SegmentationConfig.shake_px must be a whole number of pixels 0..5, got {self.shake_px!r}"
            )
        if not isinstance(self.colour_frames, int) or isinstance(self.colour_frames, bool) or self.colour_frames < 1:
            raise ValueError(
                f"SegmentationConfig.colour_frames must be a whole number >= 1, got {self.colour_frames!r}"
            )
        for name in ("colour_prior_share", "low_contrast_confusion"):
            if not isinstance(getattr(self, name), (int, float)) or not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"SegmentationConfig.{name} must be in [0, 1], got {getattr(self, name)!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "skin_model" or (v is None and f.name in ("diff_threshold", "brightness_threshold")):
                continue
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"SegmentationConfig.{f.name} must be a finite number >= 0, got {v!r}")
