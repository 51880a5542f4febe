"""`armpose-gpu cameras`: several camera files reported in one world frame, the check of their views of the box,
and the arguments it refuses (one line, exit status 2)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.camera.calibration import CalibrationBox, render_box_image

S45 = np.sin(np.radians(45))
EYES = [(0.0, 1.2, 2.5), (2.5 * S45, 1.6, 2.5 * S45)]
CHECK = CalibrationBox(centre=(0.1, 0.6, 0.15), yaw_deg=30)


def call(args) -> int:
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture
def rig(tmp_path, monkeypatch):
    """front.json and side.json (a frontal camera and one 45 degrees to the side, higher), box.json of one
    placement, and a photo of it by a 320x240 camera."""
    monkeypatch.chdir(tmp_path)
    for name, eye in zip(("front", "side"), EYES):
        ap.Camera.look_at(eye=eye, image_size=(640, 480), fov_y_deg=50).save(f"{name}.json")
    ap.Camera.look_at(eye=EYES[0], image_size=(320, 240)).save("small.json")
    CHECK.save("box.json")
    CalibrationBox(placements=[{"centre": [0, 0.25, 0], "yaw_deg": 40}, {"centre": [0, 0.9, 0], "yaw_deg": 40}]).save(
        "two.json"
    )
    cv2.imwrite("small.png", np.full((240, 320, 3), 128, np.uint8))
    return tmp_path


def test_reports_each_camera_and_its_pose_relative_to_the_first(rig, capsys):
    assert call(["cameras", "front.json", "side.json"]) == 0
    out = capsys.readouterr().out
    assert "camera 0 front.json: centre [0.000, 1.200, 2.500] m" in out
    assert "azimuth 45.0 deg" in out and "ap.Matcher([camera_a, camera_b" in out
    assert "camera 1 side.json: baseline 1.955 m" in out and "optical axes 42.4 deg apart" in out
    assert "% seen by two or more cameras" in out and "warning" not in out


BAD = [
    (["cameras"], "two or more camera files"),
    (["cameras", "front.json"], "two or more camera files"),
    (["cameras", "front.json", "missing.json"], "missing.json does not exist"),
    (["cameras", "front.json", "box.json"], "camera file box.json"),
    (["cameras", "front.json", "./front.json"], "given twice"),
    (["cameras", "front.json", "side.json", "--box", "box.json", "--image", "small.png"], "1 --image photo(s) for 2"),
    (["cameras", "front.json", "side.json", "--image", "small.png", "--image", "small.png"], "--image needs --box"),
    (["cameras", "front.json", "side.json", "--box", "box.json"], "--box needs the photos"),
    (
        ["cameras", "front.json", "side.json", "--box", "two.json", "--placement", "2", "--image", "a", "--image", "b"],
        "lists 2 placement(s)",
    ),
    (
        ["cameras", "front.json", "side.json", "--box", "box.json", "--image", "nope.png", "--image", "small.png"],
        "nope.png does not exist",
    ),
    (
        ["cameras", "front.json", "small.json", "--box", "box.json", "--image", "small.png", "--image", "small.png"],
        "given twice",
    ),
    (
        ["cameras", "small.json", "front.json", "--box", "box.json", "--image", "small.png", "--image", "box.json"],
        "box.json",
    ),
    (["cameras", "front.json", "side.json", "--placement", "-1"], "--placement"),
]


@pytest.mark.parametrize("args, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_arguments_give_one_line_and_exit_2(rig, capsys, args, words):
    assert call(args) == 2
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert lines[0].startswith("armpose-gpu") and words in lines[0], lines[0]
    assert captured.out == ""  # nothing reported before the arguments are checked


def test_a_photo_of_another_frame_size_or_without_the_box_is_refused_before_any_report(rig, capsys):
    cv2.imwrite("blank.png", np.full((480, 640, 3), 128, np.uint8))
    assert (
        call(
            [
                "cameras",
                "front.json",
                "small.json",
                "--box",
                "box.json",
                "--image",
                "blank.png",
                "--image",
                "small.png",
            ]
        )
        == 2
    )
    captured = capsys.readouterr()
    assert "no marker of the box was found in blank.png" in captured.err and captured.out == ""
    assert (
        call(
            ["cameras", "small.json", "front.json", "--box", "box.json", "--image", "blank.png", "--image", "small.png"]
        )
        == 2
    )
    assert "blank.png is 640x480 but its camera was calibrated at 320x240" in capsys.readouterr().err


def test_views_of_the_box_agree_or_are_reported_as_not_one_world_frame(rig, capsys):
    cams = [ap.Camera.load(f"{n}.json") for n in ("front", "side")]
    for k, (name, cam) in enumerate(zip(("front", "side"), cams)):
        cv2.imwrite(f"{name}_check.png", render_box_image(CHECK, cam, seed=k, supersample=2))
    args = ["cameras", "front.json", "side.json", "--box", "box.json", "--image", "front_check.png", "--image"]
    assert call([*args, "side_check.png"]) == 0
    out = capsys.readouterr().out
    assert "triangulated corners from their known positions: median" in out
    assert "the views agree: one world frame" in out and "warning" not in out
    # the side camera's photo of a box moved 3 cm toward the subject's left
    moved = CalibrationBox(centre=(0.13, 0.6, 0.15), yaw_deg=30)
    cv2.imwrite("side_moved.png", render_box_image(moved, cams[1], seed=5, supersample=2))
    assert call([*args, "side_moved.png"]) == 0
    out = capsys.readouterr().out
    warning = [ln for ln in out.splitlines() if ln.startswith("warning:")]
    assert len(warning) == 1 and "do not share one world frame" in warning[0], out
    assert "camera 1 (side.json)" in warning[0] and "without moving it" in warning[0]
