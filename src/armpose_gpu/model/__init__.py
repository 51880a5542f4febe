"""The subject: the 8-DOF upper-body model (paper 2.2), the pose array and its
forward kinematics, quaternions, the body solids and a triangle mesh of them."""

from .body import BodyModel
from .pose import JointLimits, Pose, forward_kinematics, mirror_poses
from .solids import Label

__all__ = ["BodyModel", "Pose", "JointLimits", "forward_kinematics", "mirror_poses", "Label"]
