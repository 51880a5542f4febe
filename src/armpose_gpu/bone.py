"""The model's bone drawn directly: refinement's fast model image (paper 2.6, beyond the paper).

Thinning the rendered image of an arm (section 2.4) leaves, up to a pixel or
two, the projection of the arm's axis where its skin is seen: from a little
past the sleeve's end, through the elbow and the wrist, to about the centre
of the hand's end cap. Perspective maps segments to segments, so
that skeleton is a polyline of four projected points, and its graded image
(distance to the polyline, the same fall-off as the chain's) can be computed
for any pixel without rendering, dilating or thinning. One dispatch scores
all 32 perturbations of a refinement step this way (score.wgsl
``bones_main``), several times cheaper than render + thin + grade.

Measured against the chain's own templates (120 library poses per arm,
640x480): eq.(2) between the two images is 0.035-0.041 median, 0.13 p90
(identical images score 0, disjoint 1; a good template match scores 0.1-0.2).
What it leaves out: parts of the arm hidden behind the torso, the head or the
other arm (the chain renders them hidden). The template search, which finds
the first estimate, always uses the rendered chain.
"""

from __future__ import annotations

import numpy as np

from ._checks import check_backend, check_working_camera
from .body import BodyModel
from .camera import Camera
from .pose import as_pose_array, forward_kinematics
from .reference.bone import score_bone

__all__ = ["bone_points", "bone_boxes", "BoneScorer", "START_RADII", "END_RADII"]

# where the skeleton of a thinned arm begins and ends, in radii: past the sleeve's end by
# half an upper-arm radius, and 1.25 hand radii short of the finger tips (the hand capsule's
# end cap centre is 1 radius short). Chosen by refining 48 frames of four training clips
# (never the held-out ones) rendered with radii x0.8, x1 and x1.25: 1.0 / 1.25 / 1.5 end
# radii gave summed median wrist errors of 10.7 / 9.3 / 9.2 px, 1.25 the middle of the flat part.
START_RADII = 0.5
END_RADII = 1.25


def bone_points(camera: Camera, body: BodyModel, poses, sides) -> np.ndarray:
    """(N, 4, 2) pixels of the bone of arm ``sides[i]`` (0 left, 1 right; or one int for all)
    in ``poses[i]``: past the sleeve's end, elbow, wrist, short of the finger tips."""
    p = as_pose_array(poses)
    sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
    j = forward_kinematics(body, p)[np.arange(len(p)), sides]
    sh, el, wr, tip = j[:, 0], j[:, 1], j[:, 2], j[:, 3]
    up = (el - sh) / body.upper_arm_length
    start = sh + up * min(body.sleeve_length + START_RADII * body.upper_arm_radius, 0.9 * body.upper_arm_length)
    fore = (tip - wr) / body.hand_length
    end = tip - fore * min(END_RADII * body.hand_radius, 0.9 * body.hand_length)
    return camera.project(np.stack([start, el, wr, end], axis=1))


def bone_boxes(points: np.ndarray, radius: int, image_size: tuple[int, int]) -> np.ndarray:
    """(N, 4) integer boxes x0, y0, x1, y1 (exclusive) holding each bone's graded image, clipped to the image."""
    r = float(radius) + 1.0
    w, h = image_size
    lo = np.floor(points.min(axis=1) - r)
    hi = np.ceil(points.max(axis=1) + r) + 1
    box = np.concatenate([lo, hi], axis=1)
    box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0, w)
    box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0, h)
    return box.astype(np.int64)


class BoneScorer:
    """eq.(2) of poses' drawn bones against the current inputs; the PoseScorer interface.

    ``kernel`` a :class:`~armpose_gpu.gpu.score.ScoreKernel` (GPU, one dispatch per
    call) or None (the NumPy reference).
    """

    def __init__(self, camera: Camera, body: BodyModel, radius: int, *, backend: str = "wgpu", kernel=None) -> None:
        check_working_camera(camera)
        check_backend(backend)
        if backend == "wgpu" and kernel is None:
            raise ValueError("the wgpu backend needs a ScoreKernel")
        self.camera = camera
        self.body = body
        self.radius = int(radius)
        self.kernel = kernel if backend == "wgpu" else None
        self._inputs = None

    def set_inputs(self, arms) -> None:
        self._inputs = arms
        if self.kernel is not None:
            self.kernel.set_inputs(arms)

    def score(self, poses, sides) -> np.ndarray:
        """eq.(2) (N,) of arm ``sides[i]``'s bone in ``poses[i]`` against that arm's input."""
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        pts = bone_points(self.camera, self.body, p, sides)
        boxes = bone_boxes(pts, self.radius, self.camera.image_size)
        if self.kernel is not None:
            return self.kernel.score_bones(pts, boxes, sides, self.radius).astype(np.float64)
        out = np.empty(len(p))
        for i in range(len(p)):
            a = self._inputs[sides[i]]
            out[i] = score_bone(a.graded, a.bbox, a.sum_p2 if a.graded is not None else 0.0, pts[i], boxes[i], self.radius)
        return out
