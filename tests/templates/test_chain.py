"""The operator chain's helpers on their own: the working scale that fits the thinning kernel's memory."""

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.gpu.bitmask import words_for
from armpose_gpu.gpu.morphology import MAX_WINDOW_WORDS
from armpose_gpu.templates.chain import ChainParams, arm_windows, fit_working_scale

BODY = ap.BodyModel()
POSES = ap.PoseSet(ap.PoseSet.default().poses[::20])


def test_a_distant_camera_keeps_its_working_scale():
    cam = default_camera((640, 480))
    scale, work, params = fit_working_scale(cam, BODY, POSES, 0.5)
    assert scale == 0.5
    assert work.image_size == (320, 240)
    assert params == ChainParams.for_width(320)


def test_a_close_camera_is_scaled_down_until_every_arm_window_fits():
    cam = ap.Camera.look_at(eye=(0, 0.55, 1.3), target=(0, 0.5, 0), image_size=(1280, 960), fov_y_deg=60)
    scale, work, params = fit_working_scale(cam, BODY, POSES, 0.5)
    assert scale < 0.5
    assert work.image_size[0] < 640
    assert params == ChainParams.for_width(work.image_size[0])
    for side in (0, 1):
        w = arm_windows(work, BODY, POSES.poses, side, params.margin)
        wh = w[:, 2:] - w[:, :2]
        assert max(words_for(a) * b for a, b in wh) <= 0.9 * MAX_WINDOW_WORDS
