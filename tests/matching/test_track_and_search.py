"""Tracking, the template search and the refinement in one submit (tracking.track_and_search, issue 19).

The reference is the stepwise path the matcher takes without it (and with the NumPy backend): the
previous pose scored with bones (``score_previous``), the search of the arms tracking does not keep
(``Scoring.templates``), and the refinement from the start they give (``refine_on_gpu``).
"""

import dataclasses

import numpy as np
import pytest

import armpose_gpu as ap
import armpose_gpu.matching.matcher as matcher_module
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer, procedural_motion
from armpose_gpu.gpu.kernel import submits
from armpose_gpu.gpu.score import SKIPPED
from armpose_gpu.matching.prefilter import prefilter
from armpose_gpu.matching.tracking import score_previous, track_and_search

CAMERA = default_camera((320, 240))
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def scene_frames():
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=4)
    return scene, [scene.render(q) for q in procedural_motion(16, seed=8)]


def _tracked_matcher(scene, frames):
    """A matcher that has matched frames[:-1] (its previous pose set) and segmented the last frame."""
    m = ap.Matcher(CAMERA, BODY)
    m.set_background(scene.background)
    for fr in frames[:-1]:
        m.match_frame(fr.frame)
    view = m.views[0]
    seg = view.segment(frames[-1].frame)
    view.scoring.set_inputs(seg.arms)
    return m, view, seg.arms


def test_one_submit_gives_the_tracking_scores_the_search_and_the_refinement(gpu, scene_frames):
    scene, frames = scene_frames
    m, view, inputs = _tracked_matcher(scene, frames)
    previous = m._previous.copy()
    scorer = view.track_scorer
    sees = np.array([[a.usable for a in inputs]])
    assert sees.all()
    want_start = score_previous(scorer, previous, [0, 1])
    # a threshold between the two arms' scores: one arm is tracked, the other searched
    config = dataclasses.replace(m.config, track_score=float(np.mean(list(want_start.values()))))
    kept = int(np.argmin([want_start[0], want_start[1]]))
    n0 = submits()
    # tracking expected to fail (as in the frame before): the search goes into the submit
    got = track_and_search([view], [scorer], previous, sees, [0, 1], [inputs], config, m.limits, expect_tracked=False)
    assert submits() - n0 == 1
    np.testing.assert_allclose(got.start, [want_start[0], want_start[1]], atol=2e-6)
    assert list(got.tracked) == [kept == 0, kept == 1]
    # the search: the tracked arm skipped on the GPU, the other's candidates scored as on their own
    (v, arms, cands), scores = got.jobs[0], got.scores[0]
    assert v == 0 and arms == [0, 1]
    for s, c in zip(arms, cands):
        np.testing.assert_array_equal(c, prefilter(view.library, s, inputs[s].bbox, config)[0])
    first = len(cands[0])
    own = [scores[:first], scores[first:]]
    assert np.all(own[kept] == SKIPPED)
    np.testing.assert_allclose(own[1 - kept], view.scoring.templates([cands[1 - kept]], [1 - kept]), atol=1e-6)
    # an arm not tracked: neither is refined (the search's start changes what hides the other arm)
    pose, scores_, iterations = got.refined
    np.testing.assert_array_equal(pose, previous)
    assert list(iterations) == [0, 0]


