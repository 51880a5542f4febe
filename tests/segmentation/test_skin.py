"""The skin mask: the background subtraction that holds up (exposure, shake, a moved object) and skin told
from clothes by colour; the paper's brightness threshold as an option. Small hand-made scenes: a face, a
shirt, an arm beside it and a forearm across it, where the geometry (``Zones``) says the face and the shirt
are."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from armpose_gpu.segmentation import BackgroundModel, SegmentationConfig
from armpose_gpu.segmentation.background import fit_exposure
from armpose_gpu.segmentation.colour import ColourModel, _feature_bins, colour_bins, colour_features
from armpose_gpu.segmentation.skin import SkinModel, diff_threshold, otsu_threshold

H, W = 120, 160
FACE = (slice(6, 26), slice(70, 90))
SHIRT = (slice(34, 116), slice(50, 110))
ARM = (slice(60, 70), slice(8, 50))  # beside the shirt, touching it
ACROSS = (slice(80, 88), slice(58, 104))  # a forearm across the shirt
SKIN_TRUTH = np.zeros((H, W), bool)
for box in (FACE, ARM, ACROSS):
    SKIN_TRUTH[box] = True


def zones(roi=(0, 0, W, H)):
    """The geometry a SkinModel needs (a ProjectedBody's fields): where the face and the clothes are."""
    face, clothes = np.zeros((H, W), bool), np.zeros((H, W), bool)
    face[9:23, 73:87] = True
    clothes[44:106, 62:98] = True
    return SimpleNamespace(
        roi=roi,
        camera=SimpleNamespace(image_size=(W, H)),
        face_core=face,
        clothes_mask=clothes,
        person_core=face | clothes,
    )


def background(seed=0):
    rng = np.random.default_rng(seed)
    bg = cv2.resize(rng.uniform(20, 110, (6, 8, 3)), (W, H), interpolation=cv2.INTER_CUBIC)
    bg[10:30, 120:150] = (210, 210, 210)  # a bright poster: bright, but not foreground
    return np.clip(bg, 0, 255).astype(np.uint8)


def person(bg, skin=(120, 150, 200), shirt=(160, 160, 160)):
    """The background with a subject: shirt, face, an arm beside the shirt and a forearm across it."""
    frame = bg.copy()
    frame[SHIRT] = shirt
    for box in (FACE, ARM, ACROSS):
        frame[box] = skin
    return frame


def skin_of(frame, bg, config=None, geometry=None, frames=1):
    model = SkinModel(config or SegmentationConfig(), geometry or zones())
    for _ in range(frames):
        skin, info = model.mask(frame, BackgroundModel(bg))
    return skin, info


SKINS = {"very_light": (190, 210, 241), "medium": (100, 135, 190), "very_dark": (42, 55, 80)}
SHIRTS = {"black": (22, 22, 26), "white": (225, 225, 228), "grey": (160, 160, 160), "red": (40, 40, 175)}


@pytest.mark.parametrize("shirt", SHIRTS)
@pytest.mark.parametrize("tone", SKINS)
def test_skin_is_told_from_any_shirt_by_colour(shirt, tone):
    bg = background()
    skin, info = skin_of(person(bg, SKINS[tone], SHIRTS[shirt]), bg)
    assert skin.dtype == np.uint8 and set(np.unique(skin)) <= {0, 1}
    assert not info["low_contrast"] and info["colour_confusion"] < 0.1
    inter = np.count_nonzero(skin.astype(bool) & SKIN_TRUTH)
    union = np.count_nonzero(skin.astype(bool) | SKIN_TRUTH)
    assert inter / union > 0.95, (tone, shirt, inter / union)
    assert np.count_nonzero(skin[SHIRT] & ~SKIN_TRUTH[SHIRT]) < 10  # the shirt is not skin


def test_a_shirt_of_the_skins_colour_is_low_contrast():
    bg = background()
    _, info = skin_of(person(bg, (120, 150, 200), (124, 154, 205)), bg, frames=3)
    assert info["low_contrast"] and info["colour_confusion"] > SegmentationConfig().low_contrast_confusion


def test_the_paper_brightness_threshold_on_a_black_shirt():
    bg = background()
    frame = person(bg, (170, 180, 220), (20, 22, 25))
    paper = SegmentationConfig.paper()
    skin, t = skin_of(frame, bg, paper)
    assert np.count_nonzero(skin.astype(bool) ^ SKIN_TRUTH) < 20  # the corners of the boxes
    assert 40 <= t["brightness"] < 170 and t["diff"] == paper.min_diff and not t["low_contrast"]
    skin, t = skin_of(frame, bg, SegmentationConfig.paper(brightness_threshold=240))
    assert t["brightness"] == 240.0 and np.count_nonzero(skin) == 0  # the skin is greyer than 240
    skin, _ = skin_of(frame, bg, paper, zones((0, 40, W, H)))  # the box examined: below the face
    assert not skin[:40].any() and skin[62:68, 10:48].all()
    skin, t = skin_of(frame, bg, paper, zones((10, 10, 10, 50)))  # an empty box
    assert np.count_nonzero(skin) == 0 and t["diff"] == paper.min_diff


def test_a_change_of_exposure_and_white_balance_is_not_foreground():
    bg = background()
    frame = person(bg)
    gain = np.array([1.08, 1.1, 0.93])  # brighter, and warmer
    changed = np.clip(frame * gain + 3, 0, 255).astype(np.uint8)
    skin, info = skin_of(changed, bg)
    assert np.allclose(info["gain"], gain, atol=0.01) and np.allclose(info["offset"], 3, atol=1.5)
    same, _ = skin_of(frame, bg)
    assert np.count_nonzero(skin.astype(bool) ^ SKIN_TRUTH) <= np.count_nonzero(same.astype(bool) ^ SKIN_TRUTH) + 10
    model = SkinModel(SegmentationConfig(normalise_exposure=False), zones())
    fg, _ = model.foreground(changed, BackgroundModel(bg))
    assert np.count_nonzero(fg[~(SKIN_TRUTH | _box(SHIRT))]) > 1000  # without the fit: half the room moved


def _box(box):
    m = np.zeros((H, W), bool)
    m[box] = True
    return m


def test_a_one_pixel_shake_is_not_foreground():
    bg = background()
    bg[::7] = 250  # sharp stripes: a 1 px shift changes many pixels by 200 grey levels
    shaken = np.roll(bg, 1, axis=0)
    fg, _ = SkinModel(SegmentationConfig(), zones()).foreground(shaken, BackgroundModel(bg))
    assert np.count_nonzero(fg) == 0
    fg, _ = SkinModel(SegmentationConfig(shake_px=0), zones()).foreground(shaken, BackgroundModel(bg))
    assert np.count_nonzero(fg) > 1000


def test_foreground_apart_from_the_subject_is_dropped():
    bg = background()
    frame = person(bg)
    frame[100:115, 5:30] = (120, 150, 200)  # a skin-coloured box, far from the subject
    frame[72:78, 5:12] = (30, 200, 30)  # something the arm touches
    cfg = SegmentationConfig()
    fg, _ = SkinModel(cfg, zones()).foreground(frame, BackgroundModel(bg))
    assert not fg[100:115, 5:30].any() and fg[72:78, 5:12].all() and fg[ARM].mean() > 0.95
    fg, _ = SkinModel(SegmentationConfig(person_gap_at_640=0), zones()).foreground(frame, BackgroundModel(bg))
    assert fg[100:115, 5:30].all()  # 0: keep everything
    nobody = SimpleNamespace(**{**vars(zones()), "person_core": np.zeros((H, W), bool)})
    fg, _ = SkinModel(cfg, nobody).foreground(frame, BackgroundModel(bg))
    assert fg[100:115, 5:30].all()  # nothing at the torso to connect to: nothing dropped


def test_fit_exposure_ignores_the_subject():
    rng = np.random.default_rng(3)
    bg = rng.integers(20, 220, (H, W, 3)).astype(np.uint8)
    frame = np.clip(bg * np.array([1.1, 0.9, 1.0]) + np.array([5, -4, 0]) + rng.normal(0, 2, bg.shape), 0, 255)
    frame = frame.astype(np.uint8)
    frame[20:90, 30:120] = 255  # a third of the frame is the subject
    gain, offset = fit_exposure(frame, bg, step=2)
    assert np.allclose(gain, [1.1, 0.9, 1.0], atol=0.01) and np.allclose(offset, [5, -4, 0], atol=1.0)
    gain, offset = fit_exposure(bg, bg)
    assert np.allclose(gain, 1) and np.allclose(offset, 0, atol=1e-3)
    flat = np.full((H, W, 3), 80, np.uint8)
    gain, offset = fit_exposure(flat + 10, flat)  # no texture: an offset only
    assert np.allclose(gain, 1) and np.allclose(offset, 10)


def test_local_range_is_the_neighbourhood_min_and_max():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    lo, hi = BackgroundModel(img).local_range(1)
    pad = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
    win = np.stack([pad[dy : dy + 30, dx : dx + 40] for dy in range(3) for dx in range(3)])
    assert np.array_equal(lo, win.min(axis=0)) and np.array_equal(hi, win.max(axis=0))
    same = BackgroundModel(img).local_range(0)
    assert np.array_equal(same[0], img) and np.array_equal(same[1], img)


def test_colour_bins_are_the_features_of_the_quantised_colour():
    rng = np.random.default_rng(5)
    px = rng.integers(0, 256, (5000, 3)).astype(np.uint8)
    assert np.array_equal(colour_bins(px), _feature_bins(colour_features((px >> 2) * 4 + 2)))
    f = colour_features(np.array([[200, 200, 200], [100, 150, 220]], np.uint8))
    assert np.allclose(f[0, :2], 0) and f[1, 0] > 0.3 and f[1, 1] > 0.3  # grey: no chroma; skin: red > green > blue
    assert f[1, 2] < f[0, 2] + 0.2


def test_the_colour_models_depend_on_their_last_frames_only():
    rng = np.random.default_rng(6)

    def frame_bins():
        return rng.integers(0, 19200, 80), rng.integers(0, 19200, 400)

    a, b = ColourModel(frames=4), ColourModel(frames=4)
    for _ in range(9):
        a.update(*frame_bins())
    for _ in range(2):
        b.update(*frame_bins())
    for _ in range(a.memory):
        fb = frame_bins()
        a.update(*fb)
        b.update(*fb)
    assert a.memory == 7 and np.array_equal(a._lut, b._lut) and a.confusion == b.confusion


def test_no_data_gives_the_prior_and_no_nan():
    m = ColourModel()
    m.update(np.zeros(0, np.int64), np.zeros(0, np.int64))
    assert m.face is None and m.clothes is None and np.all(np.isfinite(m._lut))
    skin, info = skin_of(background(), background())  # nobody there
    assert np.count_nonzero(skin) == 0 and not info["low_contrast"]
    with pytest.raises(ValueError, match="at least 1 frame"):
        ColourModel(frames=0)


def test_thresholds_and_config_checks():
    cfg = SegmentationConfig()
    assert diff_threshold(cfg, 0.0) == cfg.min_diff
    assert diff_threshold(cfg, 10.0) == cfg.noise_factor * 10.0
    assert diff_threshold(SegmentationConfig(diff_threshold=7.0), 10.0) == 7.0
    gray = np.concatenate([np.full(100, 30), np.full(100, 150)]).astype(np.uint8).reshape(10, 20)
    mask = np.ones_like(gray)
    assert 30 <= otsu_threshold(gray, mask) < 150
    assert otsu_threshold(gray, np.zeros_like(gray)) == 60.0  # nothing under the mask
    assert otsu_threshold(np.full((10, 20), 250, np.uint8), mask) == 40.0  # one grey level: clamped
    with pytest.raises(ValueError, match="skin_model='brightness'"):
        SegmentationConfig(brightness_threshold=90)
    with pytest.raises(ValueError, match="'colour' or 'brightness'"):
        SegmentationConfig(skin_model="hue")
    with pytest.raises(ValueError, match="shake_px"):
        SegmentationConfig(shake_px=1.5)
    with pytest.raises(ValueError, match="colour_frames"):
        SegmentationConfig(colour_frames=0)
