"""Both arms matched together over several views where one view sees them in one region (joint_views).

The pose is from the held-out motion capture: the forearms cross in front of the body, the 45-degree
camera sees both arms in one region and the frontal camera sees them apart. Split by a guess and
matched per arm, the left forearm lands in the other depth branch (a frame of tools/bench_accuracy.py's
front+45 run, 35 degrees off without tracking).
"""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import rig
from armpose_gpu.matching.joint_views import SHARED_WEIGHT, ViewsJointScorer, improve_views, shared_views
from armpose_gpu.model.pose import ELBOW

BODY = ap.BodyModel()
TRUTH = np.array([0.6064, -0.3863, -0.3297, 0.6119, 0.9701, -0.2309, -0.0753, -0.0018, 1.935, 1.9272])


def _truth():
    t = TRUTH.copy()
    t[:4] /= np.linalg.norm(t[:4])
    t[4:8] /= np.linalg.norm(t[4:8])
    return t


@pytest.fixture(scope="module")
def crossed(gpu):
    cams = list(rig("front+45", (640, 480)).cameras)
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=11)
    frames = scene.render(_truth()).frames
    out = {}
    for joint in (False, True):
        m = ap.Matcher(cams, BODY, track=False, config=ap.MatchConfig(joint=joint))
        m.set_background(scene.backgrounds)
        out[joint] = (m, m.match_frame(frames))
    return out


def _matched(m, pose):
    """``m`` matches ``pose`` rendered in its views (again, where another test matched since): the result,
    each view's segmentation, their arm inputs, and (V, 2) which views' inputs of an arm count."""
    scene = MultiViewScene.capsules([v.frame_camera for v in m.views], BODY, noise_sigma=2.0, seed=11)
    r = m.match_frame(scene.render(pose).frames)
    segs = [v.last_segmentation for v in m.views]
    inputs = [s.arms for s in segs]
    return r, segs, inputs, np.array([[a.usable for a in inp] for inp in inputs])


def _elbow_errors(result):
    p = result.pose_array()
    return np.degrees(np.abs(p[list(ELBOW)] - _truth()[list(ELBOW)]))


def test_the_scene_is_the_case(crossed):
    m, r = crossed[False]
    segs = [v.last_segmentation for v in m.views]
    assert segs[0].shared is None and segs[1].shared is not None  # merged in the 45-degree view only
    assert _elbow_errors(r)[0] > 25  # per arm, the left forearm in the wrong branch


def test_matching_both_arms_over_the_views_finds_the_crossed_forearm(crossed):
    m, r = crossed[True]
    assert "joint_ms" in r.timings
    assert _elbow_errors(r).max() < 10
    assert r.left.found and r.right.found


def test_the_joint_score_never_exceeds_the_per_arm_estimates_and_prefers_the_truth(crossed):
    m, _ = crossed[True]
    _, per_arm = crossed[False]
    r, segs, inputs, sees = _matched(m, _truth())
    which = shared_views(m.views, segs, inputs)
    assert which == [1]
    shared = [m.views[v].joint.set_shared(segs[v]) if v in which else None for v in range(2)]
    scorer = ViewsJointScorer(m.views, shared, sees, m._backend)
    est = per_arm.pose_array()
    poses = np.stack([_truth(), r.pose_array(), est])
    bones = scorer.score(poses)
    assert bones[0] < bones[2]  # the drawn bones prefer the truth to the per-arm estimate
    truth, mine, theirs = scorer.final_scores(poses)  # and so does the last word, the rendered union's
    assert truth < theirs and mine <= theirs + 1e-6
    got = improve_views(m.views, segs, inputs, sees, est, None, m.config, m.limits, m._backend)
    assert got is not None and got[1] <= theirs + 1e-6


def test_the_views_joint_score_is_the_weighted_mean_of_its_terms(crossed):
    m, _ = crossed[True]
    _, segs, _, sees = _matched(m, _truth())
    shared = [None, m.views[1].joint.set_shared(segs[1])]
    poses = np.stack([_truth(), m.poses.poses[0]])
    batched = ViewsJointScorer(m.views, shared, sees, m._backend).score(poses)
    one_by_one = ViewsJointScorer(m.views, shared, sees, None).score(poses)  # one call per view
    joint = m.views[1].joint.scorer.score(poses)
    alone = [m.views[0].track_scorer.score(poses, np.full(2, s)) for s in (0, 1)]
    expected = (SHARED_WEIGHT * joint + alone[0] + alone[1]) / (SHARED_WEIGHT + 2)
    np.testing.assert_allclose(batched, expected, atol=1e-6)
    np.testing.assert_allclose(one_by_one, expected, atol=1e-6)
    assert np.all(np.isfinite(batched)) and np.all((batched >= 0) & (batched <= 1))


def test_frames_with_the_arms_apart_in_every_view_are_left_alone(crossed):
    m, _ = crossed[True]
    _, segs, inputs, sees = _matched(m, m.poses.poses[0])  # arms down at the sides
    assert shared_views(m.views, segs, inputs) == []
    assert improve_views(m.views, segs, inputs, sees, m.poses.poses[0], None, m.config, m.limits, m._backend) is None


def test_the_numpy_backend_gives_the_same_pose(crossed):
    m, r = crossed[True]
    cams = [v.frame_camera for v in m.views]
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=11)
    ref = ap.Matcher(cams, BODY, track=False, backend="numpy")
    ref.set_background(scene.backgrounds)
    got = ref.match_frame(scene.render(_truth()).frames)
    assert "joint_ms" in got.timings
    np.testing.assert_allclose(got.pose_array(), r.pose_array(), atol=1e-3)


def test_a_view_that_misses_an_arm_counts_against_a_pose_that_shows_it_there(crossed):
    from armpose_gpu.matching.multiview import HIDDEN_WEIGHT

    m, _ = crossed[True]
    _, segs, _, sees = _matched(m, _truth())
    shared = [None, m.views[1].joint.set_shared(segs[1])]
    poses = np.stack([_truth(), m.poses.poses[0]])
    base = ViewsJointScorer(m.views, shared, sees, m._backend).score(poses)
    # as if the frontal view had found no left arm: each pose pays for the left bone it shows there
    missed = ViewsJointScorer(m.views, shared, sees, m._backend, missing=[[0], []]).score(poses)
    shown = np.array([m.views[0].visible_fraction(p)[0] for p in poses])
    assert shown[0] > 0.25
    np.testing.assert_allclose(missed, base + HIDDEN_WEIGHT / 2 * shown, atol=1e-9)
    np.testing.assert_allclose(m.views[0].visible_fractions(poses, 0), shown, atol=1e-12)


def test_the_shared_view_reports_the_joint_score_for_both_arms(crossed):
    m, _ = crossed[True]
    _, per_arm = crossed[False]
    r, segs, _, _ = _matched(m, _truth())
    # the shared view's score is both arms' rendered union on its region, not each arm on a half of it
    assert r.left.view_scores[1] == r.right.view_scores[1]
    assert per_arm.left.view_scores[1] != per_arm.right.view_scores[1]
    shared = m.views[1].joint.set_shared(segs[1])
    rendered = m.views[1].joint.rendered_scores(r.pose_array()[None], shared)[0]
    assert r.left.view_scores[1] == pytest.approx(rendered, abs=1e-6)
    assert 0 <= rendered < 0.5
