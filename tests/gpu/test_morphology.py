"""dilate / thin / grade kernels against their NumPy references, and the
references against OpenCV where OpenCV has the operation."""

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.gpu.shaders import check_uniform_dtype, load_source
from armpose_gpu.reference import morphology as M
from armpose_gpu.reference.silhouette import render_labels

from conftest import random_poses


def random_masks(n=6, h=97, w=83, seed=0):
    rng = np.random.default_rng(seed)
    m = np.zeros((n, h, w), np.uint8)
    for i in range(n):
        for _ in range(4):
            p0 = tuple(int(v) for v in rng.integers(0, [w, h]))
            p1 = tuple(int(v) for v in rng.integers(0, [w, h]))
            cv2.line(m[i], p0, p1, 1, int(rng.integers(2, 22)))
        cv2.circle(m[i], tuple(int(v) for v in rng.integers(0, [w, h])), int(rng.integers(3, 15)), 1, -1)
    return (m > 0) | (rng.random(m.shape) > 0.985)  # with salt noise


def rendered_arms(size=(256, 192)):
    cam = default_camera(size)
    lab = render_labels(cam, ap.BodyModel(), random_poses(6, seed=11), size=size)
    return np.concatenate([lab == 1, lab == 2])


@pytest.fixture(scope="module")
def chain(gpu):
    from armpose_gpu.gpu.morphology import GradedChain

    return GradedChain(gpu)


@pytest.mark.parametrize("name,dtype", [("thin", "THIN_PARAMS"), ("grade", "GRADE_PARAMS")])
def test_uniform_layouts(name, dtype):
    from armpose_gpu.gpu import morphology

    check_uniform_dtype(load_source(name), "Params", getattr(morphology, dtype))


@pytest.mark.parametrize(
    "masks", [random_masks(), random_masks(4, 64, 64, seed=3), rendered_arms()], ids=["random", "random64", "arms"]
)
@pytest.mark.parametrize("radius", [1, 5, 12])
def test_dilate_kernel_equals_reference(chain, masks, radius):
    got = chain.run(masks, dilate_radius=radius, grade_radius=1, stop_after="dilate")
    np.testing.assert_array_equal(got, M.dilate(masks, radius))


@pytest.mark.parametrize("masks", [random_masks(), rendered_arms()], ids=["random", "arms"])
def test_thin_kernel_equals_reference_zhang_suen(chain, masks):
    got = chain.run(masks, dilate_radius=5, grade_radius=1, stop_after="thin")
    want = M.thin(M.dilate(masks, 5))
    np.testing.assert_array_equal(got, want)
    assert want.sum() > 0
    # without the dilation prologue: thinning alone
    np.testing.assert_array_equal(chain.run(masks, dilate_radius=0, grade_radius=1, stop_after="thin"), M.thin(masks))


@pytest.mark.parametrize("masks", [random_masks(), rendered_arms()], ids=["random", "arms"])
@pytest.mark.parametrize("radius", [3, 10])
def test_grade_kernel_equals_reference(chain, masks, radius):
    got = chain.run(masks, dilate_radius=5, grade_radius=radius)
    want = M.graded_chain(masks, 5, radius)
    assert np.abs(got.astype(int) - want.astype(int)).max() <= 1  # within one quantisation step
    assert np.mean(got == want) > 0.999


