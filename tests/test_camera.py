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
