"""What a frame's matching returns (DESIGN.md): an :class:`ArmResult` per arm in a :class:`FrameResult`,
made by :func:`frame_result` from the matcher's :class:`Estimate`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ELBOW, JOINTS, SHOULDER, forward_kinematics

__all__ = ["ArmResult", "FrameResult", "Estimate", "frame_result", "SIDE_NAMES"]

SIDE_NAMES = ("left", "right")


@dataclass
class ArmResult:
    """One arm's estimate. Pose fields are None when ``found`` is False."""

    side: str
    found: bool  # an estimate is given (status "found", or "merged" with the face: a best effort)
    status: str  # found, missing, merged
    shoulder_quat: np.ndarray | None = None  # (4,) w, x, y, z
    elbow_angle: float | None = None  # radians
    joints3d: dict = field(default_factory=dict)  # name -> (3,) world metres
    joints2d: dict = field(default_factory=dict)  # name -> (2,) pixels of the input frame
    score: float | None = None  # eq.(2) of the final pose (with the refinement's model image)
    template_score: float | None = None  # eq.(2) of the first estimate
    source: str | None = None  # "template" or "tracking"
    candidates: int = 0
    iterations: int = 0

    def to_dict(self) -> dict:
        return {
            "side": self.side,
            "found": self.found,
            "status": self.status,
            "shoulder_quat": None if self.shoulder_quat is None else [float(v) for v in self.shoulder_quat],
            "elbow_angle": None if self.elbow_angle is None else float(self.elbow_angle),
            "joints3d": {k: [float(x) for x in v] for k, v in self.joints3d.items()},
            "joints2d": {k: [float(x) for x in v] for k, v in self.joints2d.items()},
            "score": None if self.score is None else float(self.score),
            "template_score": None if self.template_score is None else float(self.template_score),
            "source": self.source,
            "candidates": int(self.candidates),
            "iterations": int(self.iterations),
        }


@dataclass
class FrameResult:
    """Both arms of one frame and the time each stage took (milliseconds)."""

    left: ArmResult
    right: ArmResult
    timings: dict
    frame_index: int = 0

    @property
    def arms(self) -> tuple[ArmResult, ArmResult]:
        return (self.left, self.right)

    def pose_array(self) -> np.ndarray:
        """(10,) pose row of the estimate; NaN for an arm that was not found."""
        row = np.full(10, np.nan)
        for s, a in enumerate(self.arms):
            if a.found:
                row[SHOULDER[s]] = a.shoulder_quat
                row[ELBOW[s]] = a.elbow_angle
        return row

    def to_dict(self) -> dict:
        return {
            "frame": self.frame_index,
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "timings": {k: float(v) for k, v in self.timings.items()},
        }


@dataclass
class Estimate:
    """What the matcher found for both arms of a frame (tracking, template search, refinement)."""

    pose: np.ndarray  # (10,)
    scores: np.ndarray  # (2,) the final pose's score per arm
    template_scores: list
    source: list  # per arm "template", "tracking" or None
    counts: list  # candidates searched per arm
    iterations: np.ndarray  # refinement iterations per arm
    timings: dict  # tracking_ms, match_ms, refine_ms
    total_ms: float


def frame_result(est: Estimate, inputs, body: BodyModel, camera: Camera) -> FrameResult:
    """The :class:`FrameResult` of ``est`` for the arm inputs ``inputs`` (their status): the joints
    in world metres and in pixels of the frame as given (``camera``, with its lens); no timings."""
    pose, scores, template_scores, source, counts, iterations = (
        est.pose,
        est.scores,
        est.template_scores,
        est.source,
        est.counts,
        est.iterations,
    )
    joints = forward_kinematics(body, pose)[0]
    px = camera.project(joints, distort=True)  # pixels of the frame as given
    arms = []
    for s, name in enumerate(SIDE_NAMES):
        a = inputs[s]
        if not a.usable:
            arms.append(ArmResult(side=name, found=False, status=a.status.value, candidates=counts[s]))
            continue
        arms.append(
            ArmResult(
                side=name,
                found=True,
                status=a.status.value,
                shoulder_quat=pose[SHOULDER[s]].copy(),
                elbow_angle=float(pose[ELBOW[s]]),
                joints3d={j: joints[s, k].copy() for k, j in enumerate(JOINTS)},
                joints2d={j: px[s, k].copy() for k, j in enumerate(JOINTS)},
                score=float(scores[s]),
                template_score=template_scores[s],
                source=source[s],
                candidates=counts[s],
                iterations=int(iterations[s]),
            )
        )
    return FrameResult(arms[0], arms[1], {})
