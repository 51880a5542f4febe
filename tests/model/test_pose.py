import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.model import quaternion as quat
from armpose_gpu.model.pose import JOINTS, SIDES, as_pose_array, swing_twist

from conftest import random_poses

BODY = ap.BodyModel()


def test_identity_pose_hangs_arms_straight_down():
    j = ap.forward_kinematics(BODY, ap.Pose.rest())[0]
    for s, side in enumerate(SIDES):
        sh = np.array(BODY.shoulder_position(side))
        np.testing.assert_allclose(j[s, 0], sh)
        down = np.array([0, -1.0, 0])
        np.testing.assert_allclose(j[s, 1], sh + BODY.upper_arm_length * down, atol=1e-12)
        np.testing.assert_allclose(j[s, 3], sh + BODY.arm_length * down, atol=1e-12)


def test_ninety_degrees_of_elbow_flexion_points_forearm_forward():
    pose = ap.Pose(np.array([1.0, 0, 0, 0]), np.array([1.0, 0, 0, 0]), np.pi / 2, np.pi / 2)
    j = ap.forward_kinematics(BODY, pose)[0]
    for s in range(2):
        fore = j[s, 2] - j[s, 1]
        np.testing.assert_allclose(fore / np.linalg.norm(fore), [0, 0, 1], atol=1e-12)


def test_bone_lengths_are_kept_for_any_pose():
    j = ap.forward_kinematics(BODY, random_poses(200))
    np.testing.assert_allclose(np.linalg.norm(j[:, :, 1] - j[:, :, 0], axis=-1), BODY.upper_arm_length)
    np.testing.assert_allclose(np.linalg.norm(j[:, :, 2] - j[:, :, 1], axis=-1), BODY.forearm_length)
    np.testing.assert_allclose(np.linalg.norm(j[:, :, 3] - j[:, :, 2], axis=-1), BODY.hand_length)


