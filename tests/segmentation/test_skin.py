"""The skin mask on a background difference: what differs from the background and is bright."""

import numpy as np

from armpose_gpu.segmentation import BackgroundModel, SegmentationConfig
from armpose_gpu.segmentation.skin import diff_threshold, otsu_threshold, skin_mask

H, W = 120, 160
ALL = (0, 0, W, H)


def scene():
    """A flat background with a bright poster; a frame with a hand (bright), the shirt (dark) and the poster."""
    bg = np.full((H, W, 3), (90, 100, 110), np.uint8)
    bg[10:30, 120:150] = (210, 210, 210)  # a bright poster: bright, but not foreground
    frame = bg.copy()
    frame[20:50, 20:50] = (170, 180, 220)  # skin
    frame[60:110, 60:120] = (20, 22, 25)  # the black shirt: foreground, but dark
    frame[80:88, 10:18] = (95, 105, 115)  # a little brighter than the background: within the default threshold
    return BackgroundModel(bg), frame


def test_skin_is_the_bright_foreground_only():
    bg, frame = scene()
    skin, t = skin_mask(frame, bg, SegmentationConfig(), ALL)
    assert skin.dtype == np.uint8 and set(np.unique(skin)) == {0, 1}
    truth = np.zeros((H, W), bool)
    truth[20:50, 20:50] = True
    assert np.count_nonzero(skin[~truth]) == 0 and np.count_nonzero(skin[truth]) >= truth.sum() - 4  # the corners
    assert t["diff"] == SegmentationConfig().min_diff  # no noise: the floor
    assert 40 <= t["brightness"] < 170  # Otsu between the shirt's and the skin's grey


def test_configured_thresholds_and_the_box_examined():
    bg, frame = scene()
    skin, t = skin_mask(frame, bg, SegmentationConfig(brightness_threshold=200), ALL)
    assert t["brightness"] == 200.0 and np.count_nonzero(skin) == 0  # the skin is greyer than 200
    skin, t = skin_mask(frame, bg, SegmentationConfig(diff_threshold=3, brightness_threshold=90), ALL)
    assert t == {"diff": 3.0, "brightness": 90.0} and skin[81:87, 11:17].all()  # now it is skin
    skin, _ = skin_mask(frame, bg, SegmentationConfig(), (0, 60, W, H))  # below the hand
    assert np.count_nonzero(skin) == 0
    skin, t = skin_mask(frame, bg, SegmentationConfig(), (10, 10, 10, 50))  # an empty box
    assert np.count_nonzero(skin) == 0 and t == {"diff": SegmentationConfig().min_diff, "brightness": 0.0}


def test_thresholds():
    cfg = SegmentationConfig()
    assert diff_threshold(cfg, 0.0) == cfg.min_diff
    assert diff_threshold(cfg, 10.0) == cfg.noise_factor * 10.0
    assert diff_threshold(SegmentationConfig(diff_threshold=7.0), 10.0) == 7.0
    gray = np.concatenate([np.full(100, 30), np.full(100, 150)]).astype(np.uint8).reshape(10, 20)
    mask = np.ones_like(gray)
    assert 30 <= otsu_threshold(gray, mask) < 150
    assert otsu_threshold(gray, np.zeros_like(gray)) == 60.0  # nothing under the mask
    assert otsu_threshold(np.full((10, 20), 250, np.uint8), mask) == 40.0  # one grey level: nothing to split, clamped
