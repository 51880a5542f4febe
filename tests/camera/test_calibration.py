"""Calibration from rendered images of the box, with known cameras none of the tests chose C for."""

import json
from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.camera.calibration import (
    CalibrationBox,
    CalibrationError,
    calibrate,
    calibrate_images,
    detect_box,
    read_correspondences,
    render_box_image,
    solve_dlt,
    working_volume_points,
)
from armpose_gpu.camera.fit import in_view

# four placements spread over the arms' working volume, one photo each
PLACEMENTS = [
    {"centre": [0, 0.25, 0], "yaw_deg": 40},
    {"centre": [-0.6, 0.25, 0.1], "yaw_deg": 20},
    {"centre": [0.6, 0.25, 0.1], "yaw_deg": 60},
    {"centre": [0, 0.95, 0], "yaw_deg": 40},
]
EYES = [(0.0, 1.2, 2.5), (0.8, 1.0, 2.3), (-0.6, 1.5, 2.4)]


def working_volume(n=2000):
    return np.random.default_rng(0).uniform([-0.9, -0.3, -0.5], [0.9, 1.4, 0.6], (n, 3))


def volume_errors(fit, truth):
    """Frame-pixel errors over the working volume's grid (the points the true camera sees in its frame)."""
    W = working_volume_points(9)
    W = W[in_view(truth, W)]
    return np.linalg.norm(fit.project(W, distort=True) - truth.project(W, distort=True), axis=1)


@pytest.mark.slow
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
    err = volume_errors(r.camera, truth)
    print(f"working volume with the lens model: RMS {np.sqrt(np.mean(err**2)):.3f} max {err.max():.3f} px")
    assert err.max() < 0.6 and np.sqrt(np.mean(err**2)) < 0.15  # every point of the arms' reach in the frame
    assert r.camera.image_size == size
    assert np.abs(r.camera.distortion).max() < 0.01  # a pinhole camera's lens is found (nearly) empty
    # the paper's 3x4 model on a camera without distortion, as before
    r0 = calibrate_images(images, box, distortion=False)
    e0 = volume_errors(r0.camera, truth)
    print(f"working volume with the 3x4 model: RMS {np.sqrt(np.mean(e0**2)):.3f} max {e0.max():.3f} px")
    assert not r0.camera.has_distortion and np.sqrt(np.mean(e0**2)) < 0.12 and e0.max() < 0.5


@pytest.mark.slow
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
    full = CalibrationBox().to_dict()
    (tmp_path / "box.json").write_text(json.dumps({**full, "size": [0.5, -1, 0.5]}))
    with pytest.raises(CalibrationError, match=r"size must lie in \[0.05, 5\] metres"):
        CalibrationBox.load(tmp_path / "box.json")
    (tmp_path / "box.json").write_text(json.dumps({**full, "grid": [3, 0], "dictionary": "DICT_NOPE", "yaw_deg": "40"}))
    with pytest.raises(CalibrationError, match="yaw_deg must be.*grid must be.*dictionary must name"):
        CalibrationBox.load(tmp_path / "box.json")
    (tmp_path / "box.json").write_text(json.dumps({**full, "placements": [{"centre": [0, 0.25, 0]}]}))
    with pytest.raises(CalibrationError, match=r"placement 0 lacks \['yaw_deg'\]"):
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


@pytest.mark.slow
def test_cli_target_and_calibrate(tmp_path, capsys):
    import cv2

    assert main(["calibration-target", "-o", str(tmp_path / "box"), "--dpi", "50"]) == 0
    out = capsys.readouterr().out
    assert "500 x 500 mm" in out
    box = CalibrationBox.load(tmp_path / "box" / "box.json")
    assert (tmp_path / "box" / "face_front.png").exists()
    truth = ap.Camera.look_at(eye=(-0.6, 1.5, 2.4), target=(0, 0.4, 0), image_size=(1280, 720))
    cv2.imwrite(str(tmp_path / "photo.png"), render_box_image(box, truth, seed=5))
    args = [
        "calibrate",
        str(tmp_path / "photo.png"),
        "--box",
        str(tmp_path / "box" / "box.json"),
        "-o",
        str(tmp_path / "camera.json"),
        "--show",
        str(tmp_path / "check.png"),
    ]
    assert main(args) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    cam = ap.Camera.load(tmp_path / "camera.json")
    assert np.linalg.norm(cam.center - truth.center) < 0.03
    assert (tmp_path / "check.png").exists()
    assert main(args) == 2  # no overwrite
    (tmp_path / "broken.png").write_bytes(b"nope")
    assert (
        main(
            [
                "calibrate",
                str(tmp_path / "broken.png"),
                "--box",
                str(tmp_path / "box" / "box.json"),
                "-o",
                str(tmp_path / "c2.json"),
            ]
        )
        == 2
    )
    assert "not an image" in capsys.readouterr().err


