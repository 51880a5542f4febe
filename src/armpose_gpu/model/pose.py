"""8-DOF arm poses, joint limits and forward kinematics (DESIGN.md, Body model).

A pose is two shoulder rotations (unit quaternions w, x, y, z, rotating the
rest direction of the upper arm, hanging straight down along -Y, in the torso
frame) and two elbow flexions (radians, 0 = straight, positive flexes the
forearm toward the front of the upper arm).

Many poses are handled as one ``(N, 10)`` float array, the *pose array*::

    [lw, lx, ly, lz,  rw, rx, ry, rz,  left_elbow, right_elbow]

In the upper arm's own frame (the torso frame rotated by the shoulder
quaternion) the forearm points along ``(0, -cos(flex), sin(flex))``: the
elbow's flexion axis is the arm's local X, for both arms, so that identity
shoulders and 90 degrees of flexion point both forearms to +Z. The hand
continues the forearm (the model has no wrist joint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_array
from . import quaternion as quat
from .body import BodyModel, side_sign

__all__ = [
    "Pose",
    "JointLimits",
    "SIDES",
    "JOINTS",
    "REST_DIRECTION",
    "POSE_WIDTH",
    "SHOULDER",
    "ELBOW",
    "ARM",
    "arm_mask",
    "as_pose_array",
    "forward_kinematics",
    "mirror_poses",
    "swing_twist",
    "shoulder_angles",
    "arm_from_directions",
]

SIDES = ("left", "right")
JOINTS = ("shoulder", "elbow", "wrist", "hand_tip")
REST_DIRECTION = np.array([0.0, -1.0, 0.0])

# -- the pose array's layout: the one place its columns are spelled out ----------------------------
POSE_WIDTH = 10
SHOULDER = (slice(0, 4), slice(4, 8))  # SHOULDER[side]: that arm's shoulder quaternion (w, x, y, z)
ELBOW = (8, 9)  # ELBOW[side]: that arm's elbow flexion (radians)
ARM = (np.array([0, 1, 2, 3, 8]), np.array([4, 5, 6, 7, 9]))  # ARM[side]: all of one arm's columns


def arm_mask(left: bool, right: bool) -> np.ndarray:
    """(10,) bool: True on the columns of the arms that are selected (for ``np.where``)."""
    mask = np.zeros(POSE_WIDTH, dtype=bool)
    mask[ARM[0]] = bool(left)
    mask[ARM[1]] = bool(right)
    return mask


@dataclass(frozen=True)
class Pose:
    """One 8-DOF pose of both arms."""

    left_shoulder: np.ndarray
    right_shoulder: np.ndarray
    left_elbow: float
    right_elbow: float

    def __post_init__(self) -> None:
        for name in ("left_shoulder", "right_shoulder"):
            q = as_array(getattr(self, name), f"Pose.{name}", (4,))
            n = np.linalg.norm(q)
            if n < 1e-6:
                raise ValueError(f"Pose.{name} must be a unit quaternion (w, x, y, z), got {q}")
            object.__setattr__(self, name, q / n)
        for name in ("left_elbow", "right_elbow"):
            v = as_array(getattr(self, name), f"Pose.{name}", ())
            object.__setattr__(self, name, float(v))

    @classmethod
    def rest(cls) -> Pose:
        """Both arms hanging straight down."""
        return cls(np.array([1.0, 0, 0, 0]), np.array([1.0, 0, 0, 0]), 0.0, 0.0)

    def to_array(self) -> np.ndarray:
        """The pose as a (10,) pose-array row."""
        return np.concatenate([self.left_shoulder, self.right_shoulder, [self.left_elbow, self.right_elbow]])

    @classmethod
    def from_array(cls, row) -> Pose:
        row = as_array(row, "pose row", (POSE_WIDTH,))
        return cls(row[SHOULDER[0]], row[SHOULDER[1]], row[ELBOW[0]], row[ELBOW[1]])

    def shoulder(self, side: str) -> np.ndarray:
        return self.left_shoulder if side_sign(side) > 0 else self.right_shoulder

    def elbow(self, side: str) -> float:
        return self.left_elbow if side_sign(side) > 0 else self.right_elbow


def as_pose_array(poses) -> np.ndarray:
    """Poses as an ``(N, 10)`` float64 array with unit quaternions.

    Accepts a :class:`Pose`, a sequence of them, a (10,) row or an (N, 10) array.
    """
    if isinstance(poses, Pose):
        return poses.to_array()[None]
    if isinstance(poses, (list, tuple)) and poses and isinstance(poses[0], Pose):
        return np.stack([p.to_array() for p in poses])
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    arr = as_array(arr, "poses", (None, POSE_WIDTH))
    out = arr.copy()
    q = out[:, :8].reshape(len(out), 2, 4)  # a view: both shoulders normalised in place
    n = np.sqrt(np.einsum("nsk,nsk->ns", q, q))[..., None]
    if np.any(n < 1e-6):
        raise ValueError("poses contain a zero shoulder quaternion; each must be a unit (w, x, y, z)")
    # rows already unit to the last bits are left as they are: dividing again would move those bits,
    # and a pose that passes through here twice must stay the same pose (link_visibility's memo keys
    # on its bytes)
    q /= np.where(np.abs(n - 1.0) <= UNIT_TOLERANCE, 1.0, n)
    return out


UNIT_TOLERANCE = 4 * np.finfo(np.float64).eps  # |norm - 1| of a quaternion as_pose_array leaves unchanged


@dataclass(frozen=True, kw_only=True)
class JointLimits:
    """Anatomical limits of the 8-DOF model, in radians.

    The shoulder is limited by its swing-twist decomposition about the rest
    axis (-Y): ``twist`` is the rotation about the upper arm's own axis. The
    swing (where the upper arm points) is free. Swing-twist is singular with
    the arm straight up, so the twist is only limited while the swing is below
    ``twist_swing_max``.
    """

    elbow_min: float = np.radians(-5.0)
    elbow_max: float = np.radians(160.0)
    twist_min: float = np.radians(-135.0)
    twist_max: float = np.radians(135.0)
    twist_swing_max: float = np.radians(135.0)

    def contains(self, poses) -> np.ndarray:
        """(N,) bool: which poses are inside the limits."""
        p = as_pose_array(poses)
        ok = np.ones(len(p), dtype=bool)
        for s in (0, 1):
            ok &= (p[:, ELBOW[s]] >= self.elbow_min) & (p[:, ELBOW[s]] <= self.elbow_max)
            swing, twist = swing_twist(p[:, SHOULDER[s]])
            ok &= (swing >= self.twist_swing_max) | ((twist >= self.twist_min) & (twist <= self.twist_max))
        return ok

    def clip(self, poses) -> np.ndarray:
        """Poses with the elbows clamped into the limits (shoulders unchanged)."""
        p = as_pose_array(poses)
        p[:, 8:10] = np.clip(p[:, 8:10], self.elbow_min, self.elbow_max)
        return p


def arm_from_directions(
    upper: np.ndarray, fore: np.ndarray, *, twist_hint: np.ndarray | None = None, straight_tol: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of forward kinematics for one arm: shoulder quaternions and elbow flexions.

    ``upper``, ``fore`` (N, 3): unit directions of the upper arm and the forearm
    (torso frame). Returns canonical quaternions (N, 4) that point the upper arm
    along ``upper`` with the forearm bending toward ``fore``, and flexions (N,).
    An arm is straight when the forearm leaves the upper arm's line by no more
    than ``straight_tol`` (the norm of its perpendicular part); its twist is
    then undetermined and is taken from ``twist_hint`` (N, 4) when given, or is
    the swing's alone (the shortest rotation from the rest direction).
    """
    u = np.asarray(upper, dtype=np.float64)
    f = np.asarray(fore, dtype=np.float64)
    cos = np.clip(np.sum(u * f, -1), -1.0, 1.0)
    flex = np.arccos(cos)
    perp = f - cos[:, None] * u
    pn = np.linalg.norm(perp, axis=-1)
    bent = pn > straight_tol
    if twist_hint is not None and not np.all(bent):
        # straight arms keep the hint's twist: its local +Z, made perpendicular to the upper arm
        hint_z = quat.rotate(np.asarray(twist_hint, dtype=np.float64)[~bent], np.array([0.0, 0.0, 1.0]))
        ub = u[~bent]
        perp[~bent] = hint_z - np.sum(hint_z * ub, -1)[:, None] * ub
        pn[~bent] = np.linalg.norm(perp[~bent], axis=-1)
        bent[:] = True
    q = quat.from_two_vectors(np.broadcast_to(REST_DIRECTION, u.shape), u)  # swing only (straight arm)
    if np.any(bent):
        w = perp[bent] / pn[bent, None]
        ub = u[bent]
        # columns: images of the arm's local X (flexion axis), Y (= -upper arm) and Z (forearm's bend side)
        m = np.stack([np.cross(-ub, w), -ub, w], axis=-1)
        q[bent] = quat.from_matrix(m)
    return quat.canonical(q), flex


