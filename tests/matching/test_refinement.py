"""Refinement (paper 2.6) on its own: the perturbations and the schedule, with a scorer whose optimum is known."""

import numpy as np
import pytest

from armpose_gpu.backend import make_backend
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.matching import BoneScorer, MatchConfig, PoseScorer
from armpose_gpu.matching.refinement import ELBOW_STEPS, SHOULDER_SIGNS, Refiner, perturbations, refine
from armpose_gpu.model import BodyModel, JointLimits
from armpose_gpu.model import quaternion as quat
from armpose_gpu.model.pose import ARM, ELBOW, SHOULDER
from armpose_gpu.templates import ChainParams, ModelImageRenderer

from conftest import random_poses


class DistanceScorer:
    """eq.(2)-like score in [0, 1): how far arm ``side`` of a pose is from a target pose."""

    def __init__(self, target: np.ndarray) -> None:
        self.target = target
        self.calls: list[int] = []

    def score(self, poses, sides) -> np.ndarray:
        self.calls.append(len(poses))
        out = np.empty(len(poses))
        for i, (p, s) in enumerate(zip(poses, sides)):
            dq = 1.0 - abs(float(np.dot(p[SHOULDER[s]], self.target[SHOULDER[s]])))
            out[i] = 1.0 - np.exp(-(20 * dq + (p[ELBOW[s]] - self.target[ELBOW[s]]) ** 2))
        return out


def test_perturbations_move_one_joint_of_one_arm():
    pose = random_poses(1, seed=1)[0]
    pose[ELBOW[1]] = 1.0
    p = perturbations(pose, 1, 0.1, 0.05, JointLimits())
    assert p.shape == (16, 10)
    np.testing.assert_array_equal(p[:, ARM[0]], np.broadcast_to(pose[ARM[0]], (16, 5)))  # the other arm stays
    np.testing.assert_array_equal(p[:8, ELBOW[1]], pose[ELBOW[1]])  # 8 shoulder perturbations
    np.testing.assert_array_equal(p[8:, SHOULDER[1]], np.broadcast_to(pose[SHOULDER[1]], (8, 4)))  # 8 elbow ones
    np.testing.assert_allclose(p[8:, ELBOW[1]], 1.0 + 0.05 * ELBOW_STEPS)
    # each shoulder perturbation turns by sqrt(3) * step about a diagonal of the arm's own axes
    rel = quat.multiply(quat.conjugate(pose[SHOULDER[1]]), p[:8, SHOULDER[1]])
    np.testing.assert_allclose(2 * np.arccos(np.clip(np.abs(rel[:, 0]), 0, 1)), 0.1 * np.sqrt(3), atol=1e-9)
    assert len(SHOULDER_SIGNS) == 8 and len(np.unique(np.sign(rel[:, 1:]) * np.sign(rel[:, :1]), axis=0)) == 8


def test_perturbations_keep_the_elbow_inside_its_limits():
    pose = random_poses(1, seed=2)[0]
    limits = JointLimits()
    pose[ELBOW[0]] = limits.elbow_max - 0.01
    p = perturbations(pose, 0, 0.1, 0.05, limits)
    assert p[:, ELBOW[0]].max() <= limits.elbow_max


def test_refine_improves_toward_the_optimum_within_five_iterations():
    target = random_poses(1, seed=5)[0]
    start = target.copy()
    start[ELBOW[0]] += 0.12
    start[SHOULDER[1]] = quat.canonical(quat.multiply(target[SHOULDER[1]], quat.from_axis_angle([1.0, 0, 0], 0.1)))
    scorer = DistanceScorer(target)
    s0 = scorer.score(np.stack([start, start]), np.array([0, 1]))
    pose, best, done, evaluations, _, _ = refine(scorer, start, s0, [True, True], MatchConfig())
    assert np.all(best < s0)
    np.testing.assert_allclose(best, scorer.score(np.stack([pose, pose]), np.array([0, 1])))  # best is pose's score
    assert np.all(done <= 5)
    assert scorer.calls[1] == 32  # both arms' 16 perturbations in one batch (the paper's 32 per iteration)
    assert evaluations == sum(scorer.calls[1:-1])


def test_refine_leaves_an_inactive_arm_and_stops_when_nothing_improves():
    target = random_poses(1, seed=6)[0]
    scorer = DistanceScorer(target)
    s0 = scorer.score(np.stack([target, target]), np.array([0, 1]))
    pose, best, done, _, steps, active = refine(scorer, target, s0, [True, False], MatchConfig())
    np.testing.assert_array_equal(pose, target)  # already optimal: no perturbation beats it
    assert done[1] == 0 and not active.any()
    assert steps[0, 0] < MatchConfig().shoulder_step  # the step shrank before it stopped


