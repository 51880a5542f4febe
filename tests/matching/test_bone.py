"""Drawn bones (refinement's model image): the GPU entry point against its NumPy reference,
the properties of eq.(2), and the bone against the thinned render it stands for."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.matching.bone import bone_boxes, bone_segments
from armpose_gpu.matching.scorers import BoneScorer
from armpose_gpu.reference.bone import EMPTY, grade_bone, polyline, score_bone
from armpose_gpu.reference.morphology import grade, grade_value_table
from armpose_gpu.reference.score import eq2
from armpose_gpu.segmentation import ArmInput, Segmenter, Status
from armpose_gpu.templates.renderer import ModelImageRenderer

SIZE = (320, 240)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()
R = 5


@pytest.fixture(scope="module")
def kernel(gpu):
    from armpose_gpu.gpu.score import ScoreKernel

    return ScoreKernel(None, gpu)


def bone_input(segments, side, box=None):
    box = tuple(int(v) for v in (box if box is not None else bone_boxes(segments[None], R, SIZE)[0]))
    m = np.floor(grade_bone(segments, box, R) + 0.5).astype(np.uint8)
    return ArmInput(side=side, status=Status.FOUND, graded=m, bbox=box, sum_p2=float(np.sum(m.astype(float) ** 2)))


def test_reference_grade_is_the_chains_grade_of_a_straight_skeleton():
    # a horizontal polyline on pixel centres: its grade is the chain's grade of that skeleton row
    pts = np.array([[10.0, 20.0], [20.0, 20.0], [30.0, 20.0], [40.0, 20.0]])
    box = (0, 0, 60, 40)
    skel = np.zeros((40, 60), bool)
    skel[20, 10:41] = True
    chain = grade(skel, R).astype(float)
    ours = grade_bone(polyline(pts), box, R)
    assert np.abs(chain - ours).max() <= 0.5 + 1e-9  # the chain rounds to u8
    assert ours.max() == pytest.approx(255.0) and ours[0, 0] == 0.0
    assert grade_value_table(R)[0] == 255


def test_kernel_equals_reference(kernel):
    rng = np.random.default_rng(1)
    poses = ap.PoseSet.default().poses[rng.choice(4796, 40, replace=False)]
    sides = np.tile([0, 1], 20)
    pts = bone_segments(CAMERA, BODY, poses, sides)
    boxes = bone_boxes(pts, R, SIZE)
    inputs = [bone_input(pts[0], 0), bone_input(pts[1], 1)]
    kernel.set_inputs(inputs)
    got = kernel.score_bones(pts, boxes, sides, R)
    want = [
        score_bone(inputs[s].graded, inputs[s].bbox, inputs[s].sum_p2, p, b, R) for p, b, s in zip(pts, boxes, sides)
    ]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[0] < 1e-3 and got[1] < 1e-3  # each input is (the rounding of) the first two bones
    assert np.argmin(got[::2]) == 0 and np.argmin(got[1::2]) == 0


def test_identical_scores_zero_disjoint_one_empty_no_nan(kernel):
    pts = polyline(np.array([[40.0, 40.0], [60.0, 60.0], [80.0, 60.0], [90.0, 70.0]]))[None]
    box = bone_boxes(pts, R, SIZE)
    exact = grade_bone(pts[0], box[0], R)
    # an input equal to the model up to u8 rounding scores ~0
    inp = bone_input(pts[0], 0)
    assert score_bone(inp.graded, inp.bbox, inp.sum_p2, pts[0], box[0], R) < 1e-4
    assert eq2(float(np.sum(exact * exact)), float(np.sum(exact * exact)), float(np.sum(exact * exact))) == 0.0
    far = pts + np.array([200.0, 150.0])
    kernel.set_inputs([inp, None])
    got = kernel.score_bones(
        np.concatenate([pts, far]), np.concatenate([box, bone_boxes(far, R, SIZE)]), np.array([0, 0]), R
    )
    assert got[0] < 1e-3 and got[1] == 1.0
    # no input for the arm, and a bone entirely outside the image: 1, never NaN
    off = pts - np.array([500.0, 500.0])
    kernel.set_inputs([None, None])
    got = kernel.score_bones(
        np.concatenate([pts, off]), np.concatenate([box, bone_boxes(off, R, SIZE)]), np.array([0, 1]), R
    )
    assert np.all(got == 1.0)
    assert score_bone(None, None, 0.0, off[0], bone_boxes(off, R, SIZE)[0], R) == 1.0


def test_degenerate_bone_a_point():
    # a forearm pointing at the camera: segments of length ~0 must give a disc, not NaN
    pts = polyline(np.full((4, 2), 50.0))
    m = grade_bone(pts, (30, 30, 70, 70), R)
    assert np.isfinite(m).all() and m[20, 20] == pytest.approx(255.0) and m[20, 20 + R + 1] == 0.0


@pytest.mark.slow
def test_bone_stands_for_the_thinned_render():
    """eq.(2) between the bone and the chain's template of the same pose is small."""
    cam = default_camera((640, 480))
    rng = np.random.default_rng(2)
    poses = ap.PoseSet.default().poses[rng.choice(4796, 24, replace=False)]
    rend = ModelImageRenderer(cam, BODY, backend="numpy")
    r = rend.params.grade_radius
    scores = []
    for side in (0, 1):
        crops = rend.render(poses, np.full(len(poses), side))
        pts = bone_segments(cam, BODY, poses, side)
        boxes = bone_boxes(pts, r, cam.image_size)
        for c, p, b in zip(crops, pts, boxes):
            if c.image.size:
                scores.append(score_bone(c.image, c.bbox, float(np.sum(c.image.astype(float) ** 2)), p, b, r))
    assert np.median(scores) < 0.06 and np.percentile(scores, 75) < 0.12


