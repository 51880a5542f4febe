"""The matching settings: the prefilter's thresholds (eq.3-7, :mod:`armpose_gpu.matching.prefilter`),
the refinement's schedule (paper 2.6) and the tracking threshold, in one frozen :class:`MatchConfig`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MatchConfig"]


@dataclass(frozen=True, kw_only=True)
class MatchConfig:
    """Thresholds of the prefilter and the refinement schedule (see docs/algorithm.md for how they were chosen)."""

    min_iou: float = 0.45
    max_aspect_diff: float = 0.45
    max_centre_dist: float = 30.0
    relax_factor: float = 1.6
    max_relax_steps: int = 8
    min_candidates: int = 8
    # refinement (paper 2.6): at most refine_iterations, the first coarse_iterations of
    # them at half the working resolution (4x fewer pixels), the rest at full
    refine_iterations: int = 5
    # the refinement's model image: "bone" draws each perturbed pose's bone (the skeleton
    # thinning would leave, armpose_gpu.matching.bone) and scores all 32 in one dispatch, about 20x
    # cheaper a step; "silhouette" renders, thins and grades them like the templates
    refine_model: str = "bone"
    coarse_iterations: int = 4  # "silhouette" only (at most refine_iterations of them)
    shoulder_step: float = 0.10  # radians about each axis
    # an arm refined from the previous frame's pose (tracking) starts with this shoulder step instead:
    # it lies within a frame's motion of the truth, where the first step of 0.10 (an arm turned by
    # sqrt(3) x 0.10, 10 degrees, about a diagonal axis) overshoots (docs/benchmarks.md, session 15)
    track_shoulder_step: float = 0.05
    elbow_step: float = 0.05  # radians; the 8 elbow steps are +-1..4 of it
    step_shrink: float = 0.5
    min_step_fraction: float = 0.2  # an arm stops when its step is below this fraction of the first
    # tracking: the previous frame's refined pose starts the refinement without a full
    # search when its eq.(2) score is at most this
    track_score: float = 0.25
    # both arms in one region: matched together on it (matching.joint), from the per-arm estimate, the
    # previous frame and joint_candidates templates per arm that score best on the shared region, the
    # last word the rendered union's among joint_finalists + 2 poses. On the 53 held-out contact frames
    # of tools/bench_accuracy.py --touching, with tracking, the wrist 2D median fell in 9 of 10
    # arm-scenes (mesh body: 12.5 / 7.6 -> 8.3 / 4.6 px) at about 2.4x a merged frame's time; frames
    # with the arms apart are not touched (docs/benchmarks.md, "Joint matching"). With several cameras,
    # wherever a view has the arms in one region, over every view (matching.joint_views). With one
    # camera each arm also gets joint_candidates of its templates that lie within the shared region's
    # box (a split can give one arm the other's forearm): contact frames' right-arm wrist p90 where the
    # wrist shows 35.5 -> 13.1 px (clean), 28.1 -> 12.3 (mesh), at about 1.2x the joint stage's time
    joint: bool = True
    joint_candidates: int = 4
    joint_finalists: int = 1  # pairs after the refined one rendered for the last word (matching.joint)
    # an arm on the face (its skin and the face in one region), with one camera: matched again on the
    # whole region with the face in the model (matching.face), from face_candidates templates, the
    # rendered last word among the per-arm estimate and face_finalists refined candidates. On 24 poses
    # with a hand on the face the wrist 2D median fell from 14-15 px to 4-7 (docs/benchmarks.md,
    # "The face in the model"); 2 finalists measured as well as all 7 at 0.75x the stage's time
    face: bool = True
    face_candidates: int = 4
    face_finalists: int = 2

    def __post_init__(self) -> None:
        if self.refine_model not in ("bone", "silhouette"):
            raise ValueError(f"MatchConfig.refine_model must be 'bone' or 'silhouette', got {self.refine_model!r}")
        for name in (
            "min_iou",
            "max_aspect_diff",
            "max_centre_dist",
            "shoulder_step",
            "track_shoulder_step",
            "elbow_step",
            "track_score",
        ):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"MatchConfig.{name} must be a finite number >= 0, got {v}")
        if self.relax_factor <= 1:
            raise ValueError("MatchConfig.relax_factor must be > 1")
        if not (0 < self.step_shrink < 1):
            raise ValueError("MatchConfig.step_shrink must be in (0, 1)")
        if self.refine_iterations < 0:
            raise ValueError("MatchConfig.refine_iterations must be >= 0")
        if self.joint_candidates < 0:
            raise ValueError("MatchConfig.joint_candidates must be >= 0")
        if self.face_candidates < 0 or self.face_finalists < 0:
            raise ValueError("MatchConfig.face_candidates and face_finalists must be >= 0")
        if self.coarse_iterations < 0:
            raise ValueError("MatchConfig.coarse_iterations must be >= 0")

    def first_steps(self, tracked=(False, False)) -> np.ndarray:
        """(2, 2): each arm's first (shoulder, elbow) step; ``tracked[s]``: arm ``s`` is refined from
        the previous frame's pose (track_shoulder_step), else from a template (shoulder_step)."""
        shoulder = [self.track_shoulder_step if t else self.shoulder_step for t in tracked]
        return np.array([[sh, self.elbow_step] for sh in shoulder], dtype=np.float64)

    def stop_steps(self, tracked=(False, False)) -> np.ndarray:
        """(2, 2): ``min_step_fraction`` of each arm's first steps; an arm stops once its shoulder step
        falls below its row's first entry."""
        return self.min_step_fraction * self.first_steps(tracked)