def test_a_tracked_arm_starts_with_the_finer_shoulder_step_and_stops_at_a_fifth_of_it():
    target = random_poses(1, seed=7)[0]
    cfg = MatchConfig()
    assert cfg.track_shoulder_step < cfg.shoulder_step
    seen = []

    class Recording(DistanceScorer):
        def score(self, poses, sides):
            seen.append((np.array(poses), np.array(sides)))
            return super().score(poses, sides)

    scorer = Recording(target)
    s0 = scorer.score(np.stack([target, target]), np.array([0, 1]))
    seen.clear()
    # the start is the optimum: every iteration shrinks both arms' steps until each stops
    _, _, done, _, steps, active = refine(scorer, target, s0, [True, True], cfg, tracked=(True, False))
    poses, sides = seen[0]
    for s, first in ((0, cfg.track_shoulder_step), (1, cfg.shoulder_step)):
        rows = poses[sides == s][:8]  # the arm's 8 shoulder perturbations
        rel = quat.multiply(quat.conjugate(target[SHOULDER[s]]), rows[:, SHOULDER[s]])
        np.testing.assert_allclose(2 * np.arccos(np.clip(np.abs(rel[:, 0]), 0, 1)), first * np.sqrt(3), atol=1e-9)
    # each arm stops once its step is below min_step_fraction of its own first: after as many halvings
    assert done[0] == done[1] == 3 and not active.any()
    np.testing.assert_allclose(steps[:, 0], [cfg.track_shoulder_step / 8, cfg.shoulder_step / 8])
    np.testing.assert_allclose(steps[:, 1], cfg.elbow_step / 8)
    np.testing.assert_allclose(cfg.first_steps((False, True)), [[0.10, 0.05], [0.05, 0.05]])


@pytest.mark.parametrize("iterations", [1, 3])
def test_refine_obeys_the_iteration_budget(iterations):
    target = random_poses(1, seed=8)[0]
    start = target.copy()
    start[ELBOW[0]] += 0.3
    scorer = DistanceScorer(target)
    _, _, done, evaluations, _, _ = refine(scorer, start, None, [True, True], MatchConfig(), iterations=iterations)
    assert done.max() <= iterations
    assert evaluations == 2 * 17 + (iterations - 1) * 32  # scores None: the start is scored in the first batch


def _refiner(config: MatchConfig, width: int = 320) -> Refiner:
    backend = make_backend("numpy")
    cam = default_camera((width, width * 3 // 4))
    params = ChainParams.for_width(width)
    scorer = PoseScorer(ModelImageRenderer(cam, BodyModel(), params, backend=backend))
    return Refiner(backend, cam, BodyModel(), params, config, JointLimits(), scorer=scorer, segmenter=None)


def test_the_refiner_scores_bones_or_silhouettes_coarse_to_fine():
    bones = _refiner(MatchConfig())
    assert bones.with_bones and isinstance(bones.scorer, BoneScorer) and bones.coarse is None
    assert bones.scorer.scoring is bones.fine.scoring  # the bones score the inputs the search scored
    sil = _refiner(MatchConfig(refine_model="silhouette"))
    assert sil.scorer is sil.fine and isinstance(sil.coarse, PoseScorer)
    assert sil.coarse_camera.image_size == (160, 120) and sil.coarse_params == ChainParams.for_width(160)
    assert sil.coarse.scoring is not sil.fine.scoring  # the coarse stage has inputs of its own
    assert _refiner(MatchConfig(refine_model="silhouette"), width=240).coarse is None  # too small to halve
    assert _refiner(MatchConfig(refine_model="silhouette", coarse_iterations=0)).coarse is None


class _Grader:
    """Stands in for the segmenter: every region grades to nothing."""

    def grade(self, regions, *, params, image_size):
        return [None] * len(regions)


class _Arm:
    region = None


class _CoarseScorer(DistanceScorer):
    def set_inputs(self, arms) -> None:
        self.inputs = arms


def test_the_silhouette_schedule_runs_the_coarse_iterations_then_rescores_at_full_resolution(monkeypatch):
    import armpose_gpu.matching.refinement as refinement

    monkeypatch.setattr(refinement, "half_resolution", lambda region: region)
    target = random_poses(1, seed=9)[0]
    start = target.copy()
    start[ELBOW[0]] += 0.3
    r = _refiner(MatchConfig(refine_model="silhouette", coarse_iterations=2, refine_iterations=3))
    r.segmenter, r.coarse, r.fine = _Grader(), _CoarseScorer(target), DistanceScorer(target)
    pose, scores, iterations = r.refine(start, np.ones(2), [True, False], [_Arm(), _Arm()])
    assert [a.sum_p2 for a in r.coarse.inputs] == [0.0, 0.0]  # the coarse stage's own inputs
    assert r.coarse.calls == [17, 16]  # 2 coarse iterations of the found arm, the start scored first
    assert r.fine.calls == [17]  # the fine stage scores the coarse result first, then 1 iteration
    assert iterations.tolist() == [3, 0]
    assert scores[0] == pytest.approx(r.fine.score(pose[None], [0])[0])
