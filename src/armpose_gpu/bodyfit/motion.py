"""Which frames a body fit can use: enough motion (or a clear refusal), and the most diverse frames.

A one-view silhouette pins an arm's length only when the arm lies flat to
the camera, and splits it into upper arm and forearm only when the elbow is
bent; the shoulder lies where upper arms pointing different ways meet. So the
estimates (with the initial body) must hold, for some arm, a frame with it
raised toward shoulder height and straight, and one with the elbow well bent.
"""

from __future__ import annotations

import numpy as np

from ..model import quaternion as quat
from ..model.pose import ELBOW, REST_DIRECTION, SHOULDER

__all__ = ["check_motion", "diverse_frames", "arm_directions", "MIN_FRAMES", "RAISED_DEG", "STRAIGHT_DEG", "BENT_DEG"]

MIN_FRAMES = 8  # frames with an arm found alone in its region
RAISED_DEG = 60.0  # the upper arm at least this far from hanging down
STRAIGHT_DEG = 25.0  # ... with the elbow at most this bent
BENT_DEG = 50.0  # an elbow bent at least this far
SPREAD_DEG = 45.0  # the upper arm's directions differ by at least this

GUIDE = "move through the guided sequence of docs/body-fit.md (T-pose, forearms up, arms forward, elbows bent, arms up)"


def arm_directions(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2, 3) upper-arm and (N, 2, 3) forearm directions (torso frame) of poses (N, 10)."""
    p = np.asarray(poses, dtype=np.float64)
    up = np.stack([quat.rotate(p[:, SHOULDER[s]], REST_DIRECTION) for s in (0, 1)], axis=1)
    fore = []
    for s in (0, 1):
        flex = p[:, ELBOW[s]]
        local = np.stack([np.zeros(len(p)), -np.cos(flex), np.sin(flex)], axis=-1)
        fore.append(np.einsum("nij,nj->ni", quat.to_matrix(p[:, SHOULDER[s]]), local))
    return up, np.stack(fore, axis=1)


def check_motion(frames: list, total: int) -> None:
    """Raise ValueError, saying what is missing, unless ``frames`` (FitFrames: the frames where an arm
    was found alone) show enough motion to fit a body; ``total`` is how many frames were given."""
    if len(frames) < MIN_FRAMES:
        raise ValueError(
            f"only {len(frames)} of {total} frames show an arm apart from the body, and the fit needs at least "
            f"{MIN_FRAMES}: check the camera and the background (armpose-gpu run shows what is found), then "
            f"{GUIDE}"
        )
    poses = np.array([f.pose for f in frames])
    seen = np.array([f.sees.any(axis=0) for f in frames])  # (N, 2)
    up, _ = arm_directions(poses)
    elevation = np.degrees(np.arccos(np.clip(-up[..., 1], -1.0, 1.0)))  # 0: hanging down
    flex = np.degrees(poses[:, [ELBOW[0], ELBOW[1]]])
    missing = []
    if not np.any(seen & (elevation >= RAISED_DEG) & (flex <= STRAIGHT_DEG)):
        best = np.max(np.where(seen & (flex <= STRAIGHT_DEG), elevation, 0.0))
        missing.append(
            f"no frame with a straight arm raised to shoulder height (a T-pose; the highest straight arm was "
            f"{best:.0f} degrees from hanging, at least {RAISED_DEG:.0f} are needed)"
        )
    if not np.any(seen & (flex >= BENT_DEG)):
        missing.append(
            f"no frame with an elbow bent by {BENT_DEG:.0f} degrees or more (the most was "
            f"{np.max(np.where(seen, flex, 0.0)):.0f}): bend the elbows to about 90 degrees"
        )
    spread = 0.0
    for s in (0, 1):
        u = up[seen[:, s], s]
        if len(u) > 1:
            spread = max(spread, float(np.degrees(np.arccos(np.clip(np.min(u @ u.T), -1.0, 1.0)))))
    if spread < SPREAD_DEG:
        missing.append(
            f"the upper arms hardly changed direction ({spread:.0f} degrees, at least {SPREAD_DEG:.0f} are needed)"
        )
    if missing:
        raise ValueError("not enough motion to fit the body: " + "; ".join(missing) + f". Record again and {GUIDE}")


def diverse_frames(frames: list, count: int) -> list:
    """``count`` of ``frames`` spread farthest apart in the arms' directions (greedy farthest-point
    sampling from the frame with the most raised straight arm), in the sequence's order."""
    if len(frames) <= count:
        return list(frames)
    poses = np.array([f.pose for f in frames])
    seen = np.array([f.sees.any(axis=0) for f in frames]).astype(np.float64)  # (N, 2)
    up, fore = arm_directions(poses)
    feat = np.concatenate(
        [(up * seen[..., None]).reshape(len(frames), -1), (fore * seen[..., None]).reshape(len(frames), -1)], axis=1
    )
    flex = poses[:, [ELBOW[0], ELBOW[1]]]
    reach = np.sum(seen * (1.0 + up[..., 1]) * np.cos(flex), axis=1)  # raised and straight
    chosen = [int(np.argmax(reach))]
    dist = np.linalg.norm(feat - feat[chosen[0]], axis=1)
    while len(chosen) < count:
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(feat - feat[k], axis=1))
    return [frames[k] for k in sorted(chosen)]
