"""The backend object: WgpuBackend and NumpyBackend give the same graded chain, model images
and eq.(2) scores (within the tolerances of the kernel tests), with the properties of eq.(2)."""

import numpy as np
import pytest
from test_morphology import random_masks

import armpose_gpu as ap
from armpose_gpu._checks import check_backend
from armpose_gpu.backend import NumpyBackend, WgpuBackend, make_backend
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.gpu.morphology import MAX_WINDOW_WORDS
from armpose_gpu.matching.bone import bone_boxes, bone_segments
from armpose_gpu.poses.poseset import PoseSet
from armpose_gpu.segmentation.segmenter import ArmInput, Status
from armpose_gpu.templates.library import TemplateLibrary
from armpose_gpu.templates.renderer import ModelImageRenderer

from conftest import random_poses

SIZE = (320, 240)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def backends(gpu):
    return WgpuBackend(gpu), NumpyBackend()


@pytest.fixture(scope="module")
def library(backends):
    return TemplateLibrary.build(CAMERA, BODY, PoseSet(PoseSet.default().poses[:30]), backend=backends[0])


def as_input(library, t):
    return ArmInput(
        side=int(library.arm[t]),
        status=Status.FOUND,
        graded=library.template(t).copy(),
        bbox=tuple(int(v) for v in library.bbox[t]),
        sum_p2=float(library.sum_m2[t]),
    )


def pair(library):
    valid = np.flatnonzero(library.valid)
    return [as_input(library, valid[library.arm[valid] == s][0]) for s in (0, 1)]


def test_make_backend_by_name_and_object(gpu):
    g = make_backend("wgpu", gpu)
    assert isinstance(g, WgpuBackend) and g.gpu is gpu and make_backend(g) is g
    assert isinstance(make_backend("numpy"), NumpyBackend) and make_backend("numpy").gpu is None
    assert check_backend(g) == "wgpu" and check_backend("numpy") == "numpy"
    with pytest.raises(ValueError, match="backend must be"):
        make_backend("cuda")
    with pytest.raises(ValueError, match="backend must be"):
        check_backend(object())


def test_one_backend_shares_its_kernels_with_the_stages(backends):
    g = backends[0]
    r = ModelImageRenderer(CAMERA, BODY, backend=g)
    assert r.backend is g
    seg = ap.segmentation.Segmenter(CAMERA, BODY, backend=g)
    assert seg.backend is g


@pytest.mark.parametrize("masks", [random_masks(), random_masks(4, 64, 64, seed=3)], ids=["random", "random64"])
def test_graded_chain_agrees(backends, masks):
    g, n = (b.graded_chain(masks, dilate_radius=5, grade_radius=10) for b in backends)
    assert g.shape == n.shape == masks.shape and g.dtype == n.dtype == np.uint8
    assert np.abs(g.astype(int) - n.astype(int)).max() <= 1  # within one quantisation step
    assert np.mean(g == n) > 0.999


def test_graded_chain_falls_back_to_the_reference_beyond_the_workgroup_memory(backends):
    masks = np.zeros((1, 200, 400), bool)  # 13 words x 200 rows > MAX_WINDOW_WORDS
    assert 13 * 200 > MAX_WINDOW_WORDS
    masks[0, 80:120, 30:370] = True
    g, n = (b.graded_chain(masks, dilate_radius=2, grade_radius=3) for b in backends)
    np.testing.assert_array_equal(g, n)  # the same reference chain on both
    assert g.max() == 255
    assert backends[1].graded_chain(np.zeros((1, 9, 9), bool), dilate_radius=2, grade_radius=3).max() == 0  # empty


def test_rendered_model_images_agree(backends):
    poses = random_poses(8, seed=4)
    sides = np.arange(8) % 2
    crops = [ModelImageRenderer(CAMERA, BODY, backend=b).render(poses, sides) for b in backends]
    for a, b in zip(*crops):
        assert (a.image.size == 0) == (b.image.size == 0)
        if not a.image.size:
            continue
        canvas = np.zeros((2, SIZE[1], SIZE[0]), np.int32)  # as test_library compares the libraries
        for k, c in enumerate((a, b)):
            x0, y0, x1, y1 = c.bbox
            canvas[k, y0:y1, x0:x1] = c.image
        on = (canvas[0] > 0) | (canvas[1] > 0)
        assert ((canvas[0] > 0) & (canvas[1] > 0)).sum() / on.sum() >= 0.97
        assert np.mean(np.abs(canvas[0] - canvas[1])[on]) < 8


