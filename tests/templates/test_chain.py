"""The operator chain's helpers on their own: the working scale that fits the thinning kernel's memory, the
crops of a rendered batch."""

import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.gpu.bitmask import words_for
from armpose_gpu.gpu.morphology import MAX_WINDOW_WORDS
from armpose_gpu.templates.chain import ChainParams, arm_windows, crop_nonzero, crops_in_windows, fit_working_scale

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


def test_crops_of_a_batch_are_each_items_own_crop():
    """crops_in_windows (the batch at once) gives crop_nonzero of each item cut to its window, also for an
    empty item and for values beyond an item's window (a window clipped at the image's edge)."""
    rng = np.random.default_rng(4)
    graded = np.zeros((5, 20, 30), np.uint8)
    win = np.array([[3, 4, 33, 24], [0, 0, 12, 9], [7, 1, 27, 21], [50, 60, 80, 80], [1, 2, 21, 22]])
    graded[0, 5:9, 10:20] = rng.integers(1, 255, (4, 10))
    graded[1, 2:5, 3:8] = 200  # inside its 12 x 9 window
    graded[1, 3, 20:25] = 90  # beyond its window: cut off
    graded[1, 15, 2] = 90
    graded[2, 0, 0] = 1
    graded[2, 19, 19] = 5
    graded[4, 1:3, 25:29] = 7  # only beyond its 20 x 20 window: nothing left
    got = crops_in_windows(graded, win)
    for i, crop in enumerate(got):
        x0, y0, x1, y1 = win[i]
        want = crop_nonzero(graded[i, : y1 - y0, : x1 - x0], int(x0), int(y0))
        assert crop.bbox == want.bbox
        np.testing.assert_array_equal(crop.image, want.image)
    assert got[3].image.shape == (0, 0) and got[4].image.shape == (0, 0)
    assert got[1].bbox == (3, 2, 8, 5)
