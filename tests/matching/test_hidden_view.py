"""A view that misses an arm counts against a pose that shows the arm there (multiview.prefer_hidden).

One view's silhouette does not tell an arm's depth branches apart; where a second camera sees no
arm at all (the torso hides it from there), the branch that this camera would see is the wrong one.
The pose is from the held-out motion capture (a frame of tools/bench_accuracy.py's front+45 run where
tracking held the right forearm 42 degrees off, in the branch the 45-degree camera would have seen).
"""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import rig
from armpose_gpu.matching.multiview import CombinedScorer, prefer_hidden
from armpose_gpu.model.pose import ARM, ELBOW
from armpose_gpu.segmentation.config import Status

BODY = ap.BodyModel()
TRUTH = np.array([0.9475, 0.1347, 0.2762, 0.0882, 0.9787, 0.1261, -0.1443, -0.0735, 0.4244, 0.2365])
# the right arm's branch that the frontal camera cannot tell from the truth's
WRONG_RIGHT = np.array([0.9936, 0.0865, 0.0330, -0.0647, 0.9653])


@pytest.fixture(scope="module")
def matched(gpu):
    cams = list(rig("front+45", (640, 480)).cameras)
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=11)
    m = ap.Matcher(cams, BODY, track=False)
    m.set_background(scene.backgrounds)
    truth = TRUTH.copy()
    truth[:4] /= np.linalg.norm(truth[:4])
    truth[4:8] /= np.linalg.norm(truth[4:8])
    r = m.match_frame(scene.render(truth).frames)
    inputs = [v.last_segmentation.arms for v in m.views]
    return m, truth, r, inputs


def _wrong(truth):
    wrong = truth.copy()
    wrong[ARM[1]] = WRONG_RIGHT
    wrong[4:8] /= np.linalg.norm(wrong[4:8])
    return wrong


def test_the_scene_is_the_case(matched):
    m, truth, _, inputs = matched
    assert inputs[0][1].usable and inputs[1][1].status == Status.MISSING  # only the front camera sees it
    wrong = _wrong(truth)
    # the wrong branch: the front view's image of the arm, and the 45-degree camera would see it
    j = [m.views[0].project(p)[1, 1:3] for p in (truth, wrong)]
    assert np.abs(j[0] - j[1]).max() < 12
    assert m.views[1].visible_fraction(wrong)[1] > 0.25 > m.views[1].visible_fraction(truth)[1]


def test_the_missing_view_takes_the_arm_to_the_branch_it_cannot_see(matched):
    m, truth, _, inputs = matched
    wrong = _wrong(truth)
    sees = np.array([[a.usable for a in inp] for inp in inputs])
    scorer = CombinedScorer([v.track_scorer for v in m.views], sees, m._backend)
    scores = scorer.score(np.array([wrong, wrong]), np.array([0, 1]))
    pose, got, _ = prefer_hidden(m.views, sees, wrong, scores, inputs, m.config, m._backend)
    # 42 degrees off in the wrong branch; in the right one the refinement over the front view ends
    # within a few degrees of the straight arm (the truth is flexed 13.5)
    assert abs(np.degrees(wrong[ELBOW[1]] - truth[ELBOW[1]])) > 35
    assert abs(np.degrees(pose[ELBOW[1]] - truth[ELBOW[1]])) < 15
    assert m.views[1].visible_fraction(pose)[1] < 0.25
    np.testing.assert_array_equal(pose[ARM[0]], wrong[ARM[0]])  # the other arm is left alone
    # an arm every view sees is not touched
    both = np.ones_like(sees)
    same, same_scores, extra = prefer_hidden(m.views, both, wrong, scores, inputs, m.config, m._backend)
    np.testing.assert_array_equal(same, wrong)
    assert list(extra) == [0, 0]


def test_the_matcher_gives_the_branch_the_missing_view_allows(matched):
    m, truth, r, _ = matched
    assert abs(np.degrees(r.pose_array()[ELBOW[1]] - truth[ELBOW[1]])) < 15
