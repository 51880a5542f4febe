"""Poses from optical motion capture (paper 2.3): BVH import and retargeting
(poses/mocap.py) and the pose set that the template library is rendered from (poses/poseset.py)."""

from .poseset import PoseSet

__all__ = ["PoseSet"]
