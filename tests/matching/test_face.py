"""An arm on the face matched with the face in the model (issue 16, matching.face)."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.contact import hand_on_face_poses
from armpose_gpu.matching.config import MatchConfig
from armpose_gpu.model.pose import ARM, ELBOW, SHOULDER, forward_kinematics

CAMERA = default_camera((640, 480))
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def on_face(gpu):
    """Eight poses with a hand on the face (within 5 cm of the pose set), the capsule scene, and matchers
    with the face stage and without it."""
    from armpose_gpu.eval.scene import SceneRenderer

    poses, sides = hand_on_face_poses(BODY, 8, seed=1, library_poses=ap.PoseSet.default().poses)
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=1)
    matchers = []
    for face in (True, False):
        m = ap.Matcher(CAMERA, BODY, config=MatchConfig(face=face))
        m.set_background(scene.background)
        matchers.append(m)
    return poses, sides, scene, matchers


def wrist_error(result, shot, s) -> float:
    return float(np.linalg.norm(np.asarray(result.arms[s].joints2d["wrist"]) - shot.joints2d[s, 2]))


def test_the_poses_lay_a_hand_on_the_face():
    poses, sides = hand_on_face_poses(BODY, 6, seed=3)
    assert len(poses) == 6
    j = forward_kinematics(BODY, poses)
    centre = np.array(BODY.head_centre)
    semi = np.array([BODY.head_width, BODY.head_height, BODY.head_depth]) / 2
    for k, s in enumerate(sides):
        hand = j[k, s, 2] + np.linspace(0, 1, 11)[:, None] * (j[k, s, 3] - j[k, s, 2])
        # the hand's axis comes within a hand's radius (and a little) of the head's surface, not through it
        r = np.linalg.norm((hand - centre) / semi, axis=1).min()
        assert 1.0 < r < 1.0 + 2.5 * BODY.hand_radius / semi.min(), r
    assert ap.JointLimits().contains(poses).all()


def test_a_hand_on_the_face_is_matched_with_the_face_in_the_model(on_face):
    """Matched on the region's part outside the expected face, the hand on the face is cut away, and the
    wrist was 14-26 px off on every one of these poses (median 18 px)."""
    poses, sides, scene, (with_face, _) = on_face
    errors = []
    for q, s in zip(poses, sides):
        shot = scene.render(q)
        with_face.reset_tracking()
        r = with_face.match_frame(shot.frame)
        assert r.arms[s].status == "merged" and "face_ms" in r.timings
        errors.append(wrist_error(r, shot, s))
    assert np.median(errors) < 5.0 and np.sum(np.array(errors) < 10.0) >= 6, np.round(errors, 1)


def test_the_stage_keeps_a_pose_that_scores_about_as_well_as_the_per_arm_estimate(on_face):
    from armpose_gpu.matching.face import TIE, TIE_RATIO

    poses, sides, scene, (with_face, without) = on_face
    stage = with_face.views[0].face
    for q, s in list(zip(poses, sides))[:3]:
        shot = scene.render(q)
        with_face.reset_tracking()
        without.reset_tracking()
        a, b = with_face.match_frame(shot.frame), without.match_frame(shot.frame)
        whole = whole_region(with_face)
        got = stage.rendered_scores(np.stack([b.pose_array(), a.pose_array()]), s, whole)
        assert got[1] <= TIE_RATIO * got[0] + TIE + 1e-9
        assert a.arms[s].score == pytest.approx(got[1], abs=1e-6)  # the arm reports the stage's score
        other = ARM[1 - s]  # the other arm is the per-arm estimate's
        np.testing.assert_array_equal(a.pose_array()[other], b.pose_array()[other])


def whole_region(matcher):
    """The graded face region (face included) of ``matcher``'s last frame."""
    view = matcher.views[0]
    return view.segmenter.region_input(view.last_segmentation.face)