def swing_twist(q: np.ndarray, axis: np.ndarray = REST_DIRECTION) -> tuple[np.ndarray, np.ndarray]:
    """Split rotations ``q`` (..., 4) into swing and twist about ``axis``.

    ``q = swing * twist``: the twist about ``axis`` is applied first. Returns the
    swing angle (0..pi) and the signed twist angle (-pi..pi), both in radians.
    """
    q = quat.canonical(q)
    axis = np.asarray(axis, dtype=np.float64)
    proj = np.sum(q[..., 1:] * axis, axis=-1)
    tw = np.stack([q[..., 0], proj], axis=-1)
    n = np.linalg.norm(tw, axis=-1)
    n = np.where(n > 1e-12, n, 1.0)
    twist = 2.0 * np.arctan2(proj / n, q[..., 0] / n)
    twist = (twist + np.pi) % (2 * np.pi) - np.pi
    direction = quat.rotate(q, axis)
    swing = np.arccos(np.clip(np.sum(direction * axis, axis=-1), -1.0, 1.0))
    return swing, twist


def shoulder_angles(poses) -> np.ndarray:
    """Each arm's shoulder as three angles a person reads, in degrees: ``(N, 2, 3)``, pose, side
    (``SIDES``), (elevation, azimuth, twist).

    * **elevation**: the upper arm's angle from hanging straight down (0 hanging, 90 level, 180 up);
    * **azimuth**: its direction seen from above, from straight out to the side (0) toward the front
      (+90; behind the body is negative), each arm toward its own side (the right arm mirrored);
    * **twist**: the rotation about the upper arm that the swing from hanging leaves (``swing_twist``),
      positive counter-clockwise seen from the hand, the right arm mirrored.

    The azimuth is undefined while the arm hangs or points up (elevation near 0 or 180): NaN within
    a degree of those; rows of an arm that is not there (NaN) stay NaN.
    """
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    if p.ndim != 2 or p.shape[1] != POSE_WIDTH:
        raise ValueError(f"poses must have shape (N, {POSE_WIDTH}), got {np.shape(poses)}")
    out = np.full((len(p), 2, 3), np.nan)
    # the right arm's quaternion mirrored through X = 0 (as mirror_poses): the left arm's angles
    for s, q in enumerate((p[:, 0:4], p[:, 4:8] * np.array([1.0, 1.0, -1.0, -1.0]))):
        ok = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5)
        if not ok.any():
            continue
        qn = q[ok] / np.linalg.norm(q[ok], axis=1, keepdims=True)
        swing, twist = swing_twist(qn)
        upper = quat.rotate(qn, REST_DIRECTION)
        azimuth = np.degrees(np.arctan2(upper[:, 2], upper[:, 0]))
        elevation = np.degrees(swing)
        azimuth = np.where((elevation > 1.0) & (elevation < 179.0), azimuth, np.nan)
        out[ok, s] = np.stack([elevation, azimuth, np.degrees(twist)], axis=1)
    return out


