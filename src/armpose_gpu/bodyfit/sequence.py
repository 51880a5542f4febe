"""The guided sequence a subject moves through for :func:`~armpose_gpu.bodyfit.fit_body`.

About 5 s at 30 frames/s, facing the camera: arms hanging, raised sideways
to a T-pose, forearms up ("goalposts"), back to the T-pose, arms forward,
elbows bent with the hands toward the shoulders, arms up, arms down again.
Each movement shows the fit something it needs: the T-pose shows the arm's
whole length flat to the camera, bent elbows split it into upper arm and
forearm, and straight arms held down, sideways and up put the shoulder
where their lines meet. docs/body-fit.md shows the poses; the benchmark
(tools/bench_body_fit.py) and the tests render it.
"""

from __future__ import annotations

import numpy as np

from ..model.pose import POSE_WIDTH, SHOULDER, arm_from_directions, mirror_poses

__all__ = ["GUIDED_STEPS", "guided_sequence"]

# (name, upper-arm direction, forearm direction) of the subject's left arm, torso frame (+X to the
# subject's left, +Y up, +Z toward the camera); the right arm is the mirror image
GUIDED_STEPS = (
    ("arms down", (0.25, -1.0, 0.05), (0.25, -1.0, 0.07)),
    ("T-pose", (1.0, 0.0, 0.05), (1.0, 0.02, 0.08)),
    ("forearms up", (1.0, 0.05, 0.05), (0.05, 1.0, 0.1)),
    ("T-pose", (1.0, 0.0, 0.05), (1.0, 0.02, 0.08)),
    ("arms forward", (0.3, -0.1, 1.0), (0.3, -0.05, 1.0)),
    ("elbows bent", (0.45, -1.0, 0.3), (-0.15, 1.0, 0.35)),
    ("arms up", (0.55, 1.0, 0.1), (0.53, 1.0, 0.12)),
    ("arms down", (0.25, -1.0, 0.05), (0.25, -1.0, 0.07)),
)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def guided_sequence(seconds: float = 5.0, fps: float = 30.0, *, hold: float = 0.4, lag: float = 0.1) -> np.ndarray:
    """(N, 10) poses of the guided sequence: ``GUIDED_STEPS`` in turn, each held ``hold`` of a step's
    time, the moves between them eased; the right arm follows the left's mirror image ``lag`` of a
    step later (people do not move both arms alike), so that the frames differ more.
    """
    n = max(2, int(round(seconds * fps)))
    steps = len(GUIDED_STEPS) - 1
    t = np.linspace(0.0, steps, n)
    ups = _unit(np.array([s[1] for s in GUIDED_STEPS]))
    fores = _unit(np.array([s[2] for s in GUIDED_STEPS]))

    def arm(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.floor(times).astype(int), 0, steps - 1)
        f = np.clip(times - k, 0.0, 1.0)
        f = np.clip((f - hold) / (1.0 - hold), 0.0, 1.0)
        f = 0.5 - 0.5 * np.cos(np.pi * f)  # eased
        u = _unit(ups[k] * (1 - f)[:, None] + ups[k + 1] * f[:, None])
        v = _unit(fores[k] * (1 - f)[:, None] + fores[k + 1] * f[:, None])
        return u, v

    def left_arm(times: np.ndarray) -> np.ndarray:
        """Poses whose left arm moves through the steps at ``times``; straight arms keep the previous
        frame's twist (the forearm's bend side). The right arm rests (identity)."""
        poses = np.zeros((n, POSE_WIDTH))
        poses[:, 4] = 1.0
        u, v = arm(times)
        hint = None
        for i in range(n):
            q, flex = arm_from_directions(u[i : i + 1], v[i : i + 1], twist_hint=hint, straight_tol=1e-3)
            poses[i, SHOULDER[0]] = q[0]
            poses[i, 8] = flex[0]
            hint = q
        return poses

    out = left_arm(t)
    # the right arm: the left's motion mirrored, a little later
    lagged = left_arm(np.clip(t - lag, 0.0, steps))
    mirrored = mirror_poses(lagged)
    out[:, SHOULDER[1]] = mirrored[:, SHOULDER[1]]
    out[:, 9] = mirrored[:, 9]
    return out
