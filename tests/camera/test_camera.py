import numpy as np
import pytest

import armpose_gpu as ap


def cam():
    return ap.Camera.look_at(eye=(0.3, 0.7, 2.4), target=(0, 0.45, 0), image_size=(640, 480))


def test_front_camera_puts_subject_left_on_image_right():
    c = ap.Camera.look_at(eye=(0, 0.5, 2.5), target=(0, 0.5, 0), image_size=(640, 480))
    left = c.project([0.3, 0.5, 0])
    right = c.project([-0.3, 0.5, 0])
    assert left[0] > 319.5 > right[0]
    assert c.project([0, 1.0, 0])[1] < 239.5  # +Y up is image up
    np.testing.assert_allclose(c.project([0, 0.5, 0]), [319.5, 239.5], atol=1e-9)


def test_projection_ray_round_trip():
    c = cam()
    rng = np.random.default_rng(0)
    pts = rng.uniform([-1, -0.3, -0.5], [1, 1.3, 0.5], (100, 3))
    px = c.project(pts)
    rays = c.rays(px)
    to_pts = pts - c.center
    np.testing.assert_allclose(rays, to_pts / np.linalg.norm(to_pts, axis=1, keepdims=True), atol=1e-9)
    assert np.all(c.depth(pts) > 0)


def test_decompose_recovers_krt():
    c = ap.Camera(cam().C * 0.0123, image_size=(640, 480))  # the scale of C is free
    K, R, t = c.decompose()
    assert K[2, 2] == pytest.approx(1)
    assert np.all(np.diag(K) > 0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1)
    np.testing.assert_allclose(-R.T @ t, c.center, atol=1e-9)
    again = ap.Camera.from_krt(K, R, t, image_size=c.image_size)
    assert again == c
    np.testing.assert_allclose(K, cam().decompose()[0], atol=1e-9)


def test_sign_and_scale_of_c_do_not_matter():
    c = cam()
    flipped = ap.Camera(-3.0 * c.C)
    np.testing.assert_allclose(flipped.center, c.center, atol=1e-9)
    np.testing.assert_allclose(flipped.project([0.1, 0.2, 0.3]), c.project([0.1, 0.2, 0.3]))
    assert flipped.depth([0, 0.5, 0]) > 0


def test_scaled_camera_follows_design():
    c = cam()
    s = c.scaled(0.5)
    assert s.image_size == (320, 240)
    pts = np.array([[0.2, 0.4, 0.1]])
    np.testing.assert_allclose(s.project(pts), c.project(pts) * 0.5)
    np.testing.assert_allclose(s.C, np.diag([0.5, 0.5, 1]) @ c.C)


def test_json_round_trip(tmp_path):
    c = cam()
    c.save(tmp_path / "camera.json")
    assert ap.Camera.load(tmp_path / "camera.json") == c


@pytest.mark.parametrize(
    "C, match",
    [
        (np.zeros((3, 4)), "singular"),
        (np.ones((3, 3)), r"shape \(3, 4\)"),
        (np.full((3, 4), np.nan), "NaN"),
        ("abc", "numeric array"),
    ],
)
def test_bad_matrices(C, match):
    with pytest.raises(ValueError, match=match):
        ap.Camera(C)


def test_bad_files(tmp_path):
    (tmp_path / "c.json").write_text('{"K": 1}')
    with pytest.raises(ValueError, match='"C"'):
        ap.Camera.load(tmp_path / "c.json")
    with pytest.raises(ValueError, match="calibrate"):
        ap.Camera.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="image_size"):
        ap.Camera(cam().C, image_size=(0, 480))


LENS = (-0.2, 0.05, 0.001, -0.002, 0.01)


