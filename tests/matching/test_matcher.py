"""The public API of DESIGN.md end to end: Matcher, set_background, match_frame, FrameResult."""

import json
import resource
from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.metrics import ArmErrors, arm_errors, summarise
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.poses.mocap import read_bvh, retarget

from conftest import touching_hands_pose

SIZE = (640, 480)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()
HELD_OUT = Path(ap.__file__).parent / "data" / "demo_heldout.bvh"  # not in the default pose set


@pytest.fixture(scope="module")
def poses():
    return ap.PoseSet(ap.PoseSet.default().poses[::3])  # a third of the library keeps the tests quick


@pytest.fixture(scope="module")
def scene():
    return SceneRenderer(CAMERA, BODY, noise_sigma=2.0, seed=21)


@pytest.fixture(scope="module")
def frames(scene):
    truth = retarget(read_bvh(HELD_OUT))[:40:4]
    return truth, [scene.render(p).frame for p in truth]


def make(poses, tmp_path_factory, **kw):
    return ap.Matcher(CAMERA, BODY, poses=poses, working_width=320, cache_dir=tmp_path_factory.mktemp("cache"), **kw)


@pytest.fixture(scope="module")
def matcher(gpu, poses, scene, tmp_path_factory):
    m = make(poses, tmp_path_factory)
    m.set_background(scene.background)
    return m


def test_result_has_the_design_fields(matcher, frames):
    truth, imgs = frames
    r = matcher.match_frame(imgs[0])
    for arm in (r.left, r.right):
        assert arm.found
        assert arm.shoulder_quat.shape == (4,) and np.linalg.norm(arm.shoulder_quat) == pytest.approx(1.0)
        assert isinstance(arm.elbow_angle, float)
        assert set(arm.joints3d) == set(arm.joints2d) == {"shoulder", "elbow", "wrist", "hand_tip"}
        assert arm.joints3d["wrist"].shape == (3,) and arm.joints2d["wrist"].shape == (2,)
        assert 0.0 <= arm.score <= 1.0
    # 2D joints are in pixels of the input frame (full resolution), not the working one
    np.testing.assert_allclose(r.left.joints2d["shoulder"], CAMERA.project(BODY.shoulder_position("left")), atol=1e-6)
    assert r.left.joints2d["wrist"][0] > r.right.joints2d["wrist"][0] - 200  # left arm on the image's right side
    assert {"segment_ms", "match_ms", "refine_ms", "total_ms"} <= set(r.timings)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["left"]["found"] is True and len(d["left"]["shoulder_quat"]) == 4


@pytest.mark.slow
def test_refinement_improves_on_the_best_template(gpu, poses, scene, frames, tmp_path_factory):
    truth, imgs = frames
    errs = {}
    modes = {
        "template": dict(refine=False, track=False),
        "refine": dict(refine=True, track=False),
        "silhouette": dict(refine=True, track=False, config=ap.MatchConfig(refine_model="silhouette")),
    }
    for name, kw in modes.items():
        m = make(poses, tmp_path_factory, **kw)
        m.set_background(scene.background)
        e = [ArmErrors(), ArmErrors()]
        for t, img in zip(truth, imgs):
            arm_errors(e, t, m.match_frame(img).pose_array(), BODY, CAMERA)
        errs[name] = np.mean([summarise(x)["wrist_2d_px"]["median"] for x in e])
        if name != "template":
            assert all(summarise(x)["found_rate"] >= 0.9 for x in e)
    # both refinement models (drawn bones, the default; rendered silhouettes) beat the template
    assert errs["refine"] < errs["template"] and errs["silhouette"] < errs["template"]


@pytest.mark.slow
def test_gpu_and_numpy_backends_pick_the_same_templates(gpu, poses, scene, frames, tmp_path_factory):
    truth, imgs = frames
    small = ap.PoseSet(poses.poses[::4])
    g = make(small, tmp_path_factory, refine=False, track=False)
    n = make(small, tmp_path_factory, refine=False, track=False, backend="numpy")
    for m in (g, n):
        m.set_background(scene.background)
    for img in imgs[:3]:
        a, b = g.match_frame(img), n.match_frame(img)
        for x, y in zip(a.arms, b.arms):
            assert x.found == y.found and x.candidates == y.candidates
            if x.found:
                np.testing.assert_allclose(x.shoulder_quat, y.shoulder_quat)
                # each backend built its own library (float32 vs float64 ray casts differ on a
                # few edge pixels), so the scores agree closely but not to 1e-5; eq.(2) itself is
                # held to 1e-5 on one library in test_score.py
                assert x.score == pytest.approx(y.score, abs=0.01)


def test_tracking_uses_the_previous_pose(matcher, frames):
    truth, imgs = frames
    matcher.reset_tracking()
    r1 = matcher.match_frame(imgs[0])
    r2 = matcher.match_frame(imgs[0])  # the same frame again: the previous pose is as good as it gets
    assert r1.left.source == "template"
    assert r2.left.source == "tracking" and r2.left.score <= r1.left.score + 1e-6


