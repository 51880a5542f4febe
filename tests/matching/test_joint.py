"""Both arms scored together on a region they share (issue 16): the pairs entry point against its NumPy
reference and eq.(2)'s properties."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.matching.bone import bone_boxes, bone_segments
from armpose_gpu.reference.bone import EMPTY, grade_bone, score_bone
from armpose_gpu.segmentation import ArmInput, Status

SIZE = (320, 240)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()
R = 5


@pytest.fixture(scope="module")
def kernel(gpu):
    from armpose_gpu.gpu.score import ScoreKernel

    return ScoreKernel(None, gpu)


def pair_segments(poses) -> np.ndarray:
    """(N, 6, 2, 2): the left arm's bone, then the right's, of each pose."""
    poses = np.asarray(poses)
    n = len(poses)
    left = bone_segments(CAMERA, BODY, poses, np.zeros(n, np.int64))
    right = bone_segments(CAMERA, BODY, poses, np.ones(n, np.int64))
    return np.concatenate([left, right], axis=1)


def union_input(segments):
    box = tuple(int(v) for v in bone_boxes(segments[None], R, SIZE)[0])
    m = np.floor(grade_bone(segments, box, R) + 0.5).astype(np.uint8)
    return ArmInput(side=0, status=Status.MERGED, graded=m, bbox=box, sum_p2=float(np.sum(m.astype(float) ** 2)))


def test_pairs_kernel_equals_reference(kernel):
    rng = np.random.default_rng(4)
    poses = ap.PoseSet.default().poses[rng.choice(4796, 30, replace=False)]
    segs = pair_segments(poses)
    boxes = bone_boxes(segs, R, SIZE)
    inp = union_input(segs[0])
    kernel.set_inputs([inp, inp])
    got = kernel.score_bones(segs, boxes, np.zeros(len(segs), np.int64), R)
    want = [score_bone(inp.graded, inp.bbox, inp.sum_p2, s, b, R) for s, b in zip(segs, boxes)]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[0] < 1e-3 and np.argmin(got) == 0


def test_crossed_arms_count_their_shared_pixels_once(kernel):
    # two bones crossing in an X: the union's grade is the nearer bone's, not the sum
    a = np.array([[[100.0, 60.0], [140.0, 100.0]], [[140.0, 100.0], [180.0, 140.0]], [[180.0, 140.0], [190.0, 150.0]]])
    b = a.copy()
    b[..., 0] = 280.0 - b[..., 0]
    segs = np.concatenate([a, b])[None]
    boxes = bone_boxes(segs, R, SIZE)
    inp = union_input(segs[0])
    kernel.set_inputs([inp, None])
    got = kernel.score_bones(segs, boxes, np.zeros(1, np.int64), R)
    assert got[0] < 1e-3
    assert score_bone(inp.graded, inp.bbox, inp.sum_p2, segs[0], boxes[0], R) == pytest.approx(got[0], abs=1e-5)


def test_pairs_identical_zero_disjoint_one_empty_no_nan(kernel):
    segs = pair_segments(ap.PoseSet.default().poses[[10]])
    boxes = bone_boxes(segs, R, SIZE)
    inp = union_input(segs[0])
    far = segs + np.array([400.0, 0.0])
    hidden = np.broadcast_to(EMPTY, segs.shape).copy()
    kernel.set_inputs([inp, None])
    got = kernel.score_bones(
        np.concatenate([segs, far, hidden]),
        np.concatenate([boxes, bone_boxes(far, R, SIZE), bone_boxes(hidden, R, SIZE)]),
        np.zeros(3, np.int64),
        R,
    )
    assert got[0] < 1e-3 and got[1] == 1.0 and got[2] == 1.0 and not np.isnan(got).any()
    kernel.set_inputs([None, None])
    got = kernel.score_bones(segs, boxes, np.zeros(1, np.int64), R)
    assert got[0] == 1.0


def test_other_segment_counts_are_refused(kernel):
    with pytest.raises(ValueError, match="3 segments .* or 6"):
        kernel.score_bones(np.zeros((1, 4, 2, 2)), np.array([[0, 0, 1, 1]]), np.zeros(1, np.int64), R)


# -- the joint stage in a matcher (MatchConfig(joint=True)) --------------------------------------------------------
@pytest.fixture(scope="module")
def contact(gpu, tmp_path_factory):
    """Two matchers of a reduced pose set at 320x240, per-arm and joint, and a frame of the hands touching."""
    from armpose_gpu.eval.scene import SceneRenderer
    from armpose_gpu.matching.config import MatchConfig

    from conftest import touching_hands_pose

    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=3)
    poses = ap.PoseSet(ap.PoseSet.default().poses[::3])
    cache = tmp_path_factory.mktemp("cache")
    out = []
    for joint in (False, True):
        m = ap.Matcher(CAMERA, BODY, poses=poses, cache_dir=cache, config=MatchConfig(joint=joint))
        m.set_background(scene.background)
        out.append(m)
    truth = touching_hands_pose()
    return out, truth, scene.render(truth)


def shared_input(matcher) -> ArmInput:
    """The graded region both arms shared in ``matcher``'s last frame."""
    view = matcher.views[0]
    return view.segmenter.region_input(view.last_segmentation.shared)


