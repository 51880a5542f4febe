"""An arm in contact with the body or the other arm, one camera (issue 16): a hand on the other shoulder,
a forearm across the torso, both forearms across it. Each pose is matched from scratch (no previous
frame) with the joint stage (MatchConfig.joint) and the face stage, and with each arm matched alone on
its part of the region (joint=False, face=False: the code before issue 16). The poses come from
armpose_gpu.eval.contact (inverse kinematics, within 5 cm of the pose set); the numbers in the
docstrings are of the 8 poses each test draws, capsule scene, 640x480."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.contact import crossed_arms_poses, forearm_across_poses, forearm_gap, hand_on_shoulder_poses
from armpose_gpu.matching.config import MatchConfig
from armpose_gpu.model.pose import forward_kinematics

CAMERA = default_camera((640, 480))
BODY = ap.BodyModel()
POSE_SET = ap.PoseSet.default().poses


@pytest.fixture(scope="module")
def matchers(gpu):
    """The capsule scene, and matchers with the joint and face stages and without them."""
    from armpose_gpu.eval.scene import SceneRenderer

    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=1)
    out = []
    for staged in (True, False):
        m = ap.Matcher(CAMERA, BODY, config=MatchConfig(joint=staged, face=staged))
        m.set_background(scene.background)
        out.append(m)
    return scene, out


def wrist_errors(scene, matcher, poses, arms) -> np.ndarray:
    """The wrist 2D error (px) of each pose's arms ``arms[i]`` (a tuple), each pose matched alone."""
    out = []
    for pose, which in zip(poses, arms):
        shot = scene.render(pose)
        matcher.reset_tracking()
        r = matcher.match_frame(shot.frame)
        for s in which:
            a = r.arms[s]
            err = np.linalg.norm(np.asarray(a.joints2d["wrist"]) - shot.joints2d[s, 2]) if a.found else np.inf
            out.append(float(err))
    return np.array(out)


def holds_only_jointly(matchers, poses, arms, holds) -> None:
    """The wrist errors of ``arms`` in ``poses`` meet ``holds`` with the joint and face stages, and not with
    each arm matched alone."""
    scene, (staged, alone) = matchers
    e = wrist_errors(scene, staged, poses, arms)
    assert holds(e), np.round(e, 1)
    before = wrist_errors(scene, alone, poses, arms)
    assert not holds(before), np.round(before, 1)


def test_the_poses_are_the_contacts():
    body = BODY
    poses, sides = hand_on_shoulder_poses(body, 6, seed=2)
    assert len(poses) == 6
    for pose, s in zip(poses, sides):
        j = forward_kinematics(body, pose[None])[0]
        other = np.array(body.shoulder_position("right" if s == 0 else "left"))
        hand = (j[s, 2] + j[s, 3]) / 2
        reach = min(
            np.linalg.norm(p - other) for p in (j[s, 2] + t * (j[s, 3] - j[s, 2]) for t in np.linspace(0, 1, 9))
        )
        assert reach < 0.2 and hand[2] > 0.05  # a hand at the other shoulder's front (drawn within 18 cm)
    poses, sides = forearm_across_poses(body, 6, seed=2)
    assert len(poses) == 6
    for pose, s in zip(poses, sides):
        j = forward_kinematics(body, pose[None])[0, s]
        d = (j[2] - j[1]) / body.forearm_length
        sign = 1.0 if s == 0 else -1.0
        assert -sign * d[0] > 0.7 and abs(d[1]) < 0.35  # level and across
        assert -sign * j[2, 0] > -0.03 and j[2, 2] > 0.1  # the wrist at or past the midline, in front
    poses, _ = crossed_arms_poses(body, 3, seed=2)
    assert len(poses) == 3
    for pose in poses:
        j = forward_kinematics(body, pose[None])[0]
        assert j[0, 2, 0] < 0.03 and j[1, 2, 0] > -0.03  # each wrist at or past the midline
        assert forearm_gap(body, pose) >= 0  # the forearms do not pass through each other


def test_a_hand_on_the_other_shoulder_is_found_on_it(matchers):
    """Jointly: the wrist 2.6 px median, 8 of 8 within 10 px. Each arm alone on its part: 8.2 px median,
    4 of 8 (the hand's part goes to the face, or the crossing forearm to the other arm)."""
    poses, sides = hand_on_shoulder_poses(BODY, 8, seed=3, library_poses=POSE_SET)
    arms = [(int(s),) for s in sides]
    holds_only_jointly(matchers, poses, arms, lambda e: np.median(e) < 4.0 and np.sum(e < 10.0) >= 7)


def test_a_forearm_across_the_torso_is_found_across_it(matchers):
    """Jointly: 8.1 px median, 8 of 8 within 16 px. Alone: 32.7 px, none (the forearm reaches the other
    arm, and the split gives the crossing part away)."""
    poses, sides = forearm_across_poses(BODY, 8, seed=3, library_poses=POSE_SET)
    arms = [(int(s),) for s in sides]
    holds_only_jointly(matchers, poses, arms, lambda e: np.median(e) < 12.0 and np.sum(e < 16.0) >= 6)


def test_crossed_forearms_are_both_found_nearer(matchers):
    """Both wrists of 8 poses: jointly 14.7 px median, alone 18.8 px. Nearer, barely: issue 16's 5 px
    median is far where the arms cross (each wrist lies at the other arm's elbow, in one region; 6 of 16
    wrists are 18-56 px off either way)."""
    poses, _ = crossed_arms_poses(BODY, 8, seed=3, library_poses=POSE_SET)
    holds_only_jointly(matchers, poses, [(0, 1)] * len(poses), lambda e: np.median(e) < 17.0)
