"""Matching (paper 2.5-2.6): the eq.(3)-(7) prefilter, the eq.(2) template
search, refinement one joint at a time, the bone score, tracking, and the
Matcher that runs a frame through the whole pipeline."""

from .config import MatchConfig
from .matcher import ArmResult, FrameResult, Matcher, match_frame, set_background

__all__ = ["MatchConfig", "Matcher", "FrameResult", "ArmResult", "match_frame", "set_background"]