def test_of_the_finalists_about_as_good_as_the_best_the_one_nearest_the_previous_arm_is_kept(on_face):
    from armpose_gpu.matching.face import TIE, TIE_RATIO

    stage = on_face[3][0].views[0].face
    base = ap.Pose.rest().to_array()
    finalists = np.tile(base, (3, 1))
    finalists[:, ELBOW[1]] = [0.2, 1.0, 1.6]  # the right forearm at three bends
    previous = base.copy()
    previous[ELBOW[1]] = 1.55
    # one clearly best: it is kept, wherever the previous arm was
    assert stage.choose(finalists, np.array([0.05, 0.30, 0.40]), 1, previous) == 0
    # three within the band: the nearest to the previous arm
    close = np.array([0.05, 0.05 * TIE_RATIO + TIE - 1e-6, 0.06])
    assert stage.choose(finalists, close, 1, previous) == 2
    # the left arm's bends are not the right arm's: the band's nearest by the left arm is the first
    assert stage.choose(finalists, close, 0, previous) == 0


def test_a_tracked_hand_on_the_face_stays_on_it(on_face):
    """Tracking: the second frame's stage starts from, and breaks ties by, the first frame's arm."""
    poses, sides, scene, (with_face, _) = on_face
    from armpose_gpu.model import quaternion as quat

    q, s = poses[4], sides[4]
    nudged = q.copy()  # the next frame: the arm a little turned
    nudged[SHOULDER[s]] = quat.multiply(q[SHOULDER[s]], quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.03))
    with_face.reset_tracking()
    errors = []
    for pose in (q, nudged):
        shot = scene.render(pose)
        r = with_face.match_frame(shot.frame)
        assert "face_ms" in r.timings
        errors.append(wrist_error(r, shot, s))
    assert max(errors) < 8.0, errors


def test_the_face_in_the_model_scores_the_true_pose_best(on_face):
    """The stage's last word: the arm rendered with the model's face and neck, thinned and graded as the
    input is, against the whole region. The capsule scene draws the model's own face, so the truth
    scores about 0 there, and the arm turned 17 degrees about the camera's axis does not."""
    from armpose_gpu.model import quaternion as quat

    poses, sides, scene, (with_face, _) = on_face
    stage = with_face.views[0].face
    for q, s in list(zip(poses, sides))[:3]:
        with_face.reset_tracking()
        with_face.match_frame(scene.render(q).frame)
        turned = q.copy()
        turned[SHOULDER[s]] = quat.multiply(quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.3), q[SHOULDER[s]])
        sc = stage.rendered_scores(np.stack([q, turned]), s, whole_region(with_face))
        assert sc[0] < 0.02 and sc[1] > sc[0] + 0.05, sc


def test_frames_without_an_arm_on_the_face_are_left_alone(on_face):
    from conftest import frames_apart_agree

    _, _, scene, (with_face, without) = on_face
    assert frames_apart_agree(with_face, without, scene, "face_ms") >= 5


def test_face_candidates_and_finalists_must_not_be_negative():
    for bad in (dict(face_candidates=-1), dict(face_finalists=-1)):
        with pytest.raises(ValueError, match="face_candidates and face_finalists"):
            MatchConfig(**bad)


def test_the_numpy_backend_gives_the_same_pose(gpu):
    from armpose_gpu.eval.scene import SceneRenderer

    camera = default_camera((320, 240))
    poses, sides = hand_on_face_poses(BODY, 2, seed=1, library_poses=ap.PoseSet.default().poses)
    scene = SceneRenderer(camera, BODY, noise_sigma=2.0, seed=1)
    subset = ap.PoseSet(ap.PoseSet.default().poses[::8])
    got = []
    for backend in ("numpy", "wgpu"):
        m = ap.Matcher(camera, BODY, poses=subset, backend=backend)
        m.set_background(scene.background)
        rows = []
        for q in poses:
            r = m.match_frame(scene.render(q).frame)
            assert "face_ms" in r.timings
            rows.append(r.pose_array())
            m.reset_tracking()
        got.append(np.array(rows))
    np.testing.assert_allclose(got[0], got[1], atol=2e-3)