def forward_kinematics(body: BodyModel, poses) -> np.ndarray:
    """World joint positions of many poses.

    Returns an array ``(N, 2, 4, 3)``: pose, side (``SIDES``: left, right),
    joint (``JOINTS``: shoulder, elbow, wrist, hand_tip), xyz in metres.

    Both arms at once, from the two columns of each shoulder's rotation that the arm uses: the
    upper arm lies along R (0, -1, 0) (``REST_DIRECTION``) and the forearm along
    R (0, -cos e, sin e). A frame asks this for one or a few poses at a time, many times, where
    the count of NumPy calls is the cost (about 1 us each): 3.5x fewer than a rotation matrix
    per side.
    """
    p = as_pose_array(poses)
    n = len(p)
    q = p[:, :8].reshape(n, 2, 4)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]  # (N, 2)
    ry = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=-1)  # R (0, 1, 0)
    rz = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)  # R (0, 0, 1)
    flex = p[:, 8:10, None]
    out = np.empty((n, 2, 4, 3))
    out[:, :, 0] = _shoulders(body)
    out[:, :, 1] = out[:, :, 0] - body.upper_arm_length * ry
    fore = np.sin(flex) * rz - np.cos(flex) * ry
    out[:, :, 2] = out[:, :, 1] + body.forearm_length * fore
    out[:, :, 3] = out[:, :, 2] + body.hand_length * fore
    return out


def _shoulders(body: BodyModel) -> np.ndarray:
    """(2, 3) the shoulder joints of ``body`` in SIDES' order."""
    return np.array([body.shoulder_position(side) for side in SIDES])


def mirror_poses(poses) -> np.ndarray:
    """Reflect poses through the body's mid-plane (X = 0): left becomes right.

    Reflection ``diag(-1, 1, 1)`` conjugating a rotation maps the quaternion
    (w, x, y, z) to (w, x, -y, -z); the elbow flexions swap sides.
    """
    p = as_pose_array(poses)
    flip = np.array([1.0, 1.0, -1.0, -1.0])
    out = np.empty_like(p)
    out[:, 0:4] = p[:, 4:8] * flip
    out[:, 4:8] = p[:, 0:4] * flip
    out[:, 8] = p[:, 9]
    out[:, 9] = p[:, 8]
    return out
