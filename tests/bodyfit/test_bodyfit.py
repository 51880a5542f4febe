"""fit_body: the guided sequence, the motion check, the frame choice, and a fit of a body that is not the model's."""

import dataclasses

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.bodyfit import BodyFitter, guided_sequence
from armpose_gpu.bodyfit.motion import arm_directions, check_motion, diverse_frames
from armpose_gpu.bodyfit.scoring import FitFrame
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer

LENGTHS = ("shoulder_width", "shoulder_height", "upper_arm_length", "sleeve_length")


def _frames(poses, sees=True):
    """FitFrames of ``poses`` with both arms seen (no images: for the motion check and the choice)."""
    return [FitFrame(i, p, [[None, None]], [None], np.array([[sees, sees]])) for i, p in enumerate(poses)]


def test_guided_sequence_holds_what_the_fit_needs():
    poses = guided_sequence()
    assert poses.shape == (150, 10) and np.isfinite(poses).all()
    assert ap.JointLimits().contains(poses).all()
    up, _ = arm_directions(poses)
    elevation = np.degrees(np.arccos(np.clip(-up[..., 1], -1, 1)))
    flex = np.degrees(poses[:, 8:10])
    assert np.any((elevation > 80) & (flex < 10)), "a T-pose"
    assert flex.max() > 80, "bent elbows"
    assert elevation.max() > 120, "arms up"
    # the right arm is the left's mirror, a little later: the frames differ
    assert not np.allclose(ap.mirror_poses(poses)[:, :4], poses[:, :4])
    check_motion(_frames(poses[::2]), 75)  # enough motion: no error


def test_too_little_motion_is_refused_with_what_is_missing():
    still = np.tile(ap.Pose.rest().to_array(), (40, 1))
    with pytest.raises(ValueError) as err:
        check_motion(_frames(still), 40)
    text = str(err.value)
    assert "T-pose" in text and "bend the elbows" in text and "hardly changed direction" in text
    assert "docs/body-fit.md" in text
    with pytest.raises(ValueError, match="only 3 of 90 frames show an arm"):
        check_motion(_frames(guided_sequence()[:3]), 90)
    # arms down, then the T-pose: the bent elbows are what is missing
    t_pose = guided_sequence()[:30]
    with pytest.raises(ValueError) as err:
        check_motion(_frames(t_pose), 30)
    text = str(err.value)
    assert "bend the elbows" in text and "straight arm raised" not in text and "hardly changed" not in text


def test_diverse_frames_spread_over_the_motion():
    poses = guided_sequence()
    frames = _frames(poses)
    chosen = diverse_frames(frames, 12)
    idx = [f.index for f in chosen]
    assert len(idx) == 12 and idx == sorted(idx) and len(set(idx)) == 12
    # every movement of the sequence is represented: no two chosen frames are nearly the same pose
    up, fore = arm_directions(poses[idx])
    feat = np.concatenate([up.reshape(12, -1), fore.reshape(12, -1)], axis=1)
    d = np.linalg.norm(feat[:, None] - feat[None], axis=-1) + np.eye(12) * 9
    assert d.min() > 0.2
    assert diverse_frames(frames[:5], 12) == frames[:5]


def test_bad_options_are_refused(gpu):
    cam = default_camera((320, 240))
    bg = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(ValueError, match="frames must be an integer >= 4"):
        BodyFitter(cam, bg, frames=2)
    with pytest.raises(ValueError, match="initial must be an armpose_gpu.BodyModel"):
        BodyFitter(cam, bg, initial={"upper_arm_length": 0.3})
    with pytest.raises(ValueError, match="tolerance must be in metres"):
        BodyFitter(cam, bg, tolerance=1.0)