def test_every_arm_tracked_skips_the_whole_search(gpu, scene_frames):
    scene, frames = scene_frames
    m, view, inputs = _tracked_matcher(scene, frames)
    previous = m._previous.copy()
    config = dataclasses.replace(m.config, track_score=1.0)  # every score passes
    sees = np.array([[True, True]])
    got = track_and_search([view], [view.track_scorer], previous, sees, [0, 1], [inputs], config, m.limits)
    assert got.tracked.all() and got.jobs is None and got.scores is None  # tracking expected: no search
    # every arm tracked: the refinement of the previous pose, step for step that of the ungated loop
    # from it (with the tracked arms' finer first steps)
    want = view.track_scorer.refine_on_gpu(previous, [True, True], config, m.limits, (True, True))
    np.testing.assert_array_equal(got.refined[0], want[0])
    np.testing.assert_array_equal(got.refined[1], want[1])
    np.testing.assert_array_equal(got.refined[2], want[2])
    assert np.all(got.refined[2] >= 1)
    np.testing.assert_allclose(got.start, list(score_previous(view.track_scorer, previous, [0, 1]).values()), atol=2e-6)
    # tracking expected to fail: the search in the submit, the refinement left out; the same decisions,
    # every arm's candidates skipped, no iteration
    lean = track_and_search(
        [view], [view.track_scorer], previous, sees, [0, 1], [inputs], config, m.limits, expect_tracked=False
    )
    np.testing.assert_array_equal(lean.start, got.start)
    assert lean.tracked.all() and np.all(lean.scores[0] == SKIPPED)
    assert list(lean.refined[2]) == [0, 0]
    np.testing.assert_array_equal(lean.refined[0], previous)


def _run(frames_of, cams, backgrounds, fused: bool, monkeypatch):
    if not fused:
        monkeypatch.setattr(matcher_module, "track_and_search", lambda *a, **k: None)
    else:
        monkeypatch.undo()
    m = ap.Matcher(cams, BODY)
    m.set_background(backgrounds)
    out, n = [], 0
    for fr in frames_of:
        n0 = submits()
        out.append(m.match_frame(fr))
        n += submits() - n0
    return out, n


def test_the_matcher_gives_the_stepwise_results_in_fewer_submits(gpu, scene_frames, monkeypatch):
    scene, frames = scene_frames
    imgs = [fr.frame for fr in frames]
    old, n_old = _run(imgs, CAMERA, scene.background, False, monkeypatch)
    new, n_new = _run(imgs, CAMERA, scene.background, True, monkeypatch)
    sources = [(r.left.source, r.right.source) for r in new]
    assert sources == [(r.left.source, r.right.source) for r in old]
    # the clip has frames where every arm is tracked and frames where one is searched
    assert ("tracking", "tracking") in sources and any("template" in s for s in sources[1:])
    np.testing.assert_array_equal(np.array([r.pose_array() for r in new]), np.array([r.pose_array() for r in old]))
    assert n_new < n_old - len(imgs) // 2


def test_two_views_give_the_stepwise_results(gpu, monkeypatch):
    from armpose_gpu.eval.multiview import MultiViewScene
    from armpose_gpu.eval.rigs import rig

    cams = list(rig("front+45", (320, 240)).cameras)
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=2)
    frames = [scene.render(q).frames for q in procedural_motion(8, seed=9)]
    old, n_old = _run(frames, cams, scene.backgrounds, False, monkeypatch)
    new, n_new = _run(frames, cams, scene.backgrounds, True, monkeypatch)
    np.testing.assert_array_equal(np.array([r.pose_array() for r in new]), np.array([r.pose_array() for r in old]))
    for a, b in zip(new, old):
        assert a.left.view_scores == b.left.view_scores and a.right.view_scores == b.right.view_scores
    assert n_new < n_old


def test_no_refinement_iteration_still_gives_the_tracking_scores(gpu, scene_frames):
    # the starts' own pass scores the previous pose: with refine_iterations=0 tracking works as before
    scene, frames = scene_frames
    m, view, inputs = _tracked_matcher(scene, frames)
    config = dataclasses.replace(m.config, refine_iterations=0)
    sees = np.array([[True, True]])
    got = track_and_search([view], [view.track_scorer], m._previous, sees, [0, 1], [inputs], config, m.limits)
    want = score_previous(view.track_scorer, m._previous, [0, 1])
    np.testing.assert_allclose(got.start, [want[0], want[1]], atol=2e-6)
    assert list(got.refined[2]) == [0, 0]
    np.testing.assert_array_equal(got.refined[0], m._previous)
