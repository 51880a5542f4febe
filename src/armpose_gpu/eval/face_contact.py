"""Poses with a hand on the face, for the accuracy benchmark's face stretch and the tests (issue 16).

The held-out motion capture has few of them (19 frames of one salsa clip come within 3 cm of the
head), so they are made by inverse kinematics: a point on the head ellipsoid's front or own side,
mostly below the eyes; the hand laid on it (its middle, or its fingertips) along the face, not into
it; the elbow below the shoulder and in front of the body; the other arm from ``base``. Of these, only
poses whose elbow and wrist lie within ``floor_cm`` of some pose of the pose set are kept: held-out
motion is that far from the set (the nearest pose gives 3.8 cm at the wrist, median), and a pose far
beyond it measures the refinement's reach, not the face.
"""

from __future__ import annotations

import numpy as np

from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER, JointLimits, arm_from_directions, forward_kinematics

__all__ = ["hand_on_face_poses"]

REST = np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0, 0.2, 0.2])


def _candidate(body: BodyModel, base: np.ndarray, s: int, rng, limits: JointLimits):
    """One IK pose with arm ``s``'s hand on the face, or None where the draw gives no natural arm."""
    sign = 1.0 if s == 0 else -1.0  # +X is the subject's left
    centre = np.array(body.head_centre)
    semi = np.array([body.head_width, body.head_height, body.head_depth]) / 2
    theta = rng.uniform(-0.5, 1.3)  # from across the front (negative) to the arm's own side
    elev = rng.uniform(-0.7, 0.35)  # mostly below the eyes
    normal = np.array([sign * np.sin(theta) * np.cos(elev), np.sin(elev), np.cos(theta) * np.cos(elev)])
    point = centre + semi * normal
    g = normal / semi**2
    g /= np.linalg.norm(g)  # the surface's normal there
    reach = body.forearm_length + (body.hand_length if rng.random() < 0.4 else body.hand_length / 2)
    shoulder = np.array(body.shoulder_position("left" if s == 0 else "right"))
    target = point + g * body.hand_radius - shoulder  # the hand's touching point, from the shoulder
    dist = np.linalg.norm(target)
    # the forearm's direction d: |target - reach d| = upper arm, a cone about the target's direction
    c = (dist**2 + reach**2 - body.upper_arm_length**2) / (2 * reach * dist)
    if abs(c) > 1:
        return None
    axis = target / dist
    p1 = np.cross(axis, [0.0, 0.0, 1.0])
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(axis, p1)
    phi = rng.uniform(0, 2 * np.pi)
    d = c * axis + np.sqrt(1 - c * c) * (np.cos(phi) * p1 + np.sin(phi) * p2)
    elbow = shoulder + target - d * reach
    if abs(d @ g) > 0.45 or d[1] < 0.15:  # along the face, and the hand pointing up
        return None
    if elbow[1] > shoulder[1] - 0.04 or elbow[2] < 0.04 or sign * (elbow[0] - shoulder[0]) < -0.12:
        return None
    q, flex = arm_from_directions(((elbow - shoulder) / body.upper_arm_length)[None], d[None])
    pose = base.copy()
    pose[SHOULDER[s]] = q[0]
    pose[ELBOW[s]] = flex[0]
    if not limits.contains(pose[None])[0]:
        return None
    j = forward_kinematics(body, pose[None])[0, s]
    fore = j[1] + np.linspace(0, 1, 12)[:, None] * (j[2] - j[1])
    if (np.linalg.norm((fore - centre) / semi, axis=1) < 1.05).any():  # the forearm passes the head
        return None
    return pose


def hand_on_face_poses(
    body: BodyModel, count: int, *, seed: int = 0, base=None, library_poses=None, floor_cm: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` poses (N, 10) with one hand on the face, and which arm (N,) each (0 left, 1 right).
    ``base`` (M, 10): the other arm's poses, drawn in turn (default: both hanging a little bent);
    ``library_poses`` (K, 10): the pose set the kept poses lie within ``floor_cm`` of (elbow and wrist,
    in 3D; default: no such check). Fewer are returned where the draws run out."""
    rng = np.random.default_rng(seed)
    limits = JointLimits()
    bases = np.atleast_2d(REST if base is None else np.asarray(base, dtype=np.float64))
    lib = None if library_poses is None else forward_kinematics(body, np.asarray(library_poses))[:, :, 1:3]
    out, sides = [], []
    for _ in range(400 * max(count, 1)):
        if len(out) >= count:
            break
        s = int(rng.integers(2))
        pose = _candidate(body, bases[len(out) % len(bases)], s, rng, limits)
        if pose is None:
            continue
        if lib is not None:
            j = forward_kinematics(body, pose[None])[0, s, 1:3]
            if np.linalg.norm(lib[:, s] - j, axis=-1).max(axis=1).min() * 100 > floor_cm:
                continue
        out.append(pose)
        sides.append(s)
    return np.array(out).reshape(-1, 10), np.array(sides, dtype=np.int64)
