"""Depth branches: arm poses with the same image joints (what the elbow-angle error is made of)."""

import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.depth_branches import depth_branches
from armpose_gpu.model.pose import forward_kinematics

CAMERA = default_camera((640, 480))
BODY = ap.BodyModel()


def sample_poses(n=60):
    p = ap.PoseSet.default().poses
    return p[np.random.default_rng(3).choice(len(p), n, replace=False)]


def test_branches_have_the_same_image_joints_and_the_other_arm_unchanged():
    counts = []
    for pose in sample_poses():
        for s in (0, 1):
            b = depth_branches(BODY, CAMERA, pose, s)
            counts.append(len(b))
            assert np.array_equal(b[0], pose)
            other = 1 - s
            assert np.allclose(b[:, 4 * other : 4 * other + 4], pose[4 * other : 4 * other + 4])
            assert np.allclose(b[:, 8 + other], pose[8 + other])
            j = forward_kinematics(BODY, b)[:, s]
            if len(b) == 4:  # every ray meets its sphere twice: exact
                px = CAMERA.project(j[:, :3])
                assert np.abs(px - px[0]).max() < 1e-6
            # the branches differ in 3D (at the elbow or the wrist)
            d = np.linalg.norm(j[:, None, 1:3] - j[None, :, 1:3], axis=-1).max(axis=-1)
            assert (d + np.eye(len(b)) > 1e-3).all()
            assert np.all(np.isfinite(b)) and np.all(b[:, 8 + s] >= 0)
    assert np.mean(np.array(counts) == 4) > 0.6  # most poses have four (a ray tangent to its sphere: fewer)


def test_a_branch_has_the_pose_among_its_own_branches():
    for pose in sample_poses(20):
        b = depth_branches(BODY, CAMERA, pose, 0)
        if len(b) < 4:
            continue
        back = depth_branches(BODY, CAMERA, b[3], 0)  # elbow and wrist both moved
        j0 = forward_kinematics(BODY, pose)[0, 0]
        jb = forward_kinematics(BODY, back)[:, 0]
        assert np.min(np.linalg.norm(jb[:, 1:3] - j0[1:3], axis=-1).max(axis=1)) < 1e-6
