"""CG model images (paper 2.3-2.5): the operator chain that grades a silhouette
(dilate, thin, dilate, graded values), the renderer of model images, and the
template library rendered once per camera and body and cached on disk."""

from .chain import ChainParams, GradedCrop, arm_windows, crop_nonzero
from .library import TemplateLibrary
from .renderer import ModelImageRenderer

__all__ = ["TemplateLibrary", "ChainParams", "GradedCrop", "ModelImageRenderer", "arm_windows", "crop_nonzero"]
