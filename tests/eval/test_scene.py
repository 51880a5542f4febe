import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer, procedural_motion
from armpose_gpu.model.solids import Label


@pytest.fixture(scope="module")
def scene():
    return SceneRenderer(default_camera((320, 240)), noise_sigma=2.0, seed=3)


def test_frame_background_and_truth(scene):
    poses = procedural_motion(5, seed=2)
    frames = list(scene.render_sequence(poses))
    assert len(frames) == 5
    f = frames[0]
    assert f.frame.shape == scene.background.shape == (240, 320, 3)
    assert f.frame.dtype == np.uint8
    np.testing.assert_allclose(f.joints2d, scene.camera.project(f.joints3d))
    np.testing.assert_allclose(f.joints3d, ap.forward_kinematics(scene.body, poses[0])[0])
    assert (f.labels == Label.LEFT).sum() > 100 and (f.labels == Label.RIGHT).sum() > 100


def test_skin_is_brighter_than_background_and_shirt_is_dark(scene):
    f = scene.render(procedural_motion(1, seed=5)[0])
    grey = f.frame.astype(float).mean(axis=2)
    skin = grey[(f.labels == Label.LEFT) | (f.labels == Label.RIGHT) | (f.labels == Label.FACE)]
    shirt = grey[f.labels == Label.SHIRT]
    back = grey[f.labels == Label.BACKGROUND]
    assert np.percentile(skin, 5) > np.percentile(back, 99)
    assert np.percentile(shirt, 95) < 40
    # outside the body the frame is the background plus noise
    diff = np.abs(f.frame.astype(int) - scene.background.astype(int))[f.labels == Label.BACKGROUND]
    assert diff.mean() < 4


def test_procedural_motion_is_smooth_and_within_limits():
    p = procedural_motion(120, seed=1)
    assert ap.JointLimits().contains(p).all()
    j = ap.forward_kinematics(ap.BodyModel(), p)
    step = np.linalg.norm(np.diff(j[:, :, 2], axis=0), axis=-1)
    assert step.max() < 0.1  # under 3 m/s at 30 fps


def test_camera_without_size_is_refused():
    cam = ap.Camera(default_camera().C)
    with pytest.raises(ValueError, match="image_size"):
        SceneRenderer(cam)