def test_elbow_angle_is_the_angle_between_the_links():
    p = random_poses(100, seed=3)
    j = ap.forward_kinematics(BODY, p)
    u = j[:, :, 1] - j[:, :, 0]
    f = j[:, :, 2] - j[:, :, 1]
    cos = np.sum(u * f, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(f, axis=-1)
    np.testing.assert_allclose(np.arccos(np.clip(cos, -1, 1)), p[:, 8:10], atol=1e-9)


def test_mirror_reflects_joints_through_the_mid_plane():
    p = random_poses(50, seed=1)
    j = ap.forward_kinematics(BODY, p)
    jm = ap.forward_kinematics(BODY, ap.mirror_poses(p))
    flip = np.array([-1.0, 1, 1])
    np.testing.assert_allclose(jm[:, 0], j[:, 1] * flip, atol=1e-12)
    np.testing.assert_allclose(jm[:, 1], j[:, 0] * flip, atol=1e-12)
    np.testing.assert_allclose(ap.mirror_poses(ap.mirror_poses(p)), p, atol=1e-12)


def test_pose_array_round_trip_and_normalisation():
    pose = ap.Pose(np.array([2.0, 0, 0, 0]), np.array([0, 0, 0, 3.0]), 0.5, 1.0)
    np.testing.assert_allclose(pose.left_shoulder, [1, 0, 0, 0])
    again = ap.Pose.from_array(pose.to_array())
    np.testing.assert_allclose(again.to_array(), pose.to_array())
    assert as_pose_array([pose, pose]).shape == (2, 10)


def test_swing_twist_recovers_the_parts():
    rng = np.random.default_rng(4)
    twist = rng.uniform(-3, 3, 100)
    swing_axis = np.stack([rng.normal(size=100), np.zeros(100), rng.normal(size=100)], 1)
    swing_angle = rng.uniform(0, 3, 100)
    q = quat.multiply(quat.from_axis_angle(swing_axis, swing_angle), quat.from_axis_angle([0, -1.0, 0], twist))
    s, t = swing_twist(q)
    np.testing.assert_allclose(s, swing_angle, atol=1e-9)
    np.testing.assert_allclose(t, twist, atol=1e-9)


def test_joint_limits():
    limits = ap.JointLimits()
    p = np.tile(ap.Pose.rest().to_array(), (3, 1))
    p[1, 8] = np.radians(170)  # elbow beyond its limit
    p[2, 4:8] = quat.from_axis_angle([0, -1.0, 0], np.radians(170))  # twisted too far
    assert limits.contains(p).tolist() == [True, False, False]
    assert limits.clip(p)[1, 8] == pytest.approx(limits.elbow_max)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(left_shoulder=[0, 0, 0, 0]), "unit quaternion"),
        (dict(left_shoulder=[1, 0, 0]), r"shape \(4,\)"),
        (dict(left_elbow=float("nan")), "NaN"),
    ],
)
def test_bad_pose_raises_clear_errors(kwargs, match):
    args = dict(left_shoulder=[1, 0, 0, 0], right_shoulder=[1, 0, 0, 0], left_elbow=0.0, right_elbow=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ap.Pose(**args)


def test_bad_pose_arrays():
    with pytest.raises(ValueError, match=r"shape \(N, 10\)"):
        as_pose_array(np.zeros((3, 8)))
    with pytest.raises(ValueError, match="NaN"):
        as_pose_array(np.full((1, 10), np.nan))
    assert len(JOINTS) == 4


def test_shoulder_angles_read_as_a_person_would():
    from armpose_gpu.model.pose import arm_from_directions, mirror_poses, shoulder_angles

    def both(up, twist_deg=0.0):
        q, flex = arm_from_directions(np.array([up], float), np.array([up], float))
        twist = quat.from_axis_angle(np.array([0.0, -1.0, 0.0]), np.radians(twist_deg))
        p = ap.Pose.rest().to_array().copy()
        p[0:4] = quat.multiply(q[0], twist)  # the twist about the hanging arm comes first
        p[8] = flex[0]
        m = mirror_poses(p[None])[0]
        p[4:8], p[9] = m[4:8], m[9]
        return p

    cases = {
        (1, 0, 0): (90, 0),  # straight out to the side
        (0, 0, 1): (90, 90),  # forward
        (1, 0, -1): (90, -45),  # back and out
        (1, -1, 1): (54.7356, 45),
    }
    for up, (elevation, azimuth) in cases.items():
        got = shoulder_angles(both(up, 30.0))
        # the same for both arms (the right arm is the left's mirror image)
        np.testing.assert_allclose(got[0, 0], [elevation, azimuth, 30.0], atol=1e-3)
        np.testing.assert_allclose(got[0, 1], got[0, 0], atol=1e-9)
    hanging = shoulder_angles(ap.Pose.rest().to_array())
    assert np.allclose(hanging[0, :, 0], 0.0) and np.isnan(hanging[0, :, 1]).all()
    missing = ap.Pose.rest().to_array().copy()
    missing[4:8] = np.nan
    got = shoulder_angles(missing)
    assert np.isfinite(got[0, 0, 0]) and np.isnan(got[0, 1]).all()


def test_forward_kinematics_is_the_rotation_of_the_rest_arm():
    """The two columns of R the arm uses, for both arms at once, against R = quat.to_matrix(q) per side
    applied to the rest direction and to the bent forearm (unnormalised quaternions too)."""
    p = random_poses(300, seed=4)
    p[:, :8] *= np.random.default_rng(4).uniform(0.2, 3.0, (300, 1))
    body = ap.BodyModel(shoulder_width=0.41, shoulder_height=0.5, upper_arm_length=0.31, forearm_length=0.24)
    got = ap.forward_kinematics(body, p)
    for s, side in enumerate(SIDES):
        rot = quat.to_matrix(p[:, 4 * s : 4 * s + 4])
        e = p[:, 8 + s]
        upper = rot @ np.array([0.0, -1.0, 0.0])
        fore = np.einsum("nij,nj->ni", rot, np.stack([np.zeros_like(e), -np.cos(e), np.sin(e)], axis=1))
        shoulder = np.array(body.shoulder_position(side))
        elbow = shoulder + body.upper_arm_length * upper
        wrist = elbow + body.forearm_length * fore
        want = np.stack([np.broadcast_to(shoulder, elbow.shape), elbow, wrist, wrist + body.hand_length * fore], axis=1)
        np.testing.assert_allclose(got[:, s], want, atol=1e-12)


def test_as_pose_array_twice_is_once():
    """A pose passed through twice is the same pose to the last bit (the visibility memo keys on its bytes)."""
    p = np.random.default_rng(5).normal(size=(2000, 10))
    once = as_pose_array(p)
    np.testing.assert_array_equal(as_pose_array(once), once)
    np.testing.assert_allclose(np.linalg.norm(once[:, :4], axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(once[:, 4:8], axis=1), 1.0, atol=1e-15)
