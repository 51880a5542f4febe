"""Face and arm extraction on synthetic frames with known ground truth."""

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model.solids import Label
from armpose_gpu.poses.mocap import read_bvh, retarget
from armpose_gpu.reference.morphology import dilate, graded_chain
from armpose_gpu.segmentation import BackgroundModel, SegmentationConfig, Segmenter, Status, estimate_noise_sigma

from conftest import TRAIN_CLIPS, touching_hands_pose

SIZE = (640, 480)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()


def mocap_poses(step: int) -> np.ndarray:
    """Poses from every clip (arms above the head, crossing, hanging...), every step-th frame."""
    return np.concatenate([retarget(read_bvh(c))[::step] for c in TRAIN_CLIPS])


def touching(labels: np.ndarray, gap: int = 14) -> bool:
    """Do the true arm / face skin regions come within ``gap`` px of each other (they merge)?"""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (gap + 1, gap + 1))
    d = [cv2.dilate((labels == lab).astype(np.uint8), k) > 0 for lab in (Label.LEFT, Label.RIGHT, Label.FACE)]
    return bool((d[0] & d[1]).any() or (d[0] & d[2]).any() or (d[1] & d[2]).any())


def evaluate(scene, seg, poses):
    """(separate frames, correctly assigned, touching frames, touching frames never wrong, IoUs)."""
    n_sep = ok_sep = n_touch = ok_touch = 0
    ious = []
    for p in poses:
        fr = scene.render(p)
        s = seg.segment(fr.frame)
        merged_truth = touching(fr.labels)
        right = True
        for side, lab in ((0, Label.LEFT), (1, Label.RIGHT)):
            truth = fr.labels == lab
            arm = s.arms[side]
            if truth.sum() < 30:  # hidden: it must not claim the other arm
                if arm.found and (arm.region.full_mask(SIZE) & (fr.labels == 3 - lab)).sum() > 0.5 * arm.region.area:
                    right = False
                continue
            if arm.status == Status.FOUND:
                m = arm.region.full_mask(SIZE)
                iou = (m & truth).sum() / (m | truth).sum()
                right &= iou >= 0.5
                if not merged_truth:
                    ious.append(iou)
            elif arm.status == Status.MISSING or not merged_truth:
                right = False
        if merged_truth:
            n_touch += 1
            ok_touch += right
        else:
            n_sep += 1
            ok_sep += right
    return n_sep, ok_sep, n_touch, ok_touch, np.array(ious)


@pytest.fixture(scope="module")
def segmenter(gpu):
    return Segmenter(CAMERA, BODY)


@pytest.mark.slow
def test_clean_frames_masks_and_assignment(segmenter):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=1)
    segmenter.set_background(scene.background)
    n_sep, ok_sep, n_touch, ok_touch, ious = evaluate(scene, segmenter, mocap_poses(45))
    assert n_sep >= 50 and n_touch >= 5
    assert ok_sep / n_sep >= 0.99
    assert ok_touch == n_touch  # overlapping arms say merged (or are right), never wrong
    assert np.percentile(ious, 1) >= 0.95 and ious.min() >= 0.95


@pytest.mark.slow
def test_heavy_noise_blobs_and_holes(segmenter):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=8.0, seed=2, blobs=12, holes=12)
    segmenter.set_background(scene.background)
    n_sep, ok_sep, n_touch, ok_touch, _ = evaluate(scene, segmenter, mocap_poses(45))
    assert (ok_sep + ok_touch) / (n_sep + n_touch) >= 0.97


