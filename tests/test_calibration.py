"""Calibration from rendered images of the box, with known cameras none of the tests chose C for."""

import json

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.calibration import (CalibrationBox, CalibrationError, calibrate, calibrate_images, detect_box,
                                     read_correspondences, render_box_image, solve_dlt)
from armpose_gpu.cli import main

# four placements spread over the arms' working volume, one photo each
PLACEMENTS = [{"centre": [0, 0.25, 0], "yaw_deg": 40}, {"centre": [-0.6, 0.25, 0.1], "yaw_deg": 20},
              {"centre": [0.6, 0.25, 0.1], "yaw_deg": 60}, {"centre": [0, 0.95, 0], "yaw_deg": 40}]
EYES = [(0.0, 1.2, 2.5), (0.8, 1.0, 2.3), (-0.6, 1.5, 2.4)]


def working_volume(n=2000):
    return np.random.default_rng(0).uniform([-0.9, -0.3, -0.5], [0.9, 1.4, 0.6], (n, 3))


@pytest.mark.parametrize("size", [(640, 480), (1280, 720)])
@pytest.mark.parametrize("eye", EYES)
def test_recovers_the_camera_from_rendered_box_images(size, eye):
    truth = ap.Camera.look_at(eye=eye, target=(0, 0.4, 0), image_size=size, fov_y_deg=45)
    box = CalibrationBox(placements=PLACEMENTS)
    images = [render_box_image(b, truth, noise_sigma=2.0, blur_sigma=0.6, seed=i) for i, b in enumerate(box.placed())]
    r = calibrate_images(images, box)
    assert r.n_points >= 150
    assert r.rms < 0.3
    assert np.linalg.norm(r.camera.center - truth.center) < 0.01  # at 2.5 m
    err = np.linalg.norm(r.camera.project(working_volume()) - truth.project(working_volume()), axis=1)
    assert err.max() < 0.5  # every point of the arms' reach
    assert r.camera.image_size == size


def test_one_image_of_one_placement_works_too():
    truth = ap.Camera.look_at(eye=(-0.6, 1.5, 2.4), target=(0, 0.4, 0), image_size=(1280, 720))
    box = CalibrationBox()
    r = calibrate_images([render_box_image(box, truth, seed=3)], box)
    assert r.rms < 0.5 and np.linalg.norm(r.camera.center - truth.center) < 0.03


def test_exact_correspondences_give_the_exact_camera(tmp_path):
    truth = ap.Camera.look_at(eye=(0.3, 1.1, 2.6), target=(0, 0.4, 0), image_size=(640, 480))
    X = working_volume(30)
    x = truth.project(X)
    r = calibrate(X, x, image_size=(640, 480))
    assert r.rms < 1e-6 and r.camera == truth
    # the same through a CSV with a header
    lines = ["X,Y,Z,x,y"] + [",".join(f"{v:.10f}" for v in (*a, *b)) for a, b in zip(X, x)]
    (tmp_path / "pts.csv").write_text("\n".join(lines) + "\n")
    X2, x2 = read_correspondences(tmp_path / "pts.csv")
    np.testing.assert_allclose(X2, X, atol=1e-9)


def test_outliers_are_flagged_and_left_out():
    truth = ap.Camera.look_at(eye=(0.3, 1.1, 2.6), target=(0, 0.4, 0), image_size=(640, 480))
    X = working_volume(60)
    x = truth.project(X) + np.random.default_rng(1).normal(0, 0.2, (60, 2))
    x[[3, 17]] += 25.0
    r = calibrate(X, x)
    assert r.outliers[[3, 17]].all() and r.n_outliers == 2
    assert r.rms < 0.4