def test_template_scores_agree_and_a_template_scores_zero_against_itself(backends, library):
    inputs = pair(library)
    valid = np.flatnonzero(library.valid)
    cands = [valid[library.arm[valid] == s] for s in (0, 1)]
    got = []
    for b in backends:
        sc = b.scoring(library)
        sc.set_inputs(inputs)
        got.append(sc.templates(cands, [0, 1]))
    np.testing.assert_allclose(got[0], got[1], rtol=1e-5, atol=1e-6)
    for scores in got:
        assert scores.dtype == np.float64 and not np.isnan(scores).any()
        assert scores[0] == pytest.approx(0.0, abs=1e-6)  # inputs[0] is the first left template
        assert np.all((scores >= 0) & (scores <= 1))


def test_empty_inputs_score_one_never_nan(backends, library):
    """An arm with no graded input: its bones score 1 on both backends, and on the GPU its templates too
    (the template search never scores such an arm; the kernel still answers 1, not NaN)."""
    empty = [ArmInput(side=s, status=Status.MISSING, graded=None, bbox=None, sum_p2=0.0) for s in (0, 1)]
    seg = bone_segments(CAMERA, BODY, random_poses(4, seed=1), [0, 1, 0, 1])
    boxes = bone_boxes(seg, 5, SIZE)
    for b in backends:
        sc = b.scoring(library)
        sc.set_inputs(empty)
        np.testing.assert_array_equal(sc.bones(seg, boxes, np.array([0, 1, 0, 1]), 5), 1.0)
    sc = backends[0].scoring(library)
    sc.set_inputs(empty)
    valid = np.flatnonzero(library.valid)
    np.testing.assert_allclose(sc.templates([valid[library.arm[valid] == s][:5] for s in (0, 1)], [0, 1]), 1.0)


def test_bone_scores_agree_identical_zero_disjoint_one(backends):
    poses = np.concatenate([random_poses(6, seed=2), random_poses(6, seed=2)])
    sides = np.array([0, 1] * 6)
    seg = bone_segments(CAMERA, BODY, poses, sides)
    boxes = bone_boxes(seg, 5, SIZE)
    from armpose_gpu.reference.bone import grade_bone
    from armpose_gpu.reference.score import sum_sq

    inputs = []
    for s in (0, 1):
        box = tuple(int(v) for v in boxes[s])
        m = np.floor(grade_bone(seg[s], box, 5) + 0.5).astype(np.uint8)
        inputs.append(ArmInput(side=s, status=Status.FOUND, graded=m, bbox=box, sum_p2=sum_sq(m)))
    far = seg + np.array([400.0, 300.0])  # beyond the image: disjoint from every input
    got = []
    for b in backends:
        sc = b.scoring()
        sc.set_inputs(inputs)
        got.append(np.concatenate([sc.bones(seg, boxes, sides, 5), sc.bones(far, bone_boxes(far, 5, SIZE), sides, 5)]))
    np.testing.assert_allclose(got[0], got[1], rtol=1e-5, atol=1e-6)
    for scores in got:
        assert scores[0] < 1e-3 and scores[1] < 1e-3  # each input is its bone, rounded to u8
        np.testing.assert_array_equal(scores[len(seg) :], 1.0)


def test_rendered_pose_scores_agree(backends, library):
    """The GPU's one-submit render -> grade -> score against eq.(2) of the same renderer's crops in NumPy."""
    from armpose_gpu.backend import NumpyScoring

    inputs = pair(library)
    renderer = ModelImageRenderer(CAMERA, BODY, backend=backends[0])
    poses = np.concatenate(
        [library.poses[library.pose_index[[int(np.flatnonzero(library.valid)[0])]]], random_poses(9, seed=6)]
    )
    sides = np.array([0] + [0, 1] * 4 + [1])
    fused = backends[0].scoring()
    fused.set_inputs(inputs)
    ref = NumpyScoring()
    ref.set_inputs(inputs)
    a, b = fused.rendered(renderer, poses, sides), ref.rendered(renderer, poses, sides)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert a[0] == pytest.approx(0.0, abs=1e-6)  # the template's own pose against that template
    assert not np.isnan(a).any() and np.all(a <= 1.0)
    # and the NumPy backend end to end (its own renderer) lands close to the GPU's
    n = NumpyScoring()
    n.set_inputs(inputs)
    c = n.rendered(ModelImageRenderer(CAMERA, BODY, backend=backends[1]), poses, sides)
    np.testing.assert_allclose(a, c, atol=0.05)