def test_distortion_matches_opencv_and_round_trips():
    import cv2

    c = ap.Camera(cam().C, image_size=(640, 480), distortion=LENS)
    assert c.has_distortion and not cam().has_distortion
    np.testing.assert_array_equal(cam().distortion, np.zeros(5))
    K = c.decompose()[0]
    px = np.random.default_rng(0).uniform([0, 0], [640, 480], (500, 2))
    rays = np.c_[(px - K[:2, 2]) / [K[0, 0], K[1, 1]], np.ones(len(px))]
    ref = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(LENS))[0].reshape(-1, 2)
    np.testing.assert_allclose(c.distort_points(px), ref, atol=1e-9)
    np.testing.assert_allclose(c.undistort_points(c.distort_points(px)), px, atol=1e-9)
    X = np.array([[0.2, 0.4, 0.1], [-0.5, 1.0, 0.3]])
    np.testing.assert_allclose(c.project(X), cam().project(X))  # eq.(1): ideal pixels
    np.testing.assert_allclose(c.project(X, distort=True), c.distort_points(cam().project(X)))
    # the remap table is OpenCV's with newCameraMatrix = K: the ideal camera is C itself
    m1, m2 = c.undistort_maps()
    assert c.undistort_maps()[0] is m1  # made once
    mx, my = cv2.initUndistortRectifyMap(K, np.array(LENS), None, K, (640, 480), cv2.CV_32FC1)
    fx, fy = cv2.convertMaps(m1, m2, cv2.CV_32FC1)
    assert np.abs(fx - mx).max() < 0.04 and np.abs(fy - my).max() < 0.04  # 1/32 px fixed point
    u = c.undistorted()
    assert not u.has_distortion and np.array_equal(u.C, c.C) and u.image_size == c.image_size


def test_distort_and_undistort_images_invert_each_other():
    c = ap.Camera(cam().C, image_size=(640, 480), distortion=(-0.15, 0, 0, 0, 0))
    ys, xs = np.mgrid[0:560, 0:720]
    ideal = np.ascontiguousarray(
        np.stack([np.sin(xs / 9.0), np.cos(ys / 7.0), np.sin((xs + ys) / 11.0)], -1) * 100 + 128
    ).astype(np.uint8)
    frame = c.distort_image(ideal, origin=(-40, -40))
    assert frame.shape == (480, 640, 3)
    back = c.undistort_image(frame).astype(float)
    err = np.abs(back - ideal[40:520, 40:680])[20:-20, 20:-20]
    assert np.median(err) < 2.0


def test_distortion_is_kept_saved_and_compared(tmp_path):
    c = ap.Camera(cam().C, image_size=(640, 480), distortion=LENS)
    np.testing.assert_array_equal(c.scaled(0.5).distortion, LENS)
    c.save(tmp_path / "camera.json")
    again = ap.Camera.load(tmp_path / "camera.json")
    assert again == c and again != cam()
    np.testing.assert_array_equal(ap.Camera.from_dict(c.to_dict()).distortion, LENS)
    assert "distortion" not in cam().to_dict()  # a pinhole camera's file is as before
    # a file written before distortion existed
    (tmp_path / "old.json").write_text(f'{{"C": {cam().C.tolist()}, "image_size": [640, 480]}}')
    assert ap.Camera.load(tmp_path / "old.json") == cam()
    for bad in ((1, 2, 3), (0, 0, 0, 0, np.nan), "abc"):
        with pytest.raises(ValueError, match="distortion must be 5"):
            ap.Camera(cam().C, distortion=bad)