# -- a lens: the distortion model, its check images, and what is refused ---------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("k1, eye", [(-0.05, EYES[0]), (-0.1, EYES[1]), (-0.2, EYES[2])])
def test_lens_distortion_is_recovered(k1, eye):
    truth = ap.Camera(
        ap.Camera.look_at(eye=eye, target=(0, 0.4, 0), image_size=(640, 480)).C,
        image_size=(640, 480),
        distortion=(k1, 0, 0, 0, 0),
    )
    box = CalibrationBox(placements=PLACEMENTS)
    images = [render_box_image(b, truth, seed=i) for i, b in enumerate(box.placed())]
    r = calibrate_images(images, box)
    e = volume_errors(r.camera, truth)
    assert np.sqrt(np.mean(e**2)) < 0.3 and e.max() < 0.6, (np.sqrt(np.mean(e**2)), e.max())
    assert r.camera.distortion[0] == pytest.approx(k1, abs=0.01)
    assert r.rms < 0.3 and r.volume_error_max < 0.6 and len(r.holdout_rms) == 4 and not r.problems(box.placed())
    # the paper's 3x4 C fits these photos with a good-looking RMS but misses the working volume by pixels,
    # and leaving a placement out shows it
    r0 = calibrate_images(images, box, distortion=False)
    assert volume_errors(r0.camera, truth).max() > 3.0
    assert max(r0.holdout_rms) > 2 * r0.rms


@pytest.mark.slow
def test_one_placement_warns_that_c_is_under_determined():
    truth = ap.Camera.look_at(eye=(-0.6, 1.5, 2.4), target=(0, 0.4, 0), image_size=(1280, 720))
    box = CalibrationBox()
    r = calibrate_images([render_box_image(box, truth, seed=3)], box)
    assert r.rms < 0.5 and not r.problems(box.placed())
    assert any("one placement" in w for w in r.warnings)
    assert r.volume_error_max > 1.0  # the covariance sees the extrapolation (the truth: 3.4 px off)


LENS = (-0.1, 0, 0, 0, 0)


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """Four photos of the box at PLACEMENTS through a lens, box.json beside them."""
    import cv2

    d = tmp_path_factory.mktemp("photos")
    truth = ap.Camera(
        ap.Camera.look_at(eye=EYES[0], target=(0, 0.4, 0), image_size=(640, 480)).C,
        image_size=(640, 480),
        distortion=LENS,
    )
    box = CalibrationBox(placements=PLACEMENTS)
    box.save(d / "box.json")
    paths = []
    for i, b in enumerate(box.placed()):
        paths.append(d / f"p{i}.png")
        cv2.imwrite(str(paths[-1]), render_box_image(b, truth, seed=i))
    return d, [str(p) for p in paths], truth


def refused(capsys, args, match, written):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert match in err, err
    assert not any(p.exists() for p in written)
    return err


@pytest.mark.slow
def test_cli_calibrates_through_a_lens_with_one_check_image_per_photo(photos, tmp_path, capsys):
    d, paths, truth = photos
    out = tmp_path / "camera.json"
    assert (
        main(["calibrate", *paths, "--box", str(d / "box.json"), "-o", str(out), "--show", str(tmp_path / "check.png")])
        == 0
    )
    text = capsys.readouterr().out
    assert "expected error in the working volume" in text and "leave-one-placement-out" in text
    cam = ap.Camera.load(out)
    assert cam.distortion[0] == pytest.approx(LENS[0], abs=0.01)
    assert volume_errors(cam, truth).max() < 0.6
    assert [p.name for p in sorted(tmp_path.glob("check_*.png"))] == [f"check_{k}.png" for k in range(4)]
    assert not (tmp_path / "check.png").exists()
    # --no-distortion keeps the paper's 3x4 C
    assert (
        main(["calibrate", *paths, "--box", str(d / "box.json"), "-o", str(tmp_path / "c34.json"), "--no-distortion"])
        == 0
    )
    assert "distortion" not in json.loads((tmp_path / "c34.json").read_text())


