"""Accuracy of estimates against ground truth (used by tools/bench_accuracy.py, the demo and tests)."""

from __future__ import annotations

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER, forward_kinematics
from ..poses.poseset import pose_features

__all__ = ["ArmErrors", "arm_errors", "summarise", "pose_set_floor"]


class ArmErrors:
    """Per-frame errors of one arm (NaN where not found)."""

    def __init__(self) -> None:
        self.found: list[bool] = []
        self.elbow2d: list[float] = []
        self.wrist2d: list[float] = []
        self.elbow3d: list[float] = []
        self.wrist3d: list[float] = []
        self.elbow_angle: list[float] = []


def arm_errors(
    errors: list[ArmErrors],
    truth_pose: np.ndarray,
    est_pose: np.ndarray,
    body: BodyModel,
    camera: Camera,
    visible: tuple[bool, bool] = (True, True),
) -> None:
    """Append the errors of an estimate (10,) (NaN arms: not found) against the truth (10,)."""
    jt = forward_kinematics(body, truth_pose)[0]
    pt = camera.project(jt)
    ok = ~np.isnan(est_pose)
    for s in range(2):
        if not visible[s]:
            continue
        e = errors[s]
        found = bool(ok[SHOULDER[s].start] and ok[ELBOW[s]])
        e.found.append(found)
        if not found:
            for lst in (e.elbow2d, e.wrist2d, e.elbow3d, e.wrist3d, e.elbow_angle):
                lst.append(np.nan)
            continue
        filled = np.where(np.isnan(est_pose), truth_pose, est_pose)  # the other arm may be missing
        je = forward_kinematics(body, filled)[0]
        pe = camera.project(je)
        e.elbow2d.append(float(np.linalg.norm(pe[s, 1] - pt[s, 1])))
        e.wrist2d.append(float(np.linalg.norm(pe[s, 2] - pt[s, 2])))
        e.elbow3d.append(float(np.linalg.norm(je[s, 1] - jt[s, 1]) * 100))
        e.wrist3d.append(float(np.linalg.norm(je[s, 2] - jt[s, 2]) * 100))
        e.elbow_angle.append(float(np.degrees(abs(est_pose[ELBOW[s]] - truth_pose[ELBOW[s]]))))


def summarise(e: ArmErrors) -> dict:
    def stats(v):
        v = np.asarray(v, dtype=np.float64)
        v = v[~np.isnan(v)]
        if len(v) == 0:
            return {"median": None, "p90": None}
        return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}

    return {
        "frames": len(e.found),
        "found_rate": float(np.mean(e.found)) if e.found else 0.0,
        "elbow_2d_px": stats(e.elbow2d),
        "wrist_2d_px": stats(e.wrist2d),
        "elbow_3d_cm": stats(e.elbow3d),
        "wrist_3d_cm": stats(e.wrist3d),
        "elbow_angle_deg": stats(e.elbow_angle),
    }


def pose_set_floor(library_poses: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per truth pose, the library pose nearest to it, arm by arm (N, 10): the best any template can do."""
    lib = pose_features(library_poses).reshape(-1, 2, 6)
    tru = pose_features(truth).reshape(-1, 2, 6)
    out = np.empty_like(np.asarray(truth, dtype=np.float64))
    for s in range(2):
        d = np.linalg.norm(tru[:, None, s] - lib[None, :, s], axis=-1)
        k = np.argmin(d, axis=1)
        out[:, SHOULDER[s]] = library_poses[k, SHOULDER[s]]
        out[:, ELBOW[s]] = library_poses[k, ELBOW[s]]
    return out