@pytest.mark.slow
def test_matcher_through_a_lens_matches_as_well_as_without(gpu, tmp_path):
    """Frames rendered through a k1 = -0.2 lens: the matcher undistorts them once and finds the arms as on the
    same frames without the lens; joints2d are pixels of the distorted frames."""
    from pathlib import Path

    from armpose_gpu.camera.camera import default_camera
    from armpose_gpu.eval.metrics import ArmErrors, arm_errors, summarise
    from armpose_gpu.eval.scene import SceneRenderer
    from armpose_gpu.poses.mocap import read_bvh, retarget

    ideal = default_camera((640, 480))
    lens = ap.Camera(ideal.C, image_size=(640, 480), distortion=(-0.2, 0, 0, 0, 0))
    m = 48  # the barrel lens sees beyond the ideal frame: render a canvas with a margin
    canvas = ap.Camera(np.array([[1, 0, m], [0, 1, m], [0, 0, 1.0]]) @ ideal.C, image_size=(640 + 2 * m, 480 + 2 * m))
    scene = SceneRenderer(canvas, ap.BodyModel(), noise_sigma=2.0, seed=21)
    truth = retarget(read_bvh(Path(ap.__file__).parent / "data" / "demo_heldout.bvh"))[:40:5]
    renders = [scene.render(p).frame for p in truth]
    crop = (slice(m, m + 480), slice(m, m + 640))
    poses = ap.PoseSet(ap.PoseSet.default().poses[::3])
    errs = {}
    for name, cam, view in (
        ("plain", ideal, lambda im: np.ascontiguousarray(im[crop])),
        ("lens", lens, lambda im: lens.distort_image(im, origin=(-m, -m))),
    ):
        matcher = ap.Matcher(cam, ap.BodyModel(), poses=poses, working_width=320, cache_dir=tmp_path, gpu=gpu)
        matcher.set_background(view(scene.background))
        e = [ArmErrors(), ArmErrors()]
        for t, im in zip(truth, renders):
            r = matcher.match_frame(view(im))
            arm_errors(e, t, r.pose_array(), matcher.body, ideal)
            if name == "lens":
                for _, arm in enumerate(r.arms):
                    if arm.found:  # reported in the distorted frame's pixels
                        est = ideal.project(arm.joints3d["wrist"])
                        np.testing.assert_allclose(arm.joints2d["wrist"], lens.distort_points(est), atol=1e-6)
        errs[name] = np.concatenate([x.wrist2d for x in e])
        assert all(summarise(x)["found_rate"] == 1.0 for x in e)
    assert len(list(tmp_path.glob("library-*.npz"))) == 1  # one library: keyed by the ideal C, not the lens
    plain, through = (float(np.median(errs[k])) for k in ("plain", "lens"))
    print(f"wrist error: {plain:.2f} px median without the lens, {through:.2f} px through it; {errs}")
    # the median: one of the 16 arm-frames flips to the other depth branch in one case or the other (17 px,
    # at a better eq.(2) score), which says nothing of the lens
    assert through <= 1.1 * plain, errs


def test_overlay_draws_the_regions_through_the_lens():
    """Regions are found in the undistorted frame; the overlay draws their outlines on the frame as given."""
    from types import SimpleNamespace

    import cv2

    from armpose_gpu.app.overlay import draw_result
    from armpose_gpu.camera.camera import default_camera

    lens = ap.Camera(default_camera((640, 480)).C, image_size=(640, 480), distortion=(-0.2, 0, 0, 0, 0))
    ideal = np.zeros((240, 320), np.uint8)  # working resolution, half the frame
    cv2.ellipse(ideal, (40, 35), (22, 12), 30, 0, 360, 255, -1)  # an arm near the corner, where the lens bends most
    ys, xs = np.nonzero(ideal)
    region = SimpleNamespace(
        mask=ideal[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1] > 0, bbox=(xs.min(), ys.min())
    )
    seg = SimpleNamespace(skin=ideal > 0, arms=[SimpleNamespace(region=region, side=0)], face=None)
    full = cv2.resize(ideal, (640, 480), interpolation=cv2.INTER_NEAREST)
    frame_mask = lens.distort_image(np.dstack([full] * 3))[..., 0] > 127  # where the frame as given shows it
    edge = cv2.morphologyEx(frame_mask.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    dist = cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 3)

    def outline_distance(camera) -> float:
        img = draw_result(np.zeros((480, 640, 3), np.uint8), SimpleNamespace(arms=[]), segmentation=seg, camera=camera)
        drawn = img.max(axis=2) > 40
        assert drawn.sum() > 50
        return float(np.percentile(dist[drawn], 90))

    through, naive = outline_distance(lens), outline_distance(None)
    assert through <= 1.5 and naive > 5.0, (through, naive)