def test_degenerate_and_bad_input():
    X = working_volume(20)
    x = X[:, :2] * 100
    with pytest.raises(CalibrationError, match="too few"):
        solve_dlt(X[:5], x[:5])
    flat = X.copy()
    flat[:, 2] = 0.0
    with pytest.raises(CalibrationError, match="one plane"):
        solve_dlt(flat, x)
    with pytest.raises(CalibrationError, match="NaN"):
        calibrate(np.full((8, 3), np.nan), np.zeros((8, 2)))
    blank = np.full((480, 640, 3), 128, np.uint8)
    with pytest.raises(CalibrationError, match="no marker"):
        calibrate_images([blank], CalibrationBox())
    # a box seen only from the front: its markers are coplanar
    truth = ap.Camera.look_at(eye=(0, 0.25, 2.5), target=(0, 0.25, 0), image_size=(640, 480))
    front = CalibrationBox(yaw_deg=0, faces=("front",))
    with pytest.raises(CalibrationError, match="one plane"):
        calibrate_images([render_box_image(front, truth)], front)
    with pytest.raises(CalibrationError, match="placements"):
        calibrate_images([blank], CalibrationBox(placements=PLACEMENTS))
    with pytest.raises(CalibrationError):
        detect_box(np.zeros((0, 0), np.uint8), CalibrationBox())


def test_bad_files(tmp_path):
    (tmp_path / "box.json").write_text('{"size": [0.5, -1, 0.5]}')
    with pytest.raises(CalibrationError, match="positive"):
        CalibrationBox.load(tmp_path / "box.json")
    (tmp_path / "box.json").write_text('{"colour": "red"}')
    with pytest.raises(CalibrationError, match="unknown field"):
        CalibrationBox.load(tmp_path / "box.json")
    (tmp_path / "box.json").write_text("{oops")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        CalibrationBox.load(tmp_path / "box.json")
    (tmp_path / "pts.csv").write_text("1,2,3,4\n")
    with pytest.raises(CalibrationError, match="5 numbers"):
        read_correspondences(tmp_path / "pts.csv")
    (tmp_path / "pts.csv").write_text("X,Y,Z,x,y\n1,2,three,4,5\n")
    with pytest.raises(CalibrationError, match="line 2"):
        read_correspondences(tmp_path / "pts.csv")


def test_box_description_round_trip(tmp_path):
    box = CalibrationBox(size=(0.4, 0.3, 0.3), grid=(2, 2), placements=PLACEMENTS[:2])
    box.save(tmp_path / "box.json")
    again = CalibrationBox.load(tmp_path / "box.json")
    assert again == box
    assert "waist" in json.loads((tmp_path / "box.json").read_text())["_comment"]
    ids = box.markers()
    assert len(ids) == 4 * 4 and all(c.shape == (4, 3) for _, c in ids.values())


def test_cli_target_and_calibrate(tmp_path, capsys):
    import cv2

    assert main(["calibration-target", "-o", str(tmp_path / "box"), "--dpi", "50"]) == 0
    out = capsys.readouterr().out
    assert "500 x 500 mm" in out
    box = CalibrationBox.load(tmp_path / "box" / "box.json")
    assert (tmp_path / "box" / "face_front.png").exists()
    truth = ap.Camera.look_at(eye=(-0.6, 1.5, 2.4), target=(0, 0.4, 0), image_size=(1280, 720))
    cv2.imwrite(str(tmp_path / "photo.png"), render_box_image(box, truth, seed=5))
    args = ["calibrate", str(tmp_path / "photo.png"), "--box", str(tmp_path / "box" / "box.json"),
            "-o", str(tmp_path / "camera.json"), "--show", str(tmp_path / "check.png")]
    assert main(args) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    cam = ap.Camera.load(tmp_path / "camera.json")
    assert np.linalg.norm(cam.center - truth.center) < 0.03
    assert (tmp_path / "check.png").exists()
    assert main(args) == 2  # no overwrite
    (tmp_path / "broken.png").write_bytes(b"nope")
    assert main(["calibrate", str(tmp_path / "broken.png"), "--box", str(tmp_path / "box" / "box.json"), "-o", str(tmp_path / "c2.json")]) == 2
    assert "not an image" in capsys.readouterr().err
