"""Matching (paper 2.5-2.6): the eq.(3)-(7) prefilter, the eq.(2) template
search, refinement one joint at a time, the bone and silhouette scorers,
tracking, and the Matcher that runs a frame through the whole pipeline."""

from .config import MatchConfig
from .matcher import Matcher, default_matcher, match_frame, set_background
from .prefilter import bbox_iou, prefilter
from .result import ArmResult, FrameResult
from .scorers import BoneScorer, PoseScorer

__all__ = [
    "MatchConfig",
    "Matcher",
    "FrameResult",
    "ArmResult",
    "match_frame",
    "set_background",
    "default_matcher",
    "prefilter",
    "bbox_iou",
    "PoseScorer",
    "BoneScorer",
]