def test_left_arm_is_on_the_image_right_and_graded(segmenter):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=3)
    segmenter.set_background(scene.background)
    pose = ap.Pose(np.array([0.8, 0, 0, 0.6]), np.array([0.8, 0, 0, -0.6]), 0.3, 0.3)  # both arms out sideways
    s = segmenter.segment(scene.render(pose).frame)
    assert s.left.found and s.right.found and s.face is not None
    assert s.left.region.cog[0] > s.face.cog[0] > s.right.region.cog[0]
    for arm in s.arms:
        assert arm.graded.max() == 255 and arm.sum_p2 == pytest.approx(np.sum(arm.graded.astype(float) ** 2))
        # the same chain as the reference on the same mask
        x0, y0, x1, y1 = arm.bbox
        m = arm.region.full_mask(SIZE)
        ref = graded_chain(m, segmenter.params.dilate_radius, segmenter.params.grade_radius)
        assert np.abs(ref[y0:y1, x0:x1].astype(int) - arm.graded.astype(int)).max() <= 1
        # the GPU thinned the labeling's dilation: it must be the chain's own dilation
        rx0, ry0, rx1, ry1 = arm.region.bbox
        assert arm.region.dilated is not None
        assert np.array_equal(dilate(m, segmenter.params.dilate_radius)[ry0:ry1, rx0:rx1], arm.region.dilated)
        assert arm.aspect > 0 and arm.centre is not None


def test_gpu_and_numpy_backends_agree(segmenter):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=3.0, seed=4)
    ref = Segmenter(CAMERA, BODY, backend="numpy")
    ref.set_background(scene.background)
    segmenter.set_background(scene.background)
    for p in mocap_poses(400)[:6]:
        f = scene.render(p).frame
        a, b = segmenter.segment(f), ref.segment(f)
        for x, y in zip(a.arms, b.arms):
            assert x.status == y.status and x.bbox == y.bbox
            if x.graded is not None:
                assert np.abs(x.graded.astype(int) - y.graded.astype(int)).max() <= 1


def test_arm_out_of_view_is_missing(segmenter):
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=5)
    segmenter.set_background(scene.background)
    behind = ap.Pose(np.array([0.9659, 0.2588, 0, 0]), np.array([1.0, 0, 0, 0]), 0.2, 0.0)  # left arm behind the back
    s = segmenter.segment(scene.render(behind).frame)
    assert s.right.found
    assert s.left.status in (Status.MISSING, Status.FOUND)
    if s.left.found:  # what is visible of it must be its own skin
        fr = scene.render(behind)
        m = s.left.region.full_mask(SIZE)
        assert (m & (fr.labels == Label.LEFT)).sum() > 0.5 * m.sum()


def test_median_background_and_noise_estimate():
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=5.0, seed=6)
    frames = [scene._noisy(scene._clean_background) for _ in range(5)]
    bg = BackgroundModel(frames)
    assert 3.5 < bg.noise_sigma < 6.5
    single = BackgroundModel(frames[0])
    assert 3.0 < single.noise_sigma < 7.0
    assert estimate_noise_sigma(np.full((50, 50), 80.0)) == pytest.approx(0.0)


def test_background_adaptation_never_learns_the_subject(gpu):
    seg = Segmenter(CAMERA, BODY)
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=7)
    seg.set_background(BackgroundModel(scene.background, adapt_rate=0.5))
    fr = scene.render(ap.Pose.rest())
    for _ in range(10):
        s = seg.segment(fr.frame)
    assert s.left.found and s.right.found  # still seen after many adaptive updates


