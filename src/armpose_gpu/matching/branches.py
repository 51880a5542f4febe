"""The depth branches of an arm: poses that one camera cannot tell apart.

With the shoulder fixed, an arm's image fixes the elbow and the wrist only up
to their camera rays: the elbow lies where its ray meets the sphere of the
upper arm's length about the shoulder (two points, one nearer the camera),
and the wrist where its ray meets the sphere of the forearm's length about
that elbow (two again). The up to four poses so found have the same 2D
shoulder, elbow and wrist, and nearly the same silhouette; they differ in
depth, and in the elbow's flexion.
"""

from __future__ import annotations

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER, arm_from_directions, forward_kinematics

__all__ = ["depth_branches", "arm_pose_from_directions"]


def _ray_sphere(origin: np.ndarray, direction: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Ray parameters (2,) where origin + t direction meets the sphere; a tangent's nearest point twice if it misses."""
    oc = origin - centre
    b = float(direction @ oc)
    c = float(oc @ oc) - radius * radius
    disc = b * b - c
    if disc <= 0.0:
        return np.array([-b, -b])
    r = np.sqrt(disc)
    return np.array([-b - r, -b + r])


def arm_pose_from_directions(upper: np.ndarray, fore: np.ndarray, twist_hint: np.ndarray) -> tuple[np.ndarray, float]:
    """Shoulder quaternion and flexion that point the upper arm along ``upper`` and the forearm along ``fore``.

    ``twist_hint`` (4,) is a shoulder quaternion whose twist is kept when the
    arm is straight (the forearm then says nothing about it).
    """
    u = upper / np.linalg.norm(upper)
    f = fore / np.linalg.norm(fore)
    q, flex = arm_from_directions(u[None], f[None], twist_hint=np.asarray(twist_hint)[None], straight_tol=1e-3)
    return q[0], float(flex[0])


def depth_branches(body: BodyModel, camera: Camera, pose: np.ndarray, side: int) -> np.ndarray:
    """Poses (K, 10), K <= 4, equal to ``pose`` but for arm ``side`` on each of its depth branches.

    Row 0 is ``pose`` itself; the others move the elbow and/or the wrist to
    the other point of their camera ray (duplicates, where a ray is tangent,
    are dropped).
    """
    pose = np.asarray(pose, dtype=np.float64)
    j = forward_kinematics(body, pose)[0, side]
    shoulder, elbow, wrist = j[0], j[1], j[2]
    o = camera.center
    out = [pose.copy()]
    de = (elbow - o) / np.linalg.norm(elbow - o)
    dw = (wrist - o) / np.linalg.norm(wrist - o)
    for te in _ray_sphere(o, de, shoulder, body.upper_arm_length):
        e = o + te * de
        for tw in _ray_sphere(o, dw, e, body.forearm_length):
            w = o + tw * dw
            if np.linalg.norm(e - elbow) < 1e-3 and np.linalg.norm(w - wrist) < 1e-3:
                continue
            q, flex = arm_pose_from_directions(e - shoulder, w - e, pose[SHOULDER[side]])
            row = pose.copy()
            row[SHOULDER[side]] = q
            row[ELBOW[side]] = flex
            if all(
                np.max(np.abs(forward_kinematics(body, row)[0, side, 1:3] - forward_kinematics(body, r)[0, side, 1:3]))
                > 1e-3
                for r in out
            ):
                out.append(row)
    return np.stack(out)
