"""Poses where an arm touches the body, by inverse kinematics, for the accuracy benchmark's contact
stretches and the tests (issue 16): a hand on the face, a hand on the other shoulder, a forearm across
the torso, both arms crossed in front of it.

The held-out motion capture has few of them (19 frames of one salsa clip come within 3 cm of the
head), so they are made: a point to touch is drawn on the body (the head ellipsoid's front or own
side, mostly below the eyes; the front of the other shoulder; the front of the torso across the
midline), the hand or the wrist laid on it, and the elbow put on the circle of points that reach it
(:func:`_elbow_for`); draws whose arm is not natural (the elbow above the shoulder or behind the
body, the forearm through the head, a limb through the torso, beyond the joint limits) are dropped.
The other arm comes from ``base``. Of these, only poses whose elbow and wrist lie within ``floor_cm``
of some pose of the pose set are kept: held-out motion is that far from the set (the nearest pose
gives 3.8 cm at the wrist, median), and a pose far beyond it measures the refinement's reach, not
the contact.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER, JointLimits, arm_from_directions, forward_kinematics
from ..model.solids import static_solids

__all__ = [
    "hand_on_face_poses",
    "hand_on_shoulder_poses",
    "forearm_across_poses",
    "crossed_arms_poses",
    "forearm_gap",
    "segment_distance",
]

REST = np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0, 0.2, 0.2])


def _shoulder(body: BodyModel, s: int) -> np.ndarray:
    return np.array(body.shoulder_position("left" if s == 0 else "right"))


def _elbow_for(body: BodyModel, s: int, point: np.ndarray, reach: float, rng):
    """Arm ``s`` reaching ``point`` (world) ``reach`` along its forearm from the elbow: the forearm's
    direction d and the elbow, drawn on the circle of elbows that do (|point - reach d - shoulder| is the
    upper arm's length); None where no elbow does."""
    shoulder = _shoulder(body, s)
    target = point - shoulder
    dist = np.linalg.norm(target)
    c = (dist**2 + reach**2 - body.upper_arm_length**2) / (2 * reach * dist)
    if abs(c) > 1:
        return None
    axis = target / dist
    p1 = np.cross(axis, [0.0, 0.0, 1.0])
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(axis, p1)
    phi = rng.uniform(0, 2 * np.pi)
    d = c * axis + np.sqrt(1 - c * c) * (np.cos(phi) * p1 + np.sin(phi) * p2)
    return d, shoulder + target - d * reach


def _posed(body: BodyModel, base: np.ndarray, s: int, d: np.ndarray, elbow: np.ndarray, limits: JointLimits):
    """``base`` with arm ``s`` along (elbow, forearm direction d), or None beyond the joint limits."""
    q, flex = arm_from_directions(((elbow - _shoulder(body, s)) / body.upper_arm_length)[None], d[None])
    pose = base.copy()
    pose[SHOULDER[s]] = q[0]
    pose[ELBOW[s]] = flex[0]
    return pose if limits.contains(pose[None])[0] else None


def _through_head(body: BodyModel, pose: np.ndarray, s: int) -> bool:
    """Does arm ``s``'s forearm pass through the head?"""
    centre = np.array(body.head_centre)
    semi = np.array([body.head_width, body.head_height, body.head_depth]) / 2
    j = forward_kinematics(body, pose[None])[0, s]
    fore = j[1] + np.linspace(0, 1, 12)[:, None] * (j[2] - j[1])
    return bool((np.linalg.norm((fore - centre) / semi, axis=1) < 1.05).any())


def _through_torso(body: BodyModel, pose: np.ndarray, s: int) -> bool:
    """Does arm ``s`` pass through the torso: an axis point of its forearm or hand, or of its upper arm
    past the shoulder's end (a third of the way to the elbow), inside the torso box grown by half the
    link's radius?"""
    solids = static_solids(body)
    j = forward_kinematics(body, pose[None])[0, s]
    t = np.linspace(0.0, 1.0, 16)[:, None]
    links = [
        (j[0] + (0.35 + 0.65 * t) * (j[1] - j[0]), body.upper_arm_radius),
        (j[1] + t * (j[2] - j[1]), body.forearm_radius),
        (j[2] + t * (j[3] - j[2]), body.hand_radius),
    ]
    for pts, r in links:
        lo, hi = solids.box_min - r / 2, solids.box_max + r / 2
        if np.all((pts > lo) & (pts < hi), axis=1).any():
            return True
    return False


def _on_face(body: BodyModel, base: np.ndarray, s: int, rng, limits: JointLimits):
    """One pose with arm ``s``'s hand on the face, or None where the draw gives no natural arm."""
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
    got = _elbow_for(body, s, point + g * body.hand_radius, reach, rng)  # the hand's touching point
    if got is None:
        return None
    d, elbow = got
    shoulder = _shoulder(body, s)
    if abs(d @ g) > 0.45 or d[1] < 0.15:  # along the face, and the hand pointing up
        return None
    if elbow[1] > shoulder[1] - 0.04 or elbow[2] < 0.04 or sign * (elbow[0] - shoulder[0]) < -0.12:
        return None
    pose = _posed(body, base, s, d, elbow, limits)
    return None if pose is None or _through_head(body, pose, s) else pose


def _on_shoulder(body: BodyModel, base: np.ndarray, s: int, rng, limits: JointLimits):
    """One pose with arm ``s``'s hand on the front of the other shoulder, or None."""
    sign = 1.0 if s == 0 else -1.0
    front = static_solids(body).box_max[2]
    point = np.array(
        [-sign * rng.uniform(0.5, 1.1) * body.shoulder_width / 2, rng.uniform(-0.06, 0.06), rng.uniform(-0.04, 0.01)]
    )
    point[1] += body.shoulder_height
    point[2] += front + body.hand_radius
    reach = body.forearm_length + (body.hand_length if rng.random() < 0.4 else body.hand_length / 2)
    got = _elbow_for(body, s, point, reach, rng)
    if got is None:
        return None
    d, elbow = got
    shoulder = _shoulder(body, s)
    if elbow[1] > shoulder[1] - 0.04 or elbow[2] < 0.06 or d[1] < 0.1 or -sign * d[0] < 0.2:
        return None  # the elbow low and in front, the forearm rising across the chest
    pose = _posed(body, base, s, d, elbow, limits)
    return None if pose is None or _through_head(body, pose, s) or _through_torso(body, pose, s) else pose


def _across(body: BodyModel, base: np.ndarray, s: int, rng, limits: JointLimits, height=None, depth: float = 0.0):
    """One pose with arm ``s``'s forearm across the front of the torso, roughly level, the wrist at or
    past the midline (``height``: the wrist's, drawn where None; ``depth``: added in front), or None."""
    sign = 1.0 if s == 0 else -1.0
    solids = static_solids(body)
    y = rng.uniform(0.0, 0.7) * body.shoulder_height if height is None else height
    point = np.array([-sign * rng.uniform(-0.02, 0.12), y, solids.box_max[2] + body.forearm_radius + depth])
    point[2] += rng.uniform(0.0, 0.05)
    got = _elbow_for(body, s, point, body.forearm_length, rng)  # the wrist's point
    if got is None:
        return None
    d, elbow = got
    shoulder = _shoulder(body, s)
    if abs(d[1]) > 0.35 or -sign * d[0] < 0.7 or elbow[2] < 0.04 or elbow[1] > shoulder[1] - 0.1:
        return None  # level, across, the elbow in front and below the shoulder
    pose = _posed(body, base, s, d, elbow, limits)
    return None if pose is None or _through_torso(body, pose, s) else pose


def _crossed(body: BodyModel, base: np.ndarray, s: int, rng, limits: JointLimits):
    """Both forearms across the torso (arms folded or crossed), arm ``s``'s wrist a forearm's width in
    front of the other's; or None, also where the forearms would pass through each other."""
    lo = rng.uniform(0.05, 0.55) * body.shoulder_height
    gap = rng.uniform(0.0, 0.15)
    behind = _across(body, base, 1 - s, rng, limits, height=lo + gap if rng.random() < 0.5 else lo)
    if behind is None:
        return None
    other_wrist = forward_kinematics(body, behind[None])[0, 1 - s, 2]
    height = lo if other_wrist[1] > lo + gap / 2 else lo + gap
    pose = _across(body, behind, s, rng, limits, height=height, depth=2 * body.forearm_radius + 0.01)
    if pose is None or forearm_gap(body, pose) < 0:
        return None  # the forearms pass through each other
    return pose


def forearm_gap(body: BodyModel, pose: np.ndarray) -> float:
    """The least distance (m) between the surfaces of the two forearms and hands of ``pose`` (10,) (their
    axes, elbow to hand tip, less both forearm radii): below 0 where they pass through each other."""
    j = forward_kinematics(body, pose[None])[0]
    return segment_distance(j[0, 1], j[0, 3], j[1, 1], j[1, 3]) - 2 * body.forearm_radius


def segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """The least distance between the segments a0-a1 and b0-b1 (3D): the closest points' parameters
    clamped to the segments (each in turn given the other's)."""
    u, v, w = a1 - a0, b1 - b0, a0 - b0
    a, b, c, d, e = u @ u, u @ v, v @ v, u @ w, v @ w
    den = a * c - b * b
    s = np.clip((b * e - c * d) / den, 0.0, 1.0) if den > 1e-12 else 0.0
    t = np.clip((b * s + e) / c, 0.0, 1.0) if c > 1e-12 else 0.0
    s = np.clip((b * t - d) / a, 0.0, 1.0) if a > 1e-12 else 0.0
    return float(np.linalg.norm(a0 + s * u - (b0 + t * v)))


def _draw(
    make: Callable,
    body: BodyModel,
    count: int,
    seed: int,
    base,
    library_poses,
    floor_cm: float,
    *,
    both: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` poses of ``make`` (body, base, arm, rng, limits) -> pose or None, each arm drawn at
    random, the bases in turn; kept where the arm lies within ``floor_cm`` of the pose set (``both``:
    where ``make`` moves both arms, both arms, with more draws a pose)."""
    rng = np.random.default_rng(seed)
    limits = JointLimits()
    bases = np.atleast_2d(REST if base is None else np.asarray(base, dtype=np.float64))
    lib = None if library_poses is None else forward_kinematics(body, np.asarray(library_poses))[:, :, 1:3]
    out, sides = [], []
    for _ in range((6000 if both else 400) * max(count, 1)):  # crossed: two arms to draw, and to keep
        if len(out) >= count:
            break
        s = int(rng.integers(2))
        pose = make(body, bases[len(out) % len(bases)], s, rng, limits)
        if pose is None:
            continue
        if lib is not None:
            j = forward_kinematics(body, pose[None])[0, :, 1:3]
            far = [np.linalg.norm(lib[:, a] - j[a], axis=-1).max(axis=1).min() * 100 > floor_cm for a in (0, 1)]
            if far[s] or (both and far[1 - s]):
                continue
        out.append(pose)
        sides.append(s)
    return np.array(out).reshape(-1, 10), np.array(sides, dtype=np.int64)


def hand_on_face_poses(
    body: BodyModel, count: int, *, seed: int = 0, base=None, library_poses=None, floor_cm: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` poses (N, 10) with one hand on the face, and which arm (N,) each (0 left, 1 right).
    ``base`` (M, 10): the other arm's poses, drawn in turn (default: both hanging a little bent);
    ``library_poses`` (K, 10): the pose set the kept poses lie within ``floor_cm`` of (elbow and wrist,
    in 3D; default: no such check). Fewer are returned where the draws run out."""
    return _draw(_on_face, body, count, seed, base, library_poses, floor_cm)


def hand_on_shoulder_poses(
    body: BodyModel, count: int, *, seed: int = 0, base=None, library_poses=None, floor_cm: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`hand_on_face_poses`, with one hand on the front of the other shoulder, its forearm
    rising across the chest."""
    return _draw(_on_shoulder, body, count, seed, base, library_poses, floor_cm)


def forearm_across_poses(
    body: BodyModel, count: int, *, seed: int = 0, base=None, library_poses=None, floor_cm: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`hand_on_face_poses`, with one forearm across the front of the torso, roughly level,
    between the belly and the chest, its wrist at or past the midline."""
    return _draw(_across, body, count, seed, base, library_poses, floor_cm)


def crossed_arms_poses(
    body: BodyModel, count: int, *, seed: int = 0, library_poses=None, floor_cm: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """Both forearms across the torso, folded or crossed (the arm returned is the one in front where
    they cross); both arms lie within ``floor_cm`` of the pose set."""
    return _draw(_crossed, body, count, seed, None, library_poses, floor_cm, both=True)
