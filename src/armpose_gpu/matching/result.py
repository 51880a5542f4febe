"""What a frame's matching returns (DESIGN.md): an :class:`ArmResult` per arm in a :class:`FrameResult`,
made by :func:`frame_result` from the matcher's :class:`Estimate`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ELBOW, JOINTS, SHOULDER, forward_kinematics

__all__ = ["ArmResult", "FrameResult", "Estimate", "frame_result", "views_result", "confidence", "SIDE_NAMES"]

SIDE_NAMES = ("left", "right")
CONFIDENCE_FIT = 0.4  # an eq.(2) score at which confidence reaches 0 (good fits score 0.02-0.15)


def confidence(score: float, visible: float) -> float:
    """An arm's confidence: ``(1 - score / CONFIDENCE_FIT)`` clipped to 0..1, times ``visible`` (0..1)."""
    return float(np.clip(1.0 - score / CONFIDENCE_FIT, 0.0, 1.0) * np.clip(visible, 0.0, 1.0))


@dataclass
class ArmResult:
    """One arm's estimate. Pose fields are None when ``found`` is False."""

    side: str
    found: bool  # an estimate is given (status "found", or "merged" with the face: a best effort)
    status: str  # found, missing, merged, low_contrast (the arms cannot be told from the clothes)
    shoulder_quat: np.ndarray | None = None  # (4,) w, x, y, z
    elbow_angle: float | None = None  # radians
    joints3d: dict = field(default_factory=dict)  # name -> (3,) world metres
    joints2d: dict = field(default_factory=dict)  # name -> (2,) pixels of the input frame
    score: float | None = None  # eq.(2) of the final pose (with the refinement's model image)
    template_score: float | None = None  # eq.(2) of the first estimate
    source: str | None = None  # "template" or "tracking"
    candidates: int = 0
    iterations: int = 0
    # several views: the joints in pixels of each view's frame (one camera: [joints2d]), and the
    # eq.(2) of the final pose in each view (None where the view did not find the arm): how well
    # every view agrees with the one estimate. Where a view saw both arms in one region and they were
    # matched together on it, that view's score is their joint one, the same for both arms
    joints2d_views: list = field(default_factory=list)
    view_scores: list | None = None
    # how far to trust the estimate, 0..1: CONFIDENCE_FIT of its eq.(2) score times the fraction of the
    # arm's bone the model shows unhidden (in the view that shows the most); 0 when not found
    confidence: float = 0.0

    def to_dict(self) -> dict:
        out = {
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
            "confidence": float(self.confidence),
        }
        if len(self.joints2d_views) > 1:  # one camera: the same keys as ever
            out["joints2d_views"] = [{k: [float(x) for x in v] for k, v in d.items()} for d in self.joints2d_views]
            out["view_scores"] = [None if v is None else float(v) for v in self.view_scores or []]
        return out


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
    # tracking_ms, match_ms, refine_ms; where tracking, the search's first round and the refinement of
    # the previous pose share one submit (tracking.track_and_search), tracking_ms holds all three
    timings: dict
    total_ms: float
    # several views: {view: eq.(2)} where a view's arms shared a region and were matched together on
    # it (matching.joint_views), the joint score there, for both arms' view_scores
    shared_scores: dict = field(default_factory=dict)


def frame_result(est: Estimate, inputs, body: BodyModel, camera: Camera, visible=None) -> FrameResult:
    """The :class:`FrameResult` of ``est`` for the arm inputs ``inputs`` (their status): the joints
    in world metres and in pixels of the frame as given (``camera``, with its lens); no timings.
    One camera's :func:`views_result` (``joints2d_views == [joints2d]``, no view scores)."""
    result = views_result(est, [inputs], body, [camera], [[None, None]], visible)
    for arm in result.arms:
        arm.view_scores = None
    return result


_STATUS_RANK = {"found": 0, "merged": 1, "low_contrast": 2, "missing": 3}


def views_result(
    est: Estimate, inputs: list, body: BodyModel, cameras: list, view_scores: list, visible=None
) -> FrameResult:
    """:func:`frame_result` for several views: ``inputs[v]`` and ``cameras[v]`` per view (the frames as
    given), ``view_scores[v][s]`` the final pose's eq.(2) in view ``v`` (None where it does not see
    arm ``s``). An arm is found when any view found it; its status is the best of the views'. ``visible[s]``:
    the fraction of arm ``s``'s bone the model shows (None: all of it), for its confidence."""
    joints = forward_kinematics(body, est.pose)[0]
    px = [cam.project(joints, distort=True) for cam in cameras]
    arms = []
    for s, name in enumerate(SIDE_NAMES):
        usable = [inp[s].usable for inp in inputs]
        status = min((inp[s].status.value for inp in inputs), key=_STATUS_RANK.get)
        if not any(usable):
            arms.append(ArmResult(side=name, found=False, status=status, candidates=est.counts[s]))
            arms[-1].joints2d_views = [{} for _ in cameras]
            arms[-1].view_scores = [None for _ in cameras]
            continue
        views2d = [{j: p[s, k].copy() for k, j in enumerate(JOINTS)} for p in px]
        arms.append(
            ArmResult(
                side=name,
                found=True,
                status=status,
                shoulder_quat=est.pose[SHOULDER[s]].copy(),
                elbow_angle=float(est.pose[ELBOW[s]]),
                joints3d={j: joints[s, k].copy() for k, j in enumerate(JOINTS)},
                joints2d=views2d[0],
                score=float(est.scores[s]),
                template_score=est.template_scores[s],
                source=est.source[s],
                candidates=est.counts[s],
                iterations=int(est.iterations[s]),
                joints2d_views=views2d,
                view_scores=[vs[s] for vs in view_scores],
                confidence=confidence(float(est.scores[s]), 1.0 if visible is None else visible[s]),
            )
        )
    return FrameResult(arms[0], arms[1], {})