def test_bad_input_gives_clear_errors_or_missing(segmenter):
    seg = Segmenter(CAMERA, BODY)
    frame = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(ValueError, match="no background set"):
        seg.segment(frame)
    seg.set_background(frame)
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        seg.segment(np.zeros((480, 640), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        seg.segment(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(ValueError, match="640x480 was expected"):
        seg.segment(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="empty"):
        seg.segment(np.zeros((0, 640, 3), np.uint8))
    with pytest.raises(ValueError, match="numpy array"):
        seg.segment([[1, 2, 3]])
    s = seg.segment(frame)  # nothing in front of the background
    assert s.left.status == s.right.status == Status.MISSING and s.face is None
    s = seg.segment(np.full((480, 640, 3), 255, np.uint8))  # everything foreground and bright
    assert all(a.status in (Status.MISSING, Status.MERGED) for a in s.arms)
    with pytest.raises(ValueError, match="at least one frame"):
        BackgroundModel([])


def test_configured_thresholds_are_used(gpu):
    config = SegmentationConfig(skin_model="brightness", diff_threshold=30, brightness_threshold=90)
    seg = Segmenter(CAMERA, BODY, config=config)
    scene = SceneRenderer(CAMERA, BODY, seed=8)
    seg.set_background(scene.background)
    s = seg.segment(scene.render(ap.Pose.rest()).frame)
    assert s.thresholds["diff"] == 30.0 and s.thresholds["brightness"] == 90.0
    assert s.thresholds["low_contrast"] is False and s.left.found and s.right.found


def test_arms_merged_with_each_other_are_split_by_a_previous_pose(gpu):
    # both forearms raised in front of the chest, the hands touching: one region
    pose = touching_hands_pose()
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=9)
    seg = Segmenter(CAMERA, BODY)
    seg.set_background(scene.background)
    fr = scene.render(pose)
    s = seg.segment(fr.frame)
    if not (s.left.status == s.right.status == Status.MERGED):
        pytest.skip("this pose did not merge the arms in this scene")
    assert seg.split_merged(s, CAMERA.project(ap.forward_kinematics(BODY, pose)[0]))
    for arm, lab in ((s.left, Label.LEFT), (s.right, Label.RIGHT)):
        assert arm.best_effort and arm.usable and arm.graded.max() == 255
        m = arm.region.full_mask(SIZE)
        assert (m & (fr.labels == lab)).sum() > 0.8 * m.sum()  # mostly its own skin


def test_arms_merged_with_each_other_are_split_at_the_shoulders_without_a_pose(gpu):
    # the same touching hands, with no estimate to split by (a first frame): grown from the shoulders
    pose = touching_hands_pose()
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=9)
    seg = Segmenter(CAMERA, BODY, backend="numpy")
    seg.set_background(scene.background)
    fr = scene.render(pose)
    s = seg.segment(fr.frame)
    assert s.left.status == s.right.status == Status.MERGED and not s.left.usable
    assert seg.split_merged_at_shoulders(s)
    for arm, lab in ((s.left, Label.LEFT), (s.right, Label.RIGHT)):
        assert arm.best_effort and arm.usable and arm.status == Status.MERGED
        m = arm.region.full_mask(SIZE)
        truth = fr.labels == lab
        assert (m & truth).sum() > 0.9 * m.sum()  # its own skin
        assert (m & truth).sum() > 0.7 * truth.sum()  # most of it (the hands near the chin are the face's)
    # and drawn again by the pose: the shared region is kept for it
    assert s.shared is not None and seg.split_merged(s, CAMERA.project(ap.forward_kinematics(BODY, pose)[0]))


def test_an_arm_across_the_face_is_not_taken_for_both_arms(gpu):
    # the left arm raised across the face (one region with it), the right hand at the left
    # shoulder: the right arm's region is nearest to both shoulders (a salsa frame, CMU A13)
    pose = np.array([0.5904, -0.6335, -0.3402, 0.3666, 0.9037, -0.354, 0.2034, 0.129, 1.4863, 1.102])
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=11)
    seg = Segmenter(CAMERA, BODY, backend="numpy")
    seg.set_background(scene.background)
    fr = scene.render(pose)
    s = seg.segment(fr.frame)
    assert touching(fr.labels)
    assert s.left.status == Status.MERGED and s.left.best_effort and s.left.usable  # with the face
    assert s.right.status == Status.FOUND
    m = s.right.region.full_mask(SIZE)
    assert (m & (fr.labels == Label.RIGHT)).sum() > 0.9 * m.sum()
    m = s.left.region.full_mask(SIZE)
    assert (m & (fr.labels == Label.LEFT)).sum() > 0.8 * m.sum()


def test_an_arm_on_a_smaller_face_than_the_models_is_merged_not_missing(gpu):
    # a slimmer subject (radii and head x0.8): the face and the left hand at it are one region
    # no larger than the model's face, but with an arm's worth of skin outside where it is seen
    pose = np.array([0.6208, -0.6991, -0.341, 0.0979, 0.662, -0.6761, -0.0997, -0.3077, 1.2041, 0.3928])
    scene = SceneRenderer(CAMERA, BODY.scaled_radii(0.8), noise_sigma=2.0, seed=4)
    seg = Segmenter(CAMERA, BODY, backend="numpy")
    seg.set_background(scene.background)
    fr = scene.render(pose)
    s = seg.segment(fr.frame)
    assert s.face is not None and s.face.area < SegmentationConfig().face_area_factor * seg.face_area_px
    assert s.left.status == Status.MERGED and s.left.usable
    assert s.right.status == Status.FOUND
    m = s.left.region.full_mask(SIZE)
    assert (m & (fr.labels == Label.LEFT)).sum() > 0.8 * m.sum()


