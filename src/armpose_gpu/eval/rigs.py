"""Named rigs of calibrated cameras around the subject, for multi-view scenes, tests and benchmarks.

Every camera is in the world frame of docs/algorithm.md: metres, origin at the
waist, +Y up, the subject faces +Z, +X is the subject's LEFT. Each camera
frames the arms' whole reach (shoulder plus upper arm, forearm and hand in any
direction) at 640x480, as ``default_camera`` does; tests/eval/test_rigs.py
checks it.

- ``front``: the default frontal camera, 2.2 m away (what one camera gives today).
- ``front+45``: the frontal camera and one 45 degrees to the subject's left
  (+X), 2.2 m from the subject's vertical axis and 0.35 m higher.
- ``three``: ``front+45`` and one 45 degrees to the subject's right (-X), as high.
- ``stereo``: two frontal cameras 12 cm apart with parallel optical axes, like the
  paper's stereo camera: view 0 at x = -6 cm (the subject's right), view 1 at x = +6 cm.

    from armpose_gpu.eval.rigs import rig
    cams = rig("front+45").cameras          # [Camera, Camera], 640x480
    matcher = ap.Matcher(cams, body)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera.camera import Camera, default_camera

__all__ = ["Rig", "RIG_NAMES", "RIG_OF_VIEWS", "rig", "side_camera", "stereo_pair"]

#: what every camera of a rig looks at: the chest, as default_camera
TARGET = (0.0, 0.5, 0.0)
#: the frontal camera's distance from the subject and field of view (default_camera)
DISTANCE = 2.2
FOV_Y_DEG = 48.0
#: the side cameras' height: 0.35 m above the frontal camera's 0.55 m, looking down about 10 degrees
SIDE_HEIGHT = 0.9
#: the stereo pair's baseline (metres)
STEREO_BASELINE = 0.12


@dataclass(frozen=True)
class Rig:
    """A named set of cameras in one world frame; view ``v`` is ``cameras[v]``."""

    name: str
    cameras: tuple[Camera, ...]
    description: str

    def __len__(self) -> int:
        return len(self.cameras)

    @property
    def eyes(self) -> np.ndarray:
        """(V, 3) where the cameras are, world metres."""
        return np.stack([c.center for c in self.cameras])


def side_camera(azimuth_deg: float, image_size=(640, 480), *, height: float = SIDE_HEIGHT) -> Camera:
    """A camera ``azimuth_deg`` around the subject's vertical axis from the front (positive toward +X,
    the subject's left), ``DISTANCE`` from the axis at ``height``, looking at ``TARGET``."""
    a = np.radians(azimuth_deg)
    eye = (DISTANCE * np.sin(a), height, DISTANCE * np.cos(a))
    return Camera.look_at(eye=eye, target=TARGET, image_size=tuple(image_size), fov_y_deg=FOV_Y_DEG)


def stereo_pair(image_size=(640, 480), *, baseline: float = STEREO_BASELINE) -> tuple[Camera, Camera]:
    """Two frontal cameras ``baseline`` apart along X with parallel optical axes, centred on
    ``default_camera``'s position: the one at -X (the subject's right) first."""
    front = default_camera(tuple(image_size))
    eye = front.center
    target = np.asarray(TARGET, dtype=np.float64)
    out = []
    for dx in (-baseline / 2, baseline / 2):
        shift = np.array([dx, 0.0, 0.0])
        out.append(
            Camera.look_at(eye=eye + shift, target=target + shift, image_size=tuple(image_size), fov_y_deg=FOV_Y_DEG)
        )
    return out[0], out[1]


def _front(size) -> tuple[Camera, ...]:
    return (default_camera(size),)


def _front45(size) -> tuple[Camera, ...]:
    return (default_camera(size), side_camera(45.0, size))


def _three(size) -> tuple[Camera, ...]:
    return (default_camera(size), side_camera(45.0, size), side_camera(-45.0, size))


_RIGS = {
    "front": (_front, "the frontal camera 2.2 m away (default_camera)"),
    "front+45": (_front45, "frontal, and 45 degrees to the subject's left, 0.35 m higher"),
    "three": (_three, "frontal, and 45 degrees to either side, 0.35 m higher"),
    "stereo": (lambda size: stereo_pair(size), "two frontal cameras 12 cm apart, parallel axes (the paper's)"),
}
RIG_NAMES = tuple(_RIGS)
#: the rig of ``armpose-gpu demo --views N`` and ``bench --views N``
RIG_OF_VIEWS = {1: "front", 2: "front+45", 3: "three"}


def rig(name: str, image_size: tuple[int, int] = (640, 480)) -> Rig:
    """The rig called ``name`` (one of ``RIG_NAMES``), every camera ``image_size`` pixels."""
    if name not in _RIGS:
        raise ValueError(f"unknown rig {name!r}; choose one of {', '.join(RIG_NAMES)}")
    make, description = _RIGS[name]
    return Rig(name, tuple(make(tuple(image_size))), description)