def test_scorer_backends_agree_on_a_frame(gpu, kernel):
    scene = SceneRenderer(CAMERA, BODY, seed=5)
    seg = Segmenter(CAMERA, BODY, backend="numpy")
    seg.set_background(scene.background)
    truth = ap.PoseSet.default().poses[300]
    s = seg.segment(scene.render(truth).frame)
    g = BoneScorer(CAMERA, BODY, R, kernel=kernel)
    n = BoneScorer(CAMERA, BODY, R, backend="numpy")
    g.set_inputs(s.arms)
    n.set_inputs(s.arms)
    rng = np.random.default_rng(3)
    poses = np.concatenate([truth[None], ap.PoseSet.default().poses[rng.choice(4796, 15)]])
    sides = np.tile([0, 1], 8)
    poses[1] = truth
    a, b = g.score(poses, sides), n.score(poses, sides)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert a[0] < 0.2 and a[1] < 0.2  # the true pose's bones fit the rendered arms
    with pytest.raises(ValueError, match="backend"):
        BoneScorer(CAMERA, BODY, R, backend="cuda")


def test_refine_model_is_checked():
    assert ap.MatchConfig().refine_model == "bone"
    with pytest.raises(ValueError, match="refine_model"):
        ap.MatchConfig(refine_model="mesh")


def test_hidden_links_are_cut_and_empty_segments_are_absent(kernel):
    # a link given as EMPTY contributes nothing, on the GPU and in the reference
    seg = polyline(np.array([[40.0, 40.0], [60.0, 60.0], [80.0, 60.0], [90.0, 70.0]]))
    cut = seg.copy()
    cut[2] = EMPTY
    box = bone_boxes(seg[None], R, SIZE)[0]
    np.testing.assert_array_equal(grade_bone(cut, box, R), grade_bone(seg[:2], box, R))
    inp = bone_input(seg, 0)
    kernel.set_inputs([inp, None])
    boxes = bone_boxes(np.stack([seg, cut, np.stack([EMPTY] * 6).reshape(3, 2, 2)]), R, SIZE)
    assert tuple(boxes[2]) == (0, 0, 0, 0)  # nothing visible: an empty box
    got = kernel.score_bones(np.stack([seg, cut, cut]), np.stack([box, boxes[1], boxes[2]]), np.zeros(3, np.int64), R)
    want = [
        score_bone(inp.graded, inp.bbox, inp.sum_p2, x, b, R)
        for x, b in zip((seg, cut, cut), (box, boxes[1], boxes[2]))
    ]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[0] < got[1] < 1.0 and got[2] == 1.0


