"""The refinement loop on the GPU (shaders/refine_loop.wgsl, issue 19) held to the host's loop.

``refinement.refine_bones`` (the host's loop) is the reference: the same perturbations, bones, scores and
choices, every iteration from the host. The GPU does them in f32 in one submit.
"""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer, procedural_motion
from armpose_gpu.gpu.kernel import submits
from armpose_gpu.matching import BoneScorer, MatchConfig
from armpose_gpu.matching.refinement import refine_bones
from armpose_gpu.model import JointLimits
from armpose_gpu.model.pose import ARM, ELBOW, SHOULDER

CAMERA = default_camera((320, 240))
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def scene_frames():
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=4)
    return scene, [scene.render(q) for q in procedural_motion(12, seed=8)]


def test_the_gpu_loop_takes_the_host_loops_steps(gpu, scene_frames):
    scene, frames = scene_frames
    m = ap.Matcher(CAMERA, BODY, track=False)
    m.set_background(scene.background)
    bones = m.views[0].refiner.scorer
    assert isinstance(bones, BoneScorer) and bones.gpu_refine_loop() is not None
    cfg, limits = MatchConfig(), JointLimits()
    rng = np.random.default_rng(3)
    for i, fr in enumerate(frames):
        r = m.match_frame(fr.frame)  # the inputs of this frame are set in the scorer
        found = [a.found for a in r.arms]
        start = np.array(fr.pose, dtype=float)
        start[8:10] += rng.uniform(-0.2, 0.2, 2)  # off the truth: the loop has work to do
        tracked = (i % 2 == 1, i % 3 == 2)  # an arm from the previous pose: finer first steps
        want = refine_bones(bones, start, found, cfg, limits, tracked)
        n0 = submits()
        got = bones.refine_on_gpu(start, found, cfg, limits, tracked)
        assert submits() - n0 == 1  # every iteration in one submit
        np.testing.assert_array_equal(got[2], want[2])  # the same iterations per arm
        np.testing.assert_allclose(got[1], want[1], atol=2e-6)
        for s in (0, 1):
            np.testing.assert_allclose(got[0][ARM[s]], want[0][ARM[s]], atol=1e-5)


def test_an_arm_tracked_from_the_previous_frame_refines_with_the_finer_steps(gpu, scene_frames, refine_calls):
    scene, frames = scene_frames
    m = ap.Matcher(CAMERA, BODY)
    m.set_background(scene.background)
    calls = refine_calls
    both_tracked = 0
    for i, fr in enumerate(frames):
        calls.clear()
        r = m.match_frame(fr.frame)
        sources = [a.source for a in r.arms]
        assert calls  # every frame refines on the GPU
        if i == 0:  # nothing to track from: templates, the coarse first steps
            assert all(c == (False, False) for c in calls)
        elif sources == ["tracking", "tracking"]:
            both_tracked += 1
            assert calls[-1] == (True, True)  # the refinement from the previous pose
        for s, src in enumerate(sources):
            if src == "template":  # a template start takes the coarse first step
                assert calls[-1][s] is False
    assert both_tracked >= 3


def test_an_arm_not_refined_is_left_as_it_was(gpu, scene_frames):
    scene, frames = scene_frames
    m = ap.Matcher(CAMERA, BODY, track=False)
    m.set_background(scene.background)
    m.match_frame(frames[0].frame)
    bones = m.views[0].refiner.scorer
    start = np.array(frames[0].pose, dtype=float)
    pose, scores, iterations = bones.refine_on_gpu(start, [True, False], MatchConfig(), JointLimits())
    np.testing.assert_array_equal(pose[ARM[1]], start[ARM[1]])
    assert np.isinf(scores[1]) and iterations[1] == 0 and np.isfinite(scores[0]) and iterations[0] >= 1
    # no iteration at all: nothing moves, as refine() with 0 iterations
    pose, scores, iterations = bones.refine_on_gpu(start, [True, True], MatchConfig(refine_iterations=0), JointLimits())
    np.testing.assert_array_equal(pose, start)
    assert list(iterations) == [0, 0]


def test_every_link_hidden_gives_no_nan(gpu, scene_frames):
    scene, frames = scene_frames
    m = ap.Matcher(CAMERA, BODY, track=False)
    m.set_background(scene.background)
    m.match_frame(frames[0].frame)
    loop = m.views[0].refiner.scorer.gpu_refine_loop()
    start = np.array(frames[0].pose, dtype=float)
    hidden = np.full((2, 3, 2), np.nan)
    pose, scores, iterations = loop.run(start, [True, True], hidden, MatchConfig(), JointLimits(), 11)
    assert np.all(np.isfinite(pose)) and np.all(np.isfinite(scores)) and np.all(scores <= 1.0)


def test_the_matcher_gives_the_same_poses_either_way(gpu, scene_frames):
    scene, frames = scene_frames
    out = {}
    for on in (False, True):
        BoneScorer.gpu_loop = on
        try:
            m = ap.Matcher(CAMERA, BODY)
            m.set_background(scene.background)
            out[on] = [m.match_frame(fr.frame).pose_array() for fr in frames]
        finally:
            BoneScorer.gpu_loop = True
    np.testing.assert_allclose(np.array(out[True]), np.array(out[False]), atol=1e-5)