@pytest.fixture(scope="module")
def subject():
    """A subject whose lengths and radii are not the model's, and the guided sequence of them (every
    2nd frame of 5 s at 30 frames/s, as the fit matches them)."""
    body = dataclasses.replace(
        ap.BodyModel(),
        shoulder_width=0.40,
        shoulder_height=0.52,
        upper_arm_length=0.31,
        forearm_length=0.24,
        sleeve_length=0.11,
        upper_arm_radius=0.05,
        forearm_radius=0.042,
        hand_radius=0.036,
        name="subject",
    )
    camera = default_camera((640, 480))
    scene = SceneRenderer(camera, body, seed=5)
    frames = [scene.render(p).frame for p in guided_sequence()[::2]]
    return body, camera, scene, frames


@pytest.mark.slow
def test_fit_recovers_a_known_body(gpu, subject):
    body, camera, scene, frames = subject
    report = BodyFitter(camera, scene.background, stride=1, working_width=320).fit(frames)
    fitted = report.body
    for name in LENGTHS:
        # the sleeve by the score fits where the segmented skin begins, 0.5-2 cm past the shirt's
        # edge (docs/benchmarks.md, "Body fit"), at half the resolution here: 2.5 cm
        tol = 0.025 if name == "sleeve_length" else 0.015
        assert abs(getattr(fitted, name) - getattr(body, name)) < tol, (name, getattr(fitted, name))
    reach = fitted.upper_arm_length + fitted.forearm_length + fitted.hand_length
    assert abs(reach - body.arm_length) < 0.015
    for name in ("upper_arm_radius", "forearm_radius"):
        assert abs(getattr(fitted, name) / getattr(body, name) - 1) < 0.15, name
    assert report.score_after < report.score_before
    by_name = {p.name: p for p in report.parameters}
    # the shoulders, the reach and the elbow measured from the image (lines and bends), not guessed
    assert by_name["shoulder_width"].how == "lines of the straight arms"
    assert by_name["upper_arm_length"].how == "reach of the straight arms; elbow of the bent arms"
    assert set(by_name) >= set(LENGTHS) | {"forearm_length", "hand_length", "forearm_radius", "head_width"}
    assert all(p.uncertainty > 0 for p in report.parameters if np.isfinite(p.uncertainty))
    assert len(report.frames_used) == 16 and report.frames_given == len(frames)
    # the report's table and JSON carry every parameter
    assert "upper_arm_length" in report.table() and report.to_dict()["body"] == fitted.to_dict()
    ap.BodyModel.from_dict(fitted.to_dict())  # a valid body


def test_fit_refuses_a_still_subject(gpu, subject):
    body, camera, scene, _ = subject
    still = [scene.render(ap.Pose.rest().to_array()).frame] * 24
    with pytest.raises(ValueError, match="not enough motion to fit the body: no frame with a straight arm raised"):
        ap.fit_body(camera, still, scene.background)


def test_the_reach_bound_of_several_views_is_the_largest_of_theirs(gpu):
    """Each view's straight-arm silhouette end bounds the reach from below in its own camera; with two
    views the bound is the largest over both, and no longer than the arm (measure.reach_from_lines)."""
    from armpose_gpu.bodyfit.fitter import _shoulder_joints
    from armpose_gpu.bodyfit.measure import reach_from_lines
    from armpose_gpu.eval.multiview import MultiViewScene
    from armpose_gpu.eval.rigs import rig

    body = ap.BodyModel()
    cams = list(rig("front+45", (640, 480)).cameras)
    scene = MultiViewScene.capsules(cams, body, noise_sigma=2.0, seed=3)
    frames = [scene.render(p).frames for p in guided_sequence()[::6]]
    fitter = BodyFitter(cams, scene.backgrounds, stride=1)
    candidates, _ = fitter._match(frames)
    views = [v.work_camera for v in fitter.matcher.views]
    shoulders = _shoulder_joints(body)
    one = reach_from_lines(views[0], candidates, shoulders)
    both = reach_from_lines(views, candidates, shoulders)
    assert one is not None and both is not None
    assert one[0] <= both[0] < body.arm_length + 0.005
    assert sum(both[2].values()) > sum(one[2].values())  # the second view's straight arms count too
