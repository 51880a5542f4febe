"""armpose-gpu: arm joint angles from one calibrated camera by matching CG model
images on the GPU (WGSL compute shaders through wgpu-py).

See DESIGN.md for the conventions; the public API::

    import armpose_gpu as ap
    camera = ap.Camera(C)
    body = ap.BodyModel(upper_arm_length=0.29)
"""

from .body import BodyModel
from .camera import Camera
from .pose import JointLimits, Pose, forward_kinematics, mirror_poses
from .primitives import Label

__version__ = "0.1.0"

__all__ = ["BodyModel", "Camera", "Pose", "JointLimits", "Label", "forward_kinematics", "mirror_poses", "__version__"]
