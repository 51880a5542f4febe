"""The input image (paper 2.4): background subtraction, skin, labeling, the
assignment of regions to the left arm, the right arm and the face, the split
of merged regions, and the graded arm images the matcher scores."""

from .segmenter import BackgroundModel, SegmentationConfig, Segmenter

__all__ = ["Segmenter", "SegmentationConfig", "BackgroundModel"]