def test_reference_dilate_agrees_with_opencv():
    masks = random_masks(3)
    for r in (1, 5, 10):
        kernel = (np.hypot(*np.mgrid[-r : r + 1, -r : r + 1]) <= r).astype(np.uint8)
        for m in masks:
            cv = cv2.dilate(m.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
            np.testing.assert_array_equal(M.dilate(m, r), cv)


def test_reference_grade_agrees_with_opencv_distance_transform():
    skel = M.thin(M.dilate(random_masks(2), 5))
    for s in skel:
        d = cv2.distanceTransform((~s).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        want = np.where(d <= 10, np.floor(255 * (11 - d) / 11 + 0.5), 0)
        got = M.grade(s, 10)
        assert np.abs(got.astype(float) - want).max() <= 1


def test_thinning_gives_a_one_pixel_connected_skeleton():
    m = np.zeros((60, 80), bool)
    cv2.line(m.view(np.uint8), (10, 30), (70, 30), 1, 15)
    s = M.thin(m)
    assert 50 <= s.sum() <= 70  # about the line's length
    assert s.sum(axis=0).max() == 1  # one pixel thick across the line
    n, _ = cv2.connectedComponents(s.astype(np.uint8), connectivity=8)
    assert n == 2  # background + one skeleton


def test_grade_properties():
    s = np.zeros((40, 40), bool)
    s[20, 5:35] = True
    g = M.grade(s, 10)
    assert g[20, 20] == 255  # highest on the bone
    assert g[25, 20] > g[28, 20] > g[30, 20] > 0  # falling off linearly
    assert g[31, 20] == 0 and g[0, 0] == 0  # 0 beyond R and on background
    assert M.grade(np.zeros((10, 10), bool), 10).max() == 0  # empty input


def test_empty_and_full_windows(chain):
    empty = np.zeros((2, 16, 40), bool)
    assert chain.run(empty, dilate_radius=5, grade_radius=10).max() == 0
    full = np.ones((1, 16, 40), bool)
    np.testing.assert_array_equal(chain.run(full, dilate_radius=2, grade_radius=3), M.graded_chain(full, 2, 3))


def test_too_large_window_gives_clear_error(chain):
    with pytest.raises(ValueError, match="too large"):
        chain.run(np.zeros((1, 500, 400), bool), dilate_radius=5, grade_radius=10)
    with pytest.raises(ValueError, match="radius"):
        chain.run(np.zeros((1, 10, 10), bool), dilate_radius=40, grade_radius=10)


def _tiles_holding(masks):
    """(K, 3) (window, word, row block) of the bitmask tiles that hold a set pixel."""
    from armpose_gpu.gpu.bitmask import TILE_ROWS, WORD_BITS

    n, h, w = masks.shape
    th, tw = TILE_ROWS, WORD_BITS
    pad = np.zeros((n, -(-h // th) * th, -(-w // tw) * tw), bool)
    pad[:, :h, :w] = masks
    held = pad.reshape(n, pad.shape[1] // th, th, pad.shape[2] // tw, tw).any(axis=(2, 4))
    win, block, word = np.nonzero(held)
    return np.stack([win, word, block], axis=1)


@pytest.mark.parametrize("radii", [(5, 10), (2, 3), (12, 31)])
def test_grade_run_only_near_the_input_gives_the_same_image(chain, radii):
    """The template build grades only the tiles within reach of the silhouette's tiles; a large
    sparse window shows it leaves out most of them and changes no value."""
    from armpose_gpu.gpu.morphology import grade_tiles

    dr, gr = radii
    masks = np.zeros((3, 150, 200), bool)
    masks[:, 60:90, 100:115] = random_masks(3, 30, 15, seed=5)
    masks[1, 5:12, 3:9] = True  # near the window's corner
    near = _tiles_holding(masks)
    full = chain.run(masks, dilate_radius=dr, grade_radius=gr)
    np.testing.assert_array_equal(chain.run(masks, dilate_radius=dr, grade_radius=gr, near=near), full)
    listed = grade_tiles(3, 200, 150, near, dr + gr + 1)
    assert len(listed) < len(grade_tiles(3, 200, 150))
    # a run before with every tile set leaves nothing behind: the tiles not run are cleared
    chain.run(np.ones_like(masks), dilate_radius=dr, grade_radius=gr)
    np.testing.assert_array_equal(chain.run(masks, dilate_radius=dr, grade_radius=gr, near=near), full)


def test_grade_with_no_tile_near_any_input_is_all_zero(chain):
    empty = np.zeros((2, 40, 70), bool)
    chain.run(np.ones_like(empty), dilate_radius=2, grade_radius=3)  # leaves values in the buffers
    got = chain.run(empty, dilate_radius=2, grade_radius=3, near=np.zeros((0, 3), int))
    assert got.shape == empty.shape and got.max() == 0
