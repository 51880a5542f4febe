"""Temporal smoothing of estimates: the One Euro filter (Casiez, Roussel, Vogel, CHI 2012).

A low-pass filter whose cut-off rises with speed: steady poses are smoothed
hard (``min_cutoff`` Hz), fast motion follows with little lag (``beta``).
Applied per arm to the shoulder quaternion (kept on one hemisphere,
renormalised) and the elbow angle. Off by default: the raw stream is what
the matcher found.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.pose import ELBOW, SHOULDER

__all__ = ["OneEuroFilter", "PoseFilter"]


class OneEuroFilter:
    def __init__(self, *, min_cutoff: float = 1.0, beta: float = 0.05, d_cutoff: float = 1.0) -> None:
        if min_cutoff <= 0 or d_cutoff <= 0 or beta < 0:
            raise ValueError("OneEuroFilter: min_cutoff and d_cutoff must be > 0, beta >= 0")
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self.x = None
        self.dx = None
        self.t = None

    @staticmethod
    def _alpha(cutoff: float, dt: float) -> float:
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def reset(self) -> None:
        self.x = self.dx = self.t = None

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self.x is None or t <= self.t:
            self.x, self.dx, self.t = x.copy(), np.zeros_like(x), t
            return x.copy()
        dt = t - self.t
        dx = (x - self.x) / dt
        a_d = self._alpha(self.d_cutoff, dt)
        self.dx = a_d * dx + (1 - a_d) * self.dx
        cutoff = self.min_cutoff + self.beta * np.abs(self.dx)
        a = np.array([self._alpha(c, dt) for c in np.atleast_1d(cutoff)]).reshape(x.shape)
        self.x = a * x + (1 - a) * self.x
        self.t = t
        return self.x.copy()


class PoseFilter:
    """One Euro filters for both arms of a :class:`~armpose_gpu.matching.matcher.FrameResult` (in place).

    Called with the result, its time in seconds, the body and the camera of the frame as given; with several
    views a list of cameras (the matcher's ``frame_cameras``), and ``joints2d_views`` follow the smoothed pose.
    """

    def __init__(self, **options) -> None:
        self.options = options
        self.quat = [OneEuroFilter(**options), OneEuroFilter(**options)]
        self.elbow = [OneEuroFilter(**options), OneEuroFilter(**options)]

    def __call__(self, result, t: float, body, camera):
        from ..model.pose import JOINTS, forward_kinematics

        pose = result.pose_array()
        for s, arm in enumerate(result.arms):
            if not arm.found:
                self.quat[s].reset()
                self.elbow[s].reset()
                continue
            q = arm.shoulder_quat
            if self.quat[s].x is not None and np.dot(q, self.quat[s].x) < 0:
                q = -q  # the same rotation on the filter's hemisphere
            q = self.quat[s](q, t)
            arm.shoulder_quat = q / np.linalg.norm(q)
            arm.elbow_angle = float(self.elbow[s](np.array([arm.elbow_angle]), t)[0])
            pose[SHOULDER[s]] = arm.shoulder_quat
            pose[ELBOW[s]] = arm.elbow_angle
        filled = np.where(np.isnan(pose), [1, 0, 0, 0, 1, 0, 0, 0, 0, 0], pose)
        joints = forward_kinematics(body, filled)[0]
        several = isinstance(camera, (list, tuple))  # several views: the joints in each view's pixels
        cameras = list(camera) if several else [camera]
        px = [c.project(joints, distort=True) for c in cameras]  # pixels of the frames as given (the lens, if any)
        for s, arm in enumerate(result.arms):
            if arm.found:
                arm.joints3d = {j: joints[s, k].copy() for k, j in enumerate(JOINTS)}
                arm.joints2d = {j: px[0][s, k].copy() for k, j in enumerate(JOINTS)}
                if several:
                    arm.joints2d_views = [arm.joints2d] + [
                        {j: p[s, k].copy() for k, j in enumerate(JOINTS)} for p in px[1:]
                    ]
        return result