def skin_blob(frame, centre, size=9):
    """A bright speck (false foreground as bright as skin) of size x size pixels at ``centre``."""
    out = frame.copy()
    x, y = (int(round(v)) for v in centre)
    out[y - size // 2 : y + size // 2 + 1, x - size // 2 : x + size // 2 + 1] = (200, 190, 230)
    return out


def test_a_speck_at_the_shoulder_does_not_take_the_arms_place(gpu):
    seg = Segmenter(CAMERA, BODY, backend="numpy")
    scene = SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=12)
    seg.set_background(scene.background)
    # the left arm hanging, a little away from the body; a speck of skin right at the shoulder
    pose = ap.Pose(np.array([0.98, 0, 0, 0.2]), np.array([0.98, 0, 0, -0.2]), 0.4, 0.4)
    fr = scene.render(pose)
    shoulder = seg.shoulder_px[0] + np.array([0.0, -12.0])
    s = seg.segment(skin_blob(fr.frame, shoulder))
    assert any(r.area < 200 for r in s.regions)  # the speck is a region of its own
    m = s.left.region.full_mask(SIZE)
    truth = fr.labels == Label.LEFT
    assert s.left.found and (m & truth).sum() / (m | truth).sum() > 0.9
    # both arms in one region and a speck at one shoulder: merged, not split onto the speck
    fr = scene.render(touching_hands_pose())
    clean = seg.segment(fr.frame)
    if not (clean.left.status == clean.right.status == Status.MERGED):
        pytest.skip("this pose did not merge the arms in this scene")
    s = seg.segment(skin_blob(fr.frame, shoulder))
    assert s.left.status == s.right.status == Status.MERGED


def test_several_cameras_graded_in_one_batch_as_each_alone(gpu):
    # grade_views sends every camera's arms through the chain in one batch (one submit); each camera's
    # crops are what its own segment() gives, also beside a camera of another size (its own batch)
    from armpose_gpu.backend import make_backend
    from armpose_gpu.gpu.kernel import submits
    from armpose_gpu.segmentation.segmenter import grade_views

    backend = make_backend("wgpu", gpu)  # one backend, as a matcher's views share theirs
    small = default_camera((320, 240))
    cams = [CAMERA, CAMERA, small]
    scenes = [SceneRenderer(c, BODY, noise_sigma=2.0, seed=5 + i) for i, c in enumerate(cams)]
    poses = ap.PoseSet.default().poses[[100, 2500, 4000]]
    frames = [sc.render(p).frame for sc, p in zip(scenes, poses)]

    def segmenters():
        out = [Segmenter(c, BODY, backend=backend) for c in cams]
        for s, sc in zip(out, scenes):
            s.set_background(sc.background)
        return out

    alone = [s.segment(f) for s, f in zip(segmenters(), frames)]
    segs = segmenters()
    pending = [s.prepare(f) for s, f in zip(segs, frames)]
    n0 = submits()
    graded = grade_views(segs, pending)
    assert submits() - n0 == 2  # the two 640x480 cameras in one batch, the 320x240 one in its own
    batched = [s.finish(p, crops, ms) for s, p, (crops, ms) in zip(segs, pending, graded)]
    for a, b in zip(alone, batched):
        for x, y in zip(a.arms, b.arms):
            assert x.status == y.status and x.bbox == y.bbox
            if x.graded is not None:
                np.testing.assert_array_equal(x.graded, y.graded)
        assert b.timings["grade_ms"] >= 0 and set(b.timings) == set(a.timings)
    assert sum(a.graded is not None for s in batched for a in s.arms) >= 4
