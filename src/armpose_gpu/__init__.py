"""armpose-gpu: arm joint angles from one calibrated camera by matching CG model
images on the GPU (WGSL compute shaders through wgpu-py).

See DESIGN.md for the conventions; the public API::

    import armpose_gpu as ap
    camera = ap.Camera(C)
    body = ap.BodyModel(upper_arm_length=0.29)
    matcher = ap.Matcher(camera, body)
    matcher.set_background(background)
    result = matcher.match_frame(frame)
"""

from .bodyfit import fit_body
from .camera.camera import Camera
from .matching.config import MatchConfig
from .matching.matcher import ArmResult, FrameResult, Matcher, match_frame, set_background
from .model.body import BodyModel
from .model.pose import JointLimits, Pose, forward_kinematics, mirror_poses
from .model.solids import Label
from .poses.poseset import PoseSet
from .segmentation import SegmentationConfig

__version__ = "0.1.0"

__all__ = [
    "BodyModel",
    "Camera",
    "Pose",
    "JointLimits",
    "Label",
    "PoseSet",
    "Matcher",
    "MatchConfig",
    "SegmentationConfig",
    "FrameResult",
    "ArmResult",
    "match_frame",
    "set_background",
    "forward_kinematics",
    "fit_body",
    "mirror_poses",
    "__version__",
]