def test_a_matcher_resumed_after_the_frames_before_matches_as_one_run(matcher, scene, frames):
    """What `armpose-gpu batch` relies on: the previous pose, and the colours the last scene_memory frames
    taught the segmentation, are all a matcher carries; one resumed from them gives the run's results."""
    truth = retarget(read_bvh(HELD_OUT))[:120:3]
    imgs = [scene.render(p).frame for p in truth]
    colour = matcher.views[0].segmenter.skin_model.colour

    def match(f):
        r = matcher.match_frame(f)
        return {k: v for k, v in r.to_dict().items() if k != "timings"}, colour._lut.copy()

    matcher._resume(None, 0)  # a run's start: no pose, no colours, frame 0
    run = [match(f) for f in imgs[:30]]
    state = matcher._tracking_state()
    run += [match(f) for f in imgs[30:]]
    memory = matcher.scene_memory
    assert memory == 2 * ap.SegmentationConfig().colour_frames - 1 and memory < 30
    matcher._resume(state, 30)
    for f in imgs[30 - (memory - 1) : 30]:
        matcher._observe(f)
    resumed = [match(f) for f in imgs[30:]]
    assert [r for r, _ in resumed] == [r for r, _ in run[30:]]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(resumed, run[30:]))  # bit for bit
    matcher._resume(state, 30)  # with fewer frames before than the window, the colours are not the run's
    for f in imgs[30 - 3 : 30]:
        matcher._observe(f)
    assert not np.array_equal(match(imgs[30])[1], run[30][1])
    matcher.reset_tracking()


def test_match_frames_gives_match_frames_results_reading_one_frame_ahead(matcher, frames):
    _, imgs = frames
    colour = matcher.views[0].segmenter.skin_model.colour

    def plain(r):
        return {k: v for k, v in r.to_dict().items() if k != "timings"}

    matcher._resume(None, 0)
    one_by_one = [plain(matcher.match_frame(f)) for f in imgs]
    lut = colour._lut.copy()
    matcher._resume(None, 0)
    read = []

    def source():
        for f in imgs:
            read.append(f)
            yield f

    results = []
    for r in matcher.match_frames(source()):
        assert len(read) - len(results) in (1, 2)  # the next frame is read (and prepared) ahead
        results.append(r)
    assert [plain(r) for r in results] == one_by_one
    assert np.array_equal(colour._lut, lut)  # the segmentation learnt the same, bit for bit
    assert all(r.timings["total_ms"] >= r.timings["segment_ms"] > 0 for r in results)
    # a bad frame: the frames before it are matched, then its error, in its turn
    got = []
    with pytest.raises(ValueError, match="frame"):
        for r in matcher.match_frames([imgs[0], imgs[1], imgs[2][:100]]):
            got.append(r)
    assert len(got) == 2
    # leaving early stops the reading
    it = matcher.match_frames(imgs)
    next(it)
    it.close()
    matcher.reset_tracking()


def test_touching_hands_are_found_in_a_single_frame(gpu, poses, scene, tmp_path_factory):
    # both forearms raised in front of the chest, the hands touching: one skin region, no
    # previous frame to split it by; a best effort for each arm, flagged "merged"
    truth = touching_hands_pose()
    m = make(poses, tmp_path_factory, track=False)
    m.set_background(scene.background)
    r = m.match_frame(scene.render(truth).frame)
    errs = [ArmErrors(), ArmErrors()]
    arm_errors(errs, truth, r.pose_array(), BODY, CAMERA)
    for a, e in zip(r.arms, errs):
        assert a.found and a.status == "merged"
        assert e.wrist2d[0] < 12.0 and e.elbow2d[0] < 12.0, (e.wrist2d, e.elbow2d)


def test_module_level_match_frame(gpu, poses, scene, frames, tmp_path_factory):
    truth, imgs = frames
    ap.set_background(
        scene.background,
        camera=CAMERA,
        body=BODY,
        poses=poses,
        working_width=320,
        cache_dir=tmp_path_factory.mktemp("c"),
        refine=False,
    )
    r = ap.match_frame(imgs[0])
    assert r.left.found and r.right.found


def test_bad_input(matcher, gpu, poses, tmp_path_factory):
    fresh = make(poses, tmp_path_factory)
    with pytest.raises(ValueError, match="no background"):
        fresh.match_frame(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ValueError, match="640x480 was expected"):
        matcher.match_frame(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        matcher.match_frame(np.full((480, 640, 3), np.nan, np.float32))
    with pytest.raises(ValueError, match="empty"):
        matcher.match_frame(np.zeros((0, 0, 3), np.uint8))
    with pytest.raises(ValueError, match="background is 320x240"):
        matcher.set_background(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="backend"):
        ap.Matcher(CAMERA, BODY, backend="cuda")
    with pytest.raises(ValueError, match="Camera"):
        ap.Matcher(np.eye(3, 4), BODY)
    # a frame without the subject: both arms not found, nothing raised
    r = matcher.match_frame(matcher.segmenter.background.image)
    assert not r.left.found and not r.right.found and r.left.shoulder_quat is None
    assert r.to_dict()["left"]["status"] == "missing"


def test_memory_stays_flat_over_a_long_run(matcher, frames):
    truth, imgs = frames
    for img in imgs * 3:
        matcher.match_frame(img)  # warm-up: buffers reach their sizes
    start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(10):
        for img in imgs:
            matcher.match_frame(img)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - start) / 1024
    assert grown_mb < 20


@pytest.mark.slow
def test_a_close_camera_lowers_the_working_resolution(gpu, tmp_path):
    # arms this large would not fit the thinning kernel's workgroup memory at 640 px
    cam = ap.Camera.look_at(eye=(0, 0.55, 1.3), target=(0, 0.5, 0), image_size=(1280, 960), fov_y_deg=60)
    m = ap.Matcher(cam, BODY, poses=ap.PoseSet(ap.PoseSet.default().poses[::20]), cache_dir=tmp_path, refine=False)
    assert m.work_camera.image_size[0] < 640
    scene = SceneRenderer(cam, BODY, seed=2)
    m.set_background(scene.background)
    r = m.match_frame(scene.render(ap.PoseSet.default().poses[20]).frame)
    assert r.left.found and r.right.found
    assert r.left.joints2d["shoulder"][0] > 640  # reported in pixels of the 1280-wide frame