def _two_view_starts():
    """Per frame of a front+45 clip, matched without tracking: (matcher, inputs, sees, combined scorer,
    start): each view's arm inputs (set in its scorers), the arms each view's segmentation found, the
    views' refinement scorers combined, and the frame's pose moved off the input (elbows + 0.1)."""
    from armpose_gpu.eval.multiview import MultiViewScene
    from armpose_gpu.eval.rigs import rig
    from armpose_gpu.matching.multiview import CombinedScorer

    cams = rig("front+45", (320, 240)).cameras
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=2)
    frames = [scene.render(q).frames for q in procedural_motion(6, seed=9)]
    m = ap.Matcher(list(cams), BODY, track=False)
    m.set_background(scene.backgrounds)
    for fr in frames:
        r = m.match_frame(fr)
        inputs = [v.last_segmentation.arms for v in m.views]
        sees = np.array([[a.usable for a in inp] for inp in inputs])
        combined = CombinedScorer([v.refiner.scorer for v in m.views], sees)
        start = r.pose_array()
        start = np.where(np.isnan(start), ap.Pose.rest().to_array(), start)
        start[8:10] += 0.1
        yield m, inputs, sees, combined, start


def test_two_views_refine_in_one_submit_as_the_host_does(gpu):
    cfg, limits = MatchConfig(), JointLimits()
    for _, _, sees, combined, start in _two_view_starts():
        want = refine_bones(combined, start, list(sees.any(axis=0)), cfg, limits)
        n0 = submits()
        got = combined.refine_on_gpu(start, list(sees.any(axis=0)), cfg, limits)
        assert submits() - n0 == 1  # both views, every iteration, one submit
        np.testing.assert_array_equal(got[2], want[2])
        np.testing.assert_allclose(got[1], want[1], atol=2e-6)
        np.testing.assert_allclose(got[0], want[0], atol=1e-5)


def test_the_loops_view_scores_are_what_each_view_measures_of_the_refined_pose(gpu):
    """The loop keeps each view's eq.(2) of each arm's best pose (Arm.views): where every view's visibility
    of the refined pose is the one the loop held, they are view_scores' answer, the matcher's per-view
    scores, without a submit of their own; where it is not, loop_view_scores gives None (view_scores
    then measures)."""
    from armpose_gpu.matching.multiview import loop_view_scores, view_scores

    cfg, limits = MatchConfig(), JointLimits()
    compared = 0
    for m, inputs, sees, combined, start in _two_view_starts():
        out = {}
        pose, scores, _ = combined.refine_on_gpu(start, list(sees.any(axis=0)), cfg, limits, out=out)
        known = loop_view_scores(m.views, sees, pose, out)
        assert known is not None  # no arm moves behind another here: the held visibility is the pose's
        m.views[0]._last_view_scores = None
        measured = view_scores(m.views, pose, inputs, sees, m._backend)
        for v in range(len(m.views)):
            for s in (0, 1):
                assert (known[v][s] is None) == (not sees[v, s])
                if sees[v, s]:
                    assert known[v][s] == pytest.approx(measured[v][s], abs=2e-6)
                    compared += 1
        for s in np.flatnonzero(sees.any(axis=0)):  # the loop's score is their mean
            assert scores[s] == pytest.approx(
                np.mean([known[v][s] for v in range(len(m.views)) if sees[v, s]]), abs=1e-6
            )
        # a visibility other than the pose's: measured again, not taken
        other = dict(out, visibles=[np.zeros((2, 3, 2))] * len(m.views))
        assert loop_view_scores(m.views, sees, pose, other) is None
        assert loop_view_scores(m.views, sees, pose, {}) is None
    assert compared >= 12


def test_several_starts_refine_side_by_side_each_as_it_would_alone(gpu):
    """run_starts (the second starts of refine_from_starts): P poses in one submit, each chain's steps those
    of its run alone and of the host's loop, each start with its own held visibility; both arms, or one
    (the second starts' case: the other arm's chains idle between the refined ones); past MAX_STARTS in a
    second submit."""
    from armpose_gpu.gpu.refine_loop import MAX_STARTS
    from armpose_gpu.matching.multiview import CombinedScorer

    cfg, limits = MatchConfig(), JointLimits()
    rng = np.random.default_rng(5)
    checked, differing = 0, 0
    for i, (m, _, sees, _, start) in enumerate(_two_view_starts()):
        n = MAX_STARTS + 2 if i == 0 else 5
        starts = np.repeat(start[None], n, axis=0)
        elbows = list(ELBOW)
        starts[:, elbows] += rng.uniform(-0.6, 0.6, (n, 2))  # elbows apart: each chain its own way
        starts[:, elbows] = np.clip(starts[:, elbows], limits.elbow_min, limits.elbow_max)
        # a different visibility per start: the left arm in the right one's shoulder rotation
        starts[1::2, SHOULDER[0]] = starts[1::2, SHOULDER[1]]
        scorers = [v.refiner.scorer for v in m.views]
        seen = [scorer.start_visibility(p) for scorer in scorers for p in starts]
        differing += any(not np.array_equal(seen[0], x, equal_nan=True) for x in seen[1:n])
        for case in (sees, sees & np.array([True, False])):
            combined = CombinedScorer(scorers, case)
            found = list(case.any(axis=0))
            n0 = submits()
            got = combined.refine_starts_on_gpu(starts, cfg, limits)
            assert submits() - n0 == -(-n // MAX_STARTS)
            assert len(got) == n
            for p, row in zip(starts, got):
                alone = combined.refine_on_gpu(p, found, cfg, limits)
                for a, b in zip(row, alone):
                    np.testing.assert_array_equal(a, b)  # the same f32 steps, side by side or alone
                want = refine_bones(combined, p, found, cfg, limits)
                np.testing.assert_array_equal(row[2], want[2])
                np.testing.assert_allclose(row[1], want[1], atol=2e-6)
                np.testing.assert_allclose(row[0], want[0], atol=1e-5)
                checked += 1
    assert checked >= 40
    assert differing >= 3  # the starts of most frames are held with visibilities of their own