def test_occluded_bones_fit_the_rendered_arm_better():
    """Poses of the pose set where the torso, the head or the other arm hides part of an arm:
    the bone without its hidden part scores better against the rendered (occluded) arm."""
    cam = default_camera((640, 480))
    poses = ap.PoseSet.default().poses
    sides = np.zeros(len(poses), np.int64)
    full = bone_segments(cam, BODY, poses, sides, occlusion=False)
    seen = bone_segments(cam, BODY, poses, sides)
    cut = np.flatnonzero(np.abs(np.where(seen > EMPTY[0] / 2, seen, 0) - full).reshape(len(poses), -1).max(axis=1) > 5)
    assert 0 < len(cut) < 0.2 * len(poses)
    # an arm with nothing in front of it is the plain polyline
    np.testing.assert_allclose(seen[0], full[0]) if 0 not in cut else None
    scene = SceneRenderer(cam, BODY, noise_sigma=1.0, seed=7)
    seg = Segmenter(cam, BODY, backend="numpy")
    seg.set_background(scene.background)
    with_occ = BoneScorer(cam, BODY, 10, backend="numpy")
    without = BoneScorer(cam, BODY, 10, backend="numpy", occlusion=False)
    gains = []
    for k in cut[:: max(1, len(cut) // 24)]:
        s = seg.segment(scene.render(poses[k]).frame)
        if s.left.status != Status.FOUND:  # merged with the other arm or the face: not the arm alone
            continue
        with_occ.set_inputs(s.arms)
        without.set_inputs(s.arms)
        gains.append(without.score(poses[k : k + 1], [0])[0] - with_occ.score(poses[k : k + 1], [0])[0])
        if len(gains) == 6:
            break
    assert len(gains) >= 3
    # much better where a large part is hidden, a little worse at most where the cut is coarse
    assert np.mean(gains) > 0.05 and max(gains) > 0.2 and min(gains) > -0.05, gains


def test_kernel_equals_reference_at_every_column_offset(kernel):
    # the kernel reads the input 4 columns a time (one texel of a shifted copy): a bone moved one
    # column at a time across an input box, off both its edges, at every alignment of the texels
    pts = polyline(np.array([[60.0, 50.0], [90.0, 80.0], [120.0, 80.0], [135.0, 90.0]]))
    inp = bone_input(pts, 1, box=(70, 40, 121, 100))  # the box clips the bone at both sides, odd width
    kernel.set_inputs([None, inp])
    shifts = np.arange(-40, 41, dtype=float)
    segs = np.stack([pts + np.array([dx, 0.3 * dx]) for dx in shifts])
    boxes = bone_boxes(segs, R, SIZE)
    got = kernel.score_bones(segs, boxes, np.ones(len(segs), np.int64), R)
    want = [score_bone(inp.graded, inp.bbox, inp.sum_p2, s, b, R) for s, b in zip(segs, boxes)]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[40] < got[36] and got[40] < got[44]  # the unshifted bone fits its input best
    # both arms' bones together, the second arm's columns overlapping the first's (an X)
    other = pts.copy()
    other[..., 0] = 195.0 - other[..., 0]
    pairs = np.concatenate([segs, np.broadcast_to(other, segs.shape)], axis=1)
    pboxes = bone_boxes(pairs, R, SIZE)
    got = kernel.score_bones(pairs, pboxes, np.ones(len(pairs), np.int64), R)
    want = [score_bone(inp.graded, inp.bbox, inp.sum_p2, s, b, R) for s, b in zip(pairs, pboxes)]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_link_visibility_memo_answers_as_computed_and_keeps_cameras_apart():
    from armpose_gpu.matching import bone

    poses = ap.PoseSet.default().poses[[5, 900, 2100, 3300]]
    sides = np.array([0, 1, 1, 0])
    other = default_camera((640, 480))
    first = bone.link_visibility(CAMERA, BODY, poses, sides)
    again = bone.link_visibility(CAMERA, BODY, poses[[1, 0]], sides[[1, 0]])  # from the memo
    np.testing.assert_array_equal(again, first[[1, 0]])
    np.testing.assert_array_equal(first, bone._link_visibility(CAMERA, BODY, poses, sides))
    again[:] = -1.0  # an answer is the caller's: changing it leaves the memo as it was
    np.testing.assert_array_equal(bone.link_visibility(CAMERA, BODY, poses, sides), first)
    # another camera or body is another question
    np.testing.assert_array_equal(
        bone.link_visibility(other, BODY, poses, sides), bone._link_visibility(other, BODY, poses, sides)
    )
    wide = ap.BodyModel(shoulder_width=BODY.shoulder_width + 0.1)
    np.testing.assert_array_equal(
        bone.link_visibility(CAMERA, wide, poses, sides), bone._link_visibility(CAMERA, wide, poses, sides)
    )


def test_link_visibility_is_each_sample_against_each_solid():
    """link_visibility's rays in one batch against a sample-by-sample loop over the solids (box, head,
    neck and the other arm's three capsules, each its own call), on poses where the torso, the head,
    the neck and the other arm hide links, for a camera in front and one behind, and two bodies."""
    from armpose_gpu.matching import bone
    from armpose_gpu.model.raycast import box_t, capsule_t, ellipsoid_t
    from armpose_gpu.model.solids import static_solids

    from conftest import random_poses

    rng = np.random.default_rng(7)
    # the pose set's, and rotations of every kind (that reach behind the neck and the head)
    poses = np.concatenate([ap.PoseSet.default().poses[rng.choice(4796, 200, replace=False)], random_poses(200, 3)])
    sides = rng.integers(0, 2, len(poses))
    cams = [CAMERA, ap.Camera.look_at(eye=(0.3, 1.9, -2.0), target=(0.0, 0.45, 0.0), image_size=(640, 480))]
    hidden = 0
    for cam in cams:
        for body in (BODY, ap.BodyModel(shoulder_width=0.3, forearm_radius=0.05, hand_radius=0.05)):
            got = bone._link_visibility(cam, body, poses, sides)
            j = ap.forward_kinematics(body, poses)
            st, o = static_solids(body), cam.center
            ts = np.linspace(0.0, 1.0, bone.SAMPLES_PER_LINK)
            radii = (body.upper_arm_radius, body.forearm_radius, body.hand_radius)
            for i, s in enumerate(sides):
                world = bone._bone_world(body, j[i : i + 1, s])[0]
                ob = j[i, 1 - s]
                hand_end = ob[3] - body.hand_radius * ((ob[3] - ob[2]) / body.hand_length)
                caps = [(st.neck_a, st.neck_b, st.neck_radius)] + list(zip(ob[:3], [ob[1], ob[2], hand_end], radii))
                want = np.zeros((3, 2))
                want[:, 1] = 1.0
                for link in range(3):
                    pts = world[link] + (world[link + 1] - world[link]) * ts[:, None]
                    d = pts - o
                    dist = np.linalg.norm(d, axis=1)
                    rd = d / dist[:, None]
                    t = np.minimum(
                        box_t(o, rd, st.box_min, st.box_max), ellipsoid_t(o, rd, st.head_centre, st.head_radii)
                    )
                    for a, b, r in caps:
                        t = np.minimum(t, capsule_t(o, rd, a, b, r))
                    seen = t >= dist - radii[link]
                    if not seen.any():
                        want[link] = np.nan
                        continue
                    first, last = np.argmax(seen), len(ts) - 1 - np.argmax(seen[::-1])
                    step = ts[1] - ts[0]
                    want[link] = (
                        ts[first] - step / 2 if first else 0.0,
                        ts[last] + step / 2 if last < len(ts) - 1 else 1.0,
                    )
                np.testing.assert_allclose(got[i], want, atol=1e-12)
            hidden += int(np.isnan(got[..., 0]).sum() + ((got[..., 0] > 0) | (got[..., 1] < 1)).sum())
    assert hidden > 50  # the poses do hide links: the test reaches the occluders
