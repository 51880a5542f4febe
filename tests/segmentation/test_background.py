"""The background model: a median of frames, its noise, and the adaptation that never learns the subject."""

import numpy as np
import pytest

from armpose_gpu.camera import Camera, default_camera
from armpose_gpu.segmentation import BackgroundModel, estimate_noise_sigma


def noisy(sigma, n, seed=0, shape=(60, 80, 3)):
    rng = np.random.default_rng(seed)
    return [np.clip(np.rint(100 + sigma * rng.standard_normal(shape)), 0, 255).astype(np.uint8) for _ in range(n)]


def test_the_median_of_frames_drops_what_passes_by():
    frames = [np.full((60, 80, 3), 100, np.uint8) for _ in range(3)]
    frames[1][10:20, 10:20] = 250  # someone walking through one frame
    bg = BackgroundModel(frames)
    assert np.all(bg.image == 100) and bg.size == (80, 60)
    assert bg.noise_sigma == 0.0  # the median per-pixel spread


def test_noise_from_several_frames_or_from_one():
    assert 3.5 < BackgroundModel(noisy(5.0, 5)).noise_sigma < 5.5  # the median per-pixel spread of 5 samples
    single = noisy(5.0, 1)[0]
    # one frame: the grey image's noise, which the channels' mix averages down to about 0.67 sigma
    assert 2.8 < BackgroundModel(single).noise_sigma < 4.0
    assert BackgroundModel(single).image is not single  # a copy
    assert estimate_noise_sigma(np.full((50, 50), 80.0)) == pytest.approx(0.0)
    assert estimate_noise_sigma(np.zeros((2, 50))) == 0.0


def test_resized_has_less_noise_per_pixel():
    bg = BackgroundModel(noisy(4.0, 1)[0])
    assert bg.resized(bg.size) is bg
    half = bg.resized((40, 30))
    assert half.size == (40, 30) and half.noise_sigma == pytest.approx(bg.noise_sigma / 2)


def test_undistorted_is_the_ideal_cameras_background_with_the_same_noise():
    cam = default_camera((80, 60))
    lens = Camera(cam.C, image_size=cam.image_size, distortion=(-0.3, 0.1, 0.0, 0.0, 0.0))
    bg = BackgroundModel(noisy(4.0, 3), adapt_rate=0.2)
    ideal = bg.undistorted(lens)
    np.testing.assert_array_equal(ideal.image, lens.undistort_image(bg.image))
    assert not np.array_equal(ideal.image, bg.image)
    assert (ideal.noise_sigma, ideal.adapt_rate) == (bg.noise_sigma, bg.adapt_rate)
    ideal.update(np.zeros((60, 80, 3), np.uint8), np.zeros((60, 80), bool))  # adapts its own image only
    assert not np.array_equal(ideal.image, lens.undistort_image(bg.image))
    np.testing.assert_array_equal(bg.image, np.median(np.stack(noisy(4.0, 3)), axis=0).astype(np.uint8))


def test_adaptation_follows_the_light_but_not_the_subject():
    bg = BackgroundModel(np.full((60, 80, 3), 100, np.uint8), adapt_rate=0.5)
    brighter = np.full((60, 80, 3), 120, np.uint8)
    subject = np.zeros((60, 80), bool)
    subject[20:30, 30:40] = True
    bg.update(brighter, subject)
    assert np.all(bg.image[:, :15] == 110)  # halfway, far from the subject
    assert np.all(bg.image[13:37, 23:47] == 100)  # the subject and 7 px around it are kept
    still = BackgroundModel(np.full((60, 80, 3), 100, np.uint8))
    still.update(brighter, subject)
    assert np.all(still.image == 100)  # adapt_rate 0: fixed


def test_each_segmenter_adapts_its_own_copy_and_the_callers_model_stays_as_given(gpu):
    """An adaptive model given to several cameras' segmenters (or kept by the caller) is not blended with
    any camera's frames: each segmenter adapts a copy of its own."""
    import armpose_gpu as ap
    from armpose_gpu.segmentation import Segmenter

    camera = default_camera((80, 60))
    given = BackgroundModel(np.full((60, 80, 3), 100, np.uint8), adapt_rate=0.5)
    segs = [Segmenter(camera, ap.BodyModel()) for _ in range(2)]
    for seg in segs:
        seg.set_background(given)
    segs[0].segment(np.full((60, 80, 3), 103, np.uint8))  # a little brighter, in the first camera only
    assert np.all(given.image == 100) and np.all(given._float == 100)
    assert segs[0]._bg_work.image.mean() > 100 and np.all(segs[1]._bg_work.image == 100)
    copy = given.copy()
    assert copy.image is not given.image and (copy.noise_sigma, copy.adapt_rate) == (given.noise_sigma, 0.5)


def test_bad_backgrounds_are_refused_clearly():
    with pytest.raises(ValueError, match="None"):
        BackgroundModel(None)
    with pytest.raises(ValueError, match="at least one frame"):
        BackgroundModel([])
    with pytest.raises(ValueError, match="adapt_rate"):
        BackgroundModel(np.zeros((10, 10, 3), np.uint8), adapt_rate=1.5)
    with pytest.raises(ValueError, match="frame 1"):
        BackgroundModel([np.zeros((10, 10, 3), np.uint8), np.zeros((10, 12, 3), np.uint8)])
    with pytest.raises(ValueError, match="image or a list"):
        BackgroundModel(3)
