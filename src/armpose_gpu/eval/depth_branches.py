"""The depth branches of an arm, for the evaluation's branch oracle: :mod:`armpose_gpu.matching.branches`,
where the matcher uses them (a view that misses an arm, matching.multiview.prefer_hidden)."""

from ..matching.branches import arm_pose_from_directions, depth_branches

__all__ = ["depth_branches", "arm_pose_from_directions"]
