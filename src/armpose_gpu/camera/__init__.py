"""The camera: the 3x4 projection matrix C of the paper's eq.(1) with lens
distortion (camera/camera.py), and its calibration from photos of a box (camera/calibration.py)."""

from .camera import Camera, default_camera

__all__ = ["Camera", "default_camera"]
