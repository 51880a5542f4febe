"""The named camera rigs (eval/rigs.py) and the same pose rendered in every view (eval/multiview.py)."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.multiview import MultiViewScene, view_seed
from armpose_gpu.eval.rigs import RIG_NAMES, rig
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model import quaternion as quat
from armpose_gpu.model.solids import Label
from armpose_gpu.templates.library import check_subject_in_view

BODY = ap.BodyModel()


def reach_points(body: ap.BodyModel, n: int = 2000) -> np.ndarray:
    """Points on the spheres the arms can reach (shoulder + upper arm + forearm + hand, any direction)."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    reach = body.upper_arm_length + body.forearm_length + body.hand_length
    return np.concatenate([np.asarray(body.shoulder_position(s)) + reach * d for s in ("left", "right")])


def extreme_poses() -> np.ndarray:
    """Straight arms pointing forward, sideways, up and down, and the shipped pose set's every joint."""
    rows = []
    for axis, angle in (([-1.0, 0, 0], np.pi / 2), ([-1.0, 0, 0], np.pi), ([0, 0, 1.0], np.pi / 2), ([0, 0, 1.0], 0)):
        ql = quat.canonical(quat.from_axis_angle(np.array(axis), angle))
        qr = quat.canonical(quat.from_axis_angle(np.array(axis) * [1, 1, -1], angle))
        rows.append(np.concatenate([ql, qr, [0.0, 0.0]]))
    return np.concatenate([np.array(rows), ap.PoseSet.default().poses])


def test_every_rig_is_named_and_has_its_views():
    assert RIG_NAMES == ("front", "front+45", "three", "stereo")
    assert [len(rig(n)) for n in RIG_NAMES] == [1, 2, 3, 2]
    with pytest.raises(ValueError, match="unknown rig 'side'.*front\\+45"):
        rig("side")


def test_front_is_the_default_camera_so_one_camera_stays_as_it_was():
    assert rig("front").cameras == (default_camera((640, 480)),)
    assert rig("front+45").cameras[0] == default_camera((640, 480))
    assert rig("front", (320, 240)).cameras[0] == default_camera((320, 240))


def test_the_side_cameras_are_45_degrees_around_and_a_little_higher():
    front, left = rig("front+45").cameras
    _, _, right = rig("three").cameras
    for cam, sign in ((left, 1), (right, -1)):
        eye = cam.center
        azimuth = np.degrees(np.arctan2(eye[0], eye[2]))
        assert azimuth == pytest.approx(45.0 * sign, abs=1e-6)
        assert 0.2 < eye[1] - front.center[1] < 0.5
        assert np.hypot(eye[0], eye[2]) == pytest.approx(2.2)


def test_the_stereo_pair_is_12_cm_apart_with_parallel_axes():
    a, b = rig("stereo").cameras
    assert np.linalg.norm(b.center - a.center) == pytest.approx(0.12)
    assert b.center[0] > a.center[0]
    ra, rb = a.decompose()[1], b.decompose()[1]
    np.testing.assert_allclose(ra, rb, atol=1e-12)
    np.testing.assert_allclose((a.center + b.center) / 2, default_camera().center, atol=1e-12)


@pytest.mark.parametrize("name", RIG_NAMES)
def test_every_camera_sees_the_arms_whole_reach_at_640x480(name):
    pts = np.concatenate([reach_points(BODY), ap.forward_kinematics(BODY, extreme_poses()).reshape(-1, 3)])
    for v, cam in enumerate(rig(name).cameras):
        check_subject_in_view(cam, BODY)  # raises if it does not
        assert cam.depth(pts).min() > 1.0, (name, v)
        px = cam.project(pts)
        r = cam.sphere_radius_px(pts, np.full(len(pts), BODY.upper_arm_radius))
        w, h = cam.image_size
        assert (px[:, 0] - r).min() >= 0 and (px[:, 0] + r).max() < w, (name, v)
        assert (px[:, 1] - r).min() >= 0 and (px[:, 1] + r).max() < h, (name, v)


def test_a_multiview_scene_renders_the_pose_in_every_view_with_its_own_background():
    cams = rig("front+45", (160, 120)).cameras
    scene = MultiViewScene.capsules(cams, BODY, noise_sigma=2.0, seed=5)
    pose = ap.PoseSet.default().poses[10]
    mv = scene.render(pose)
    assert len(mv.frames) == len(mv.backgrounds) == len(mv.joints2d) == len(mv.labels) == 2
    for v, cam in enumerate(cams):
        assert mv.frames[v].shape == mv.backgrounds[v].shape == (120, 160, 3)
        np.testing.assert_allclose(mv.joints2d[v], cam.project(ap.forward_kinematics(BODY, pose)[0]))
        np.testing.assert_allclose(mv.joints2d[v], mv.views[v].joints2d)
        assert mv.visible(v) == (True, True)
    np.testing.assert_allclose(mv.joints3d, ap.forward_kinematics(BODY, pose)[0])
    # each view its own background texture and noise; the same subject seen from elsewhere
    assert np.abs(mv.backgrounds[0].astype(int) - mv.backgrounds[1].astype(int)).mean() > 5
    assert not np.array_equal(mv.labels[0], mv.labels[1])
    assert all(a is b for a, b in zip(mv.backgrounds, scene.backgrounds))


def test_view_0_renders_exactly_as_one_camera_did():
    cam = default_camera((160, 120))
    pose = ap.PoseSet.default().poses[3]
    alone = SceneRenderer(cam, BODY, noise_sigma=2.0, seed=11)
    scene = MultiViewScene.capsules([cam, rig("front+45", (160, 120)).cameras[1]], BODY, noise_sigma=2.0, seed=11)
    assert view_seed(11, 0) == 11
    np.testing.assert_array_equal(scene.backgrounds[0], alone.background)
    np.testing.assert_array_equal(scene.render(pose).frames[0], alone.render(pose).frame)


def test_a_view_that_does_not_see_an_arm_says_so():
    cam = default_camera((160, 120))
    scene = MultiViewScene.capsules([cam], BODY, noise_sigma=0.0)
    mv = scene.render(ap.PoseSet.default().poses[0])
    # a labels image without the left arm: that view does not see it, and neither does any
    mv.labels[0] = np.where(mv.labels[0] == Label.LEFT, Label.SHIRT, mv.labels[0]).astype(np.uint8)
    assert mv.visible(0) == (False, True) and mv.visible_any() == (False, True)


def test_a_multiview_scene_needs_renderers():
    with pytest.raises(ValueError, match="at least one"):
        MultiViewScene([])
    with pytest.raises(ValueError, match="not a renderer"):
        MultiViewScene([object()])
