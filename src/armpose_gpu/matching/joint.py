"""Both arms matched together on the region they share: hands together, arms crossed (issue 16).

When the segmentation finds both arms in one region, splitting it and matching
each arm on its half cannot be right where one arm hides the other: the split
follows a guess of the pose. Here the two arms are scored together against the
whole shared region: the model image is the union of both arms' drawn bones
(6 segments, each arm's hidden stretches left out, score.wgsl ``pairs_main``),
graded as one, against the shared region graded as the input is.

The stage runs after the per-arm estimate (:meth:`JointStage.improve`):

1. candidates per arm: the per-arm estimate, the previous frame's arm, and the
   ``MatchConfig.joint_candidates`` templates of that arm that score best
   against the shared region (its prefilter's candidates, the per-arm search's);
2. every pair of one left and one right candidate, scored in one dispatch;
3. the best pair refined jointly: each step perturbs each joint of either arm
   (16 poses per arm, 32 in one dispatch, every pose scored with both arms),
   and takes the best one when it beats the current pose.

The per-arm estimate is one of the pairs, so the joint score of the result is
never worse than the per-arm estimate's.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from ..model.pose import ARM
from ..segmentation.config import Status
from ..segmentation.regions import ArmInput
from .bone import bone_boxes, bone_segments
from .config import MatchConfig
from .prefilter import prefilter
from .refinement import perturbations

__all__ = ["JointScorer", "JointStage", "refine_joint"]


class JointScorer:
    """eq.(2) of both arms' bones together against one input, the region the arms share."""

    def __init__(self, camera, body, radius: int, scoring) -> None:
        self.camera = camera
        self.body = body
        self.radius = int(radius)
        self.scoring = scoring

    def set_input(self, shared: ArmInput) -> None:
        """The shared region's graded crop, as the input of both arms (the templates of either score on it)."""
        self.scoring.set_inputs([shared, shared])

    def segments(self, poses: np.ndarray) -> np.ndarray:
        """(N, 6, 2, 2): the left arm's visible bone, then the right's, of each pose."""
        n = len(poses)
        left = bone_segments(self.camera, self.body, poses, np.zeros(n, np.int64))
        right = bone_segments(self.camera, self.body, poses, np.ones(n, np.int64))
        return np.concatenate([left, right], axis=1)

    def score(self, poses) -> np.ndarray:
        """eq.(2) (N,) of each pose's two arms together against the shared region."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        seg = self.segments(poses)
        boxes = bone_boxes(seg, self.radius, self.camera.image_size)
        return self.scoring.bones(seg, boxes, np.zeros(len(poses), np.int64), self.radius)


def refine_joint(scorer: JointScorer, start: np.ndarray, score: float, config: MatchConfig, limits):
    """Section 2.6 on both arms at once: each step scores 16 perturbations of either arm (32 poses, both
    arms drawn in each) and takes the best when it beats the current pose; without one, the steps shrink.
    Returns (pose, score, iterations)."""
    pose = np.array(start, dtype=np.float64)
    best = float(score)
    steps = np.array([config.shoulder_step, config.elbow_step], dtype=np.float64)
    done = 0
    for _ in range(config.refine_iterations):
        cands = np.concatenate([perturbations(pose, s, steps[0], steps[1], limits) for s in (0, 1)])
        sc = scorer.score(cands)
        done += 1
        k = int(np.argmin(sc))
        if sc[k] < best - 1e-7:
            best = float(sc[k])
            pose = cands[k].copy()
        else:
            steps *= config.step_shrink
            if steps[0] < config.min_step_fraction * config.shoulder_step:
                break
    return pose, best, done


class JointStage:
    """One view's joint matching (see the module docstring): its scorer shares the view's library atlas."""

    def __init__(self, view, backend, config: MatchConfig, limits) -> None:
        self.view = view
        self.config = config
        self.limits = limits
        radius = view.segmenter.params.grade_radius
        scoring = backend.scoring(view.library, share=view.scoring)  # the view's atlas, inputs of its own
        self.scorer = JointScorer(view.work_camera, view.body, radius, scoring)

    def applies(self, seg, inputs) -> bool:
        """The arms share a region and both are matched on it (each given its part, a best effort)."""
        return seg.shared is not None and all(a.usable for a in inputs)

    def improve(self, pose: np.ndarray, previous, seg, inputs, use_prefilter: bool = True):
        """The best pose of both arms together, from ``pose`` (the per-arm estimate), ``previous`` (or None)
        and the templates; returns (pose, joint score, iterations, milliseconds)."""
        t0 = time.perf_counter()
        graded = self.view.segmenter.grade([seg.shared])[0]
        if graded is None:
            return None
        shared = ArmInput(side=0, status=Status.MERGED, region=seg.shared, best_effort=True)
        shared.set_graded(graded)
        self.scorer.set_input(shared)
        lib = self.view.library
        k = self.config.joint_candidates
        cands = [prefilter(lib, s, inputs[s].bbox, self.config, enabled=use_prefilter)[0] for s in (0, 1)]
        scores = self.scorer.scoring.templates(cands, [0, 1])
        per_arm = []
        start = 0
        for s, c in enumerate(cands):
            sc = scores[start : start + len(c)]
            start += len(c)
            rows = [pose[ARM[s]]]
            if previous is not None:
                rows.append(previous[ARM[s]])
            rows += [lib.poses[lib.pose_index[c[i]], ARM[s]] for i in np.argsort(sc, kind="stable")[:k]]
            per_arm.append(_unique_rows(rows))
        pairs = np.tile(pose, (len(per_arm[0]) * len(per_arm[1]), 1))
        for i, (a, b) in enumerate(itertools.product(per_arm[0], per_arm[1])):
            pairs[i, ARM[0]] = a
            pairs[i, ARM[1]] = b
        sc = self.scorer.score(pairs)
        best = int(np.argmin(sc))
        out, score, iterations = refine_joint(self.scorer, pairs[best], float(sc[best]), self.config, self.limits)
        return out, score, iterations, (time.perf_counter() - t0) * 1e3


def _unique_rows(rows: list) -> list:
    out: list = []
    for r in rows:
        if not any(np.array_equal(r, o) for o in out):
            out.append(np.asarray(r, dtype=np.float64))
    return out