@pytest.mark.slow
def test_cli_refuses_bad_input(photos, tmp_path, capsys):
    d, paths, _ = photos
    out = tmp_path / "camera.json"
    box = str(d / "box.json")
    # a truncated JPEG (OpenCV would decode its first half and print only "Premature end of JPEG file")
    import cv2

    jpg = cv2.imencode(".jpg", cv2.imread(paths[0]))[1].tobytes()
    (tmp_path / "cut.jpg").write_bytes(jpg[: len(jpg) // 2])
    refused(
        capsys,
        ["calibrate", str(tmp_path / "cut.jpg"), *paths[1:], "--box", box, "-o", str(out)],
        "cut.jpg is truncated or damaged (the JPEG has no end-of-image marker FFD9",
        [out],
    )
    png = Path(paths[0]).read_bytes()
    (tmp_path / "cut.png").write_bytes(png[: len(png) - 100])
    refused(
        capsys,
        ["calibrate", str(tmp_path / "cut.png"), *paths[1:], "--box", box, "-o", str(out)],
        "cut.png is truncated or damaged (the PNG ends",
        [out],
    )
    # a box.json without its size
    data = json.loads((d / "box.json").read_text())
    del data["size"]
    (tmp_path / "nosize.json").write_text(json.dumps(data))
    refused(
        capsys,
        ["calibrate", *paths, "--box", str(tmp_path / "nosize.json"), "-o", str(out)],
        "missing required field(s) ['size']",
        [out],
    )
    # photos in the wrong order for their placements, and placements left out
    err = refused(
        capsys,
        ["calibrate", *paths[::-1], "--box", box, "-o", str(out), "--show", str(tmp_path / "c.png")],
        "the fit is implausible",
        [out, tmp_path / "c_0.png"],
    )
    assert "reprojection RMS" in err and "nothing was written (--accept-implausible writes it anyway)" in err
    del data["placements"]
    data["size"] = [0.5, 0.5, 0.5]
    (tmp_path / "noplace.json").write_text(json.dumps(data))
    refused(
        capsys,
        ["calibrate", *paths, "--box", str(tmp_path / "noplace.json"), "-o", str(out)],
        "the fit is implausible",
        [out],
    )
    # --force only replaces files; --accept-implausible writes it anyway, with the warning
    assert main(["calibrate", *paths[::-1], "--box", box, "-o", str(out), "--force"]) == 2
    assert not out.exists()
    capsys.readouterr()
    assert main(["calibrate", *paths[::-1], "--box", box, "-o", str(out), "--accept-implausible"]) == 0
    assert "written anyway (--accept-implausible)" in capsys.readouterr().out and out.exists()


@pytest.mark.parametrize(
    "option", [["--dpi", "0"], ["--dpi", "-3"], ["--size", "0.5", "nan", "0.5"], ["--grid", "0", "3"], ["--dpi", "5"]]
)
def test_cli_target_refuses_bad_options_before_writing(option, tmp_path, capsys):
    out = tmp_path / "box"
    try:
        status = main(["calibration-target", "-o", str(out), *option])
    except SystemExit as exc:  # argparse's own refusal of a value out of range
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.slow
def test_a_photo_without_markers_is_refused_by_name_and_csv_needs_the_frame_size(photos, tmp_path, capsys):
    import cv2

    d, paths, _ = photos
    box = str(d / "box.json")
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    out = tmp_path / "camera.json"
    assert main(["calibrate", paths[0], str(blank), *paths[2:], "--box", box, "-o", str(out)]) == 2
    err = capsys.readouterr()
    assert "blank.png" in err.err and "no marker" in err.err and err.out == "" and not out.exists()
    (tmp_path / "pts.csv").write_text("0,0,0,1,1\n")
    assert main(["calibrate", "--csv", str(tmp_path / "pts.csv"), "-o", str(out)]) == 2
    assert "--image-size" in capsys.readouterr().err and not out.exists()