def test_the_joint_stage_runs_on_a_shared_region_and_never_scores_worse(contact):
    (apart, joint), truth, shot = contact
    a = apart.match_frame(shot.frame)
    b = joint.match_frame(shot.frame)
    assert [x.status for x in a.arms] == [x.status for x in b.arms] == ["merged", "merged"]
    assert "joint_ms" in b.timings and "joint_ms" not in a.timings
    stage = joint.views[0].joint
    js = stage.rendered_scores(np.stack([a.pose_array(), b.pose_array()]), shared_input(joint))
    assert js[1] <= js[0] + 1e-6  # the per-arm estimate is a finalist: the joint result is no worse
    assert b.left.score == b.right.score == pytest.approx(js[1], abs=1e-6)
    for s, arm in enumerate(b.arms):  # and it is near the truth
        assert np.linalg.norm(np.asarray(arm.joints2d["wrist"]) - shot.joints2d[s, 2]) < 15.0


def test_the_joint_stage_leaves_frames_with_the_arms_apart_alone(contact):
    (apart, joint), _, _ = contact
    from armpose_gpu.eval.scene import SceneRenderer

    from conftest import frames_apart_agree

    assert frames_apart_agree(joint, apart, SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=3), "joint_ms") >= 5


def test_label_masks_agree_between_backends(gpu):
    from armpose_gpu.backend import make_backend
    from armpose_gpu.model.solids import Label

    poses = ap.PoseSet.default().poses[[5, 500, 2500]]
    labels = np.array([int(Label.LEFT), int(Label.RIGHT), int(Label.LEFT)])
    offsets = np.array([[40, 30], [40, 30], [0, 0]])
    got = make_backend("wgpu", gpu).label_masks(CAMERA, BODY, poses, labels, offsets, (200, 150))
    want = make_backend("numpy").label_masks(CAMERA, BODY, poses, labels, offsets, (200, 150))
    assert got.shape == want.shape == (3, 150, 200)
    assert (got != want).mean() < 1e-3 and got.any()  # the GPU's float32 rays may flip a pixel on an edge


def test_the_rendered_union_scores_the_true_pose_best(contact):
    """The last word of the stage: both arms rendered, less the face, thinned and graded as the input is."""
    from armpose_gpu.model.pose import ELBOW

    (_, joint), truth, shot = contact
    joint.reset_tracking()
    joint.match_frame(shot.frame)
    stage = joint.views[0].joint
    shared = shared_input(joint)
    bent = truth.copy()
    bent[ELBOW[0]] -= 0.6  # the left forearm 34 degrees off
    sc = stage.rendered_scores(np.stack([truth, bent]), shared)
    assert sc[0] < 0.05 and sc[1] > 1.5 * sc[0], sc


def test_confidence_falls_with_the_score_and_the_hidden_part():
    from armpose_gpu.matching.result import CONFIDENCE_FIT, confidence

    assert confidence(0.0, 1.0) == 1.0
    assert confidence(CONFIDENCE_FIT, 1.0) == 0.0 and confidence(0.9, 1.0) == 0.0
    assert confidence(0.1, 0.5) == pytest.approx(0.5 * (1 - 0.1 / CONFIDENCE_FIT))
    assert 0.0 <= confidence(float("inf"), 1.0) <= 1.0


def test_every_found_arm_reports_a_confidence(contact):
    (_, joint), truth, shot = contact
    joint.reset_tracking()
    r = joint.match_frame(shot.frame)
    for arm in r.arms:
        assert 0.0 < arm.confidence <= 1.0
        assert arm.to_dict()["confidence"] == arm.confidence
    view = joint.views[0]
    assert np.all(view.visible_fraction(truth) <= 1.0) and np.all(view.visible_fraction(truth) > 0.3)
    # arms hanging at the sides: nothing hides them
    hanging = np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0, 0.1, 0.1])
    np.testing.assert_allclose(view.visible_fraction(hanging), 1.0)


# three held-out frames (cmu motion capture, tools/bench_accuracy.py --touching): the left forearm
# crosses the body to the right elbow while the right arm hangs straight
CROSSING_TO_THE_ELBOW = np.array(
    [
        [0.8305, -0.15901, -0.48213, 0.2292, 0.97325, -0.22279, 0.05515, 0.00996, 1.98922, 1.85867],
        [0.83997, -0.13757, -0.4925, 0.18155, 0.97688, -0.20131, 0.07186, -0.00434, 1.95479, 1.91838],
        [0.84891, -0.11595, -0.49597, 0.14117, 0.98073, -0.17624, 0.08103, -0.02336, 1.91975, 1.98869],
    ]
)


def test_a_forearm_across_to_the_other_elbow_leaves_the_hanging_arm_its_own(gpu):
    """The split gives the crossing forearm to the hanging arm, whose prefilter (by its part's box) then
    passes almost none of its templates as it is; the templates that lie within the shared region's box
    bring them (JointStage.shared_candidates). Before, the hanging arm's wrist stayed 40 px off."""
    from armpose_gpu.eval.scene import SceneRenderer

    camera = default_camera((640, 480))
    scene = SceneRenderer(camera, BODY, noise_sigma=2.0, seed=1)
    m = ap.Matcher(camera, BODY)
    m.set_background(scene.background)
    for q in CROSSING_TO_THE_ELBOW:
        shot = scene.render(q)
        r = m.match_frame(shot.frame)
        assert [a.status for a in r.arms] == ["merged", "merged"]
    errors = [np.linalg.norm(np.asarray(r.arms[s].joints2d["wrist"]) - shot.joints2d[s, 2]) for s in (0, 1)]
    assert errors[1] < 10.0 and errors[0] < 15.0, errors
