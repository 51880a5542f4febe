"""The pose array's named layout and the inverse kinematics of one arm."""

import numpy as np

import armpose_gpu as ap
from armpose_gpu.model.pose import ARM, ELBOW, POSE_WIDTH, SHOULDER, arm_from_directions, arm_mask, forward_kinematics

from conftest import random_poses


def test_the_layout_covers_every_column_once_and_matches_pose():
    cols = np.concatenate([ARM[0], ARM[1]])
    assert sorted(cols) == list(range(POSE_WIDTH))
    for s in (0, 1):
        assert list(ARM[s]) == [*range(POSE_WIDTH)[SHOULDER[s]], ELBOW[s]]
    pose = ap.Pose.from_array(np.r_[1.0, 0, 0, 0, 0, 1.0, 0, 0, 0.3, 0.7])
    row = pose.to_array()
    np.testing.assert_array_equal(row[SHOULDER[0]], pose.left_shoulder)
    np.testing.assert_array_equal(row[SHOULDER[1]], pose.right_shoulder)
    assert row[ELBOW[0]] == pose.left_elbow and row[ELBOW[1]] == pose.right_elbow


def test_arm_mask_selects_whole_arms():
    assert not arm_mask(False, False).any() and arm_mask(True, True).all()
    m = arm_mask(True, False)
    assert m[ARM[0]].all() and not m[ARM[1]].any()


def test_arm_from_directions_inverts_forward_kinematics():
    body = ap.BodyModel()
    poses = random_poses(200, seed=3)
    j = forward_kinematics(body, poses)  # (N, 2, 4, 3)
    for s in (0, 1):
        upper = j[:, s, 1] - j[:, s, 0]
        fore = j[:, s, 2] - j[:, s, 1]
        upper /= np.linalg.norm(upper, axis=-1, keepdims=True)
        fore /= np.linalg.norm(fore, axis=-1, keepdims=True)
        q, flex = arm_from_directions(upper, fore)
        bent = poses[:, ELBOW[s]] > 0.05
        np.testing.assert_allclose(flex, np.abs(poses[:, ELBOW[s]]), atol=1e-6)
        back = poses.copy()
        back[:, SHOULDER[s]], back[:, ELBOW[s]] = q, flex
        # a bent arm's joints are recovered exactly (a straight arm's twist is undetermined)
        np.testing.assert_allclose(forward_kinematics(body, back)[bent, s], j[bent, s], atol=1e-6)


def test_a_straight_arm_keeps_the_hinted_twist():
    down = np.array([[0.0, -1.0, 0.0]])
    hint = np.array([[np.cos(0.4), 0.0, np.sin(0.4), 0.0]])  # a twist of 0.8 rad about Y
    q, flex = arm_from_directions(down, down, twist_hint=hint, straight_tol=1e-3)
    assert flex[0] == 0.0
    np.testing.assert_allclose(q, hint, atol=1e-9)
    q0, _ = arm_from_directions(down, down)  # no hint: the swing alone (identity here)
    np.testing.assert_allclose(q0, [[1.0, 0.0, 0.0, 0.0]], atol=1e-12)
