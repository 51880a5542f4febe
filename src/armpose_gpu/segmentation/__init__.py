"""The input image (paper 2.4): background subtraction, skin, labeling, the
assignment of regions to the left arm, the right arm and the face, the split
of merged regions, and the graded arm images the matcher scores.

One module per step: :mod:`.background`, :mod:`.skin`, :mod:`.regions`
(labeling, and the data handed on), :mod:`.projection` (where the body is
seen), :mod:`.assignment`, :mod:`.split`, :mod:`.grading`; :mod:`.segmenter`
runs them in order.
"""

from .background import BackgroundModel, estimate_noise_sigma
from .config import SegmentationConfig, Status
from .projection import ProjectedBody
from .regions import ArmInput, Region, Segmentation
from .segmenter import Segmenter

__all__ = [
    "ArmInput",
    "BackgroundModel",
    "ProjectedBody",
    "Region",
    "Segmentation",
    "SegmentationConfig",
    "Segmenter",
    "Status",
    "estimate_noise_sigma",
]
