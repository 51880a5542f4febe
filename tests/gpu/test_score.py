"""eq.(2) on the GPU against its NumPy reference, with the properties of the score."""

import numpy as np
import pytest
import wgpu

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.matching.config import MatchConfig
from armpose_gpu.matching.prefilter import bbox_iou, prefilter
from armpose_gpu.poses.poseset import PoseSet
from armpose_gpu.reference.score import cross_term, eq2, score_library
from armpose_gpu.segmentation import ArmInput, Segmenter, Status
from armpose_gpu.templates.library import TemplateLibrary

SIZE = (320, 240)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def library(gpu):
    return TemplateLibrary.build(CAMERA, BODY, PoseSet(PoseSet.default().poses[:60]))


@pytest.fixture(scope="module")
def kernel(library, gpu):
    from armpose_gpu.gpu.score import ScoreKernel

    return ScoreKernel(library, gpu)


def as_input(library, t, side=None):
    return ArmInput(
        side=int(library.arm[t]) if side is None else side,
        status=Status.FOUND,
        graded=library.template(t).copy(),
        bbox=tuple(int(v) for v in library.bbox[t]),
        sum_p2=float(library.sum_m2[t]),
    )


def test_uniform_layout():
    from armpose_gpu.gpu.score import PARAMS_DTYPE
    from armpose_gpu.gpu.shaders import check_uniform_dtype, load_source

    check_uniform_dtype(load_source("score"), "Params", PARAMS_DTYPE)


def test_identical_images_score_zero_and_disjoint_score_one():
    p = np.full((5, 6), 200, np.uint8)
    assert eq2(cross_term(p, (0, 0, 6, 5), p, (0, 0, 6, 5)), 5 * 6 * 200.0**2, 5 * 6 * 200.0**2) == pytest.approx(0.0)
    assert eq2(cross_term(p, (0, 0, 6, 5), p, (10, 10, 16, 15)), 1.0, 1.0) == 1.0
    assert eq2(0.0, 0.0, 0.0) == 1.0  # empty input: no NaN


def test_kernel_equals_reference_on_templates_as_inputs(library, kernel):
    rng = np.random.default_rng(0)
    valid = np.flatnonzero(library.valid)
    left = valid[library.arm[valid] == 0]
    right = valid[library.arm[valid] == 1]
    for _ in range(3):
        a, b = int(rng.choice(left)), int(rng.choice(right))
        inputs = [as_input(library, a), as_input(library, b)]
        kernel.set_inputs(inputs)
        cand = np.concatenate([left, right])
        got = kernel.score(cand)
        want = np.concatenate(
            [
                score_library(inputs[0].graded, inputs[0].bbox, inputs[0].sum_p2, library, left),
                score_library(inputs[1].graded, inputs[1].bbox, inputs[1].sum_p2, library, right),
            ]
        )
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
        assert not np.isnan(got).any()
        # the template itself is the winner with a score of 0
        assert got[np.flatnonzero(cand == a)[0]] == pytest.approx(0.0, abs=1e-6)
        assert cand[np.argmin(got[: len(left)])] == a or got[: len(left)].min() == pytest.approx(0.0, abs=1e-6)


def test_the_gate_skips_the_arms_it_closes_and_leaves_the_others_exact(library, kernel):
    """``main`` with a gate (the refinement loop's state layout): an arm whose start scored at most its
    gate has its candidates scored SKIPPED; the other arm's are eq.(2), as without a gate."""
    from armpose_gpu.gpu.kernel import GrowBuffer
    from armpose_gpu.gpu.score import GATE_AT, GATE_STRIDE, SKIPPED

    valid = np.flatnonzero(library.valid)
    left, right = valid[library.arm[valid] == 0], valid[library.arm[valid] == 1]
    kernel.set_inputs([as_input(library, int(left[3])), as_input(library, int(right[5]))])
    cand = np.concatenate([left, right])
    want = kernel.score(cand)
    usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST
    gate = GrowBuffer(kernel.device, usage, label="test.gate")
    for start, limit, closed in (
        ((0.1, 0.5), (0.2, 0.2), [True, False]),  # arm 0 passes (0.1 <= 0.2), arm 1 does not
        ((0.3, 0.2), (0.3, 0.2), [True, True]),  # at the gate counts as passing
        ((0.1, 0.1), (-1.0, -1.0), [False, False]),  # a negative gate closes nothing
    ):
        state = np.zeros((2, GATE_STRIDE, 4), np.float32)
        state[:, GATE_AT, 0], state[:, GATE_AT, 1] = start, limit
        gate.write(state)
        enc = kernel.device.create_command_encoder()
        nbytes = kernel.encode_templates(enc, cand, gate=gate.buffer)
        got = np.frombuffer(kernel.readback.submit_and_read(enc, kernel.scores, nbytes), np.float32)
        skipped = np.isin(library.arm[cand], np.flatnonzero(closed))
        assert np.all(got[skipped] == SKIPPED)
        np.testing.assert_array_equal(got[~skipped], want[~skipped])


