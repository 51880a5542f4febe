"""Several cameras: ap.Matcher([camera_a, camera_b], body) on poses rendered in every view of a rig."""

from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import rig
from armpose_gpu.model import quaternion as quat
from armpose_gpu.model.pose import ELBOW, SHOULDER
from armpose_gpu.poses.mocap import read_bvh, retarget

# -- poses rendered in the front+45 rig (eval/rigs.py, eval/multiview.py), recovered through the public API

HELD_OUT = Path(ap.__file__).parent / "data" / "demo_heldout.bvh"
# at a working width of 320 one working pixel is two pixels of the 640x480 frames
WRIST_2D_PX = 8.0


def _reduced_matcher(cameras, cache_dir, **options) -> ap.Matcher:
    """A quick matcher: every 8th pose of the shipped set, at a working width of 320."""
    poses = ap.PoseSet(ap.PoseSet.default().poses[::8])
    return ap.Matcher(cameras, ap.BodyModel(), poses=poses, working_width=320, cache_dir=cache_dir, **options)


@pytest.fixture(scope="module")
def front45(gpu, tmp_path_factory):
    """The front+45 rig's matcher (no tracking) and its capsule scene, the backgrounds set."""
    cameras = list(rig("front+45").cameras)
    m = _reduced_matcher(cameras, tmp_path_factory.mktemp("rig-cache"), track=False)
    scene = MultiViewScene.capsules(cameras, ap.BodyModel(), noise_sigma=2.0, seed=4)
    m.set_background(scene.backgrounds)
    return m, scene


def _errors(r, mv, truth):
    """Per arm: (wrist 2D px per view, wrist 3D cm, elbow-angle degrees), None where not found."""
    out = []
    for s, arm in enumerate(r.arms):
        if not arm.found:
            out.append(None)
            continue
        w2 = [
            float(np.linalg.norm(np.asarray(d["wrist"]) - mv.joints2d[v][s, 2]))
            for v, d in enumerate(arm.joints2d_views)
        ]
        w3 = float(np.linalg.norm(np.asarray(arm.joints3d["wrist"]) - mv.joints3d[s, 2]) * 100)
        out.append((w2, w3, float(np.degrees(abs(arm.elbow_angle - truth[ELBOW[s]])))))
    return out


def test_an_arm_tracked_over_the_views_refines_with_the_finer_first_steps(front45, refine_calls):
    m0, scene = front45
    m = _reduced_matcher(m0.cameras, m0.cache_dir)  # tracking on; the library from the fixture's cache
    m.set_background(scene.backgrounds)
    calls = refine_calls
    held_out = retarget(read_bvh(HELD_OUT))
    both_tracked = mixed = 0
    for i, truth in enumerate(held_out[10:19]):
        calls.clear()
        r = m.match_frame(scene.render(truth).frames)
        sources = [a.source for a in r.arms]
        if i == 0:  # nothing to track from: every refinement from templates, the coarse first steps
            assert calls and all(c == (False, False) for c in calls)
        elif sources == ["tracking", "tracking"]:
            both_tracked += 1
            assert (True, True) in calls  # the refinement of the previous pose over both views
        elif sorted(sources) == ["template", "tracking"]:
            mixed += 1  # refine_from_starts: the tracked arm fine, the searched arm coarse, in one run
            assert tuple(src == "tracking" for src in sources) in calls, (sources, calls)
    assert both_tracked >= 1 and mixed >= 1, (both_tracked, mixed)


@pytest.mark.slow
def test_a_pose_rendered_in_the_front_and_45_degree_views_is_recovered(front45):
    m, scene = front45
    held_out = retarget(read_bvh(HELD_OUT))
    # a pose of the library, and one the pose set has never seen
    for truth in (m.poses.poses[40], held_out[15]):
        mv = scene.render(truth)
        assert all(all(mv.visible(v)) for v in range(2))
        r = m.match_frame(mv.frames)
        for arm, err in zip(r.arms, _errors(r, mv, truth)):
            assert err is not None, f"{arm.side} arm not found"
            assert len(arm.joints2d_views) == 2
            np.testing.assert_allclose(arm.joints2d_views[0]["wrist"], arm.joints2d["wrist"])
            wrist2d, wrist3d, elbow = err
            assert max(wrist2d) < WRIST_2D_PX, (arm.side, wrist2d)
            assert wrist3d < 5.0, (arm.side, wrist3d)
            assert elbow < 10.0, (arm.side, elbow)


@pytest.mark.slow
def test_the_45_degree_view_resolves_the_depth_the_front_view_cannot_see(front45, tmp_path):
    """held_out[30]: the right forearm bent in depth; the front view alone picks the wrong branch."""
    m, scene = front45
    truth = retarget(read_bvh(HELD_OUT))[30]
    mv = scene.render(truth)
    two = _errors(m.match_frame(mv.frames), mv, truth)[1]
    front = _reduced_matcher(scene.cameras[0], tmp_path, track=False)
    front.set_background(scene.backgrounds[0])
    one = _errors(front.match_frame(mv.frames[0]), mv, truth)[1]
    assert one is not None and two is not None
    assert one[2] > 25.0, one  # one view: the elbow far off (the depth branch)
    assert two[2] < 10.0 and two[1] < 5.0 and max(two[0]) < WRIST_2D_PX, two


# -- the search's runners-up as second starts (matching.multiview.RUNNERS_UP)

# held-out poses (frames of tools/bench_accuracy.py's front+45 run, clean capsules) where the refinement
# from the best template by the mean over the views, and from each view's own best, ends more than 12
# degrees off in the elbow, and one from a runner-up of the search ends within 6: (pose, arm)
RUNNER_UP_CASES = [
    ([0.9927, -0.07232, -0.07189, -0.06443, 0.98427, -0.15497, 0.07778, -0.03398, 1.04012, 1.10654], 0),
    ([0.90888, -0.03433, 0.26255, 0.32222, 0.96913, 0.02162, 0.01957, -0.24483, 0.91222, 1.25668], 0),
]


@pytest.fixture(scope="module")
def front45_full(gpu):
    """The front+45 rig at 640x480 with the whole pose set (no tracking), and its clean capsule scene."""
    cameras = list(rig("front+45", (640, 480)).cameras)
    m = ap.Matcher(cameras, ap.BodyModel(), track=False)
    scene = MultiViewScene.capsules(cameras, ap.BodyModel(), noise_sigma=2.0, seed=11)
    m.set_background(scene.backgrounds)
    return m, scene


@pytest.mark.slow
@pytest.mark.parametrize("case", range(len(RUNNER_UP_CASES)))
def test_a_runner_up_of_the_search_refines_into_the_branch_the_best_template_misses(front45_full, case, monkeypatch):
    import armpose_gpu.matching.multiview as multiview

    m, scene = front45_full
    pose, s = RUNNER_UP_CASES[case]
    truth = np.array(pose)
    for sh in SHOULDER:
        truth[sh] = quat.normalize(truth[sh])
    mv = scene.render(truth)

    def elbow_error():
        r = m.match_frame(mv.frames)
        assert r.arms[s].found
        return float(np.degrees(abs(r.arms[s].elbow_angle - truth[ELBOW[s]])))

    with_runners_up = elbow_error()
    # the arms apart in both views: the per-arm refinement decides (not the joint stage)
    assert all(v.last_segmentation.shared is None for v in m.views)
    monkeypatch.setattr(multiview, "RUNNERS_UP", 0)
    without = elbow_error()  # each view's own best and the best by the mean: the other branch
    assert without > 12.0, without
    assert with_runners_up < 6.0, with_runners_up