def test_kernel_equals_reference_at_every_column_offset(library, kernel):
    # the atlas and the input copies hold 16 pixels a texel: an input moved one column at a time,
    # over two texels' worth, meets every template at every alignment, overlapping it in part
    valid = np.flatnonzero(library.valid)
    left = valid[library.arm[valid] == 0]
    t = int(left[len(left) // 2])
    base = as_input(library, t)
    x0, y0, x1, y1 = base.bbox
    for dx in range(-17, 18):
        inp = ArmInput(
            side=0, status=Status.FOUND, graded=base.graded, bbox=(x0 + dx, y0 + 1, x1 + dx, y1 + 1), sum_p2=base.sum_p2
        )
        kernel.set_inputs([inp, None])
        got = kernel.score(left)
        want = score_library(inp.graded, inp.bbox, inp.sum_p2, library, left)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6, err_msg=f"input moved by {dx} columns")


def test_empty_input_scores_one(library, kernel):
    kernel.set_inputs([None, None])
    got = kernel.score(np.flatnonzero(library.valid)[:20])
    np.testing.assert_allclose(got, 1.0)


def test_kernel_equals_reference_on_real_frames(library, kernel):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=3)
    seg = Segmenter(CAMERA, BODY)
    seg.set_background(scene.background)
    for pose in PoseSet.default().poses[200:204]:
        s = seg.segment(scene.render(pose).frame)
        kernel.set_inputs(s.arms)
        for side, arm in enumerate(s.arms):
            if not arm.found:
                continue
            cand, _ = prefilter(library, side, arm.bbox, MatchConfig(), enabled=False)
            got = kernel.score(cand)
            want = score_library(arm.graded, arm.bbox, arm.sum_p2, library, cand)
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
            assert cand[np.argmin(got)] == cand[np.argmin(want)]


def test_prefilter_relaxes_instead_of_returning_nothing(library):
    cfg = MatchConfig(min_iou=0.99, max_aspect_diff=0.0, max_centre_dist=0.0, min_candidates=1)
    cand, steps = prefilter(library, 0, (5, 5, 30, 30), cfg)
    assert len(cand) >= 1 and steps >= 1
    everything, _ = prefilter(library, 0, (5, 5, 30, 30), cfg, enabled=False)
    assert set(cand) <= set(everything)
    assert (library.arm[everything] == 0).all() and library.valid[everything].all()


def test_bbox_iou():
    boxes = np.array([[0, 0, 10, 10], [5, 5, 15, 15], [20, 20, 30, 30]])
    np.testing.assert_allclose(bbox_iou(np.array([0, 0, 10, 10]), boxes), [1.0, 25 / 175, 0.0])


def test_atlas_packing_keeps_rectangles_apart():
    from armpose_gpu.gpu.score import pack_atlas

    rng = np.random.default_rng(1)
    sizes = rng.integers(1, 60, (300, 2))
    pos, layers = pack_atlas(sizes, 256)
    canvas = np.zeros((layers, 256, 256), int)
    for (x, y, layer), (w, h) in zip(pos, sizes):
        assert x + w <= 256 and y + h <= 256
        canvas[layer, y : y + h, x : x + w] += 1
    assert canvas.max() == 1
