"""`armpose-gpu fit-body`: a video of the guided sequence in, body.json and a report out; a still video refused."""

import dataclasses
import json

import cv2
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.bodyfit import guided_sequence
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer

from conftest import write_video


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A video of a subject (not the model's body) moving through the guided sequence at 15 frames/s,
    its camera and its background."""
    d = tmp_path_factory.mktemp("fitbody")
    body = dataclasses.replace(ap.BodyModel(), upper_arm_length=0.31, shoulder_width=0.40, name="subject")
    camera = default_camera((640, 480))
    scene = SceneRenderer(camera, body, seed=9)
    write_video(d / "moves.mkv", [scene.render(p).frame for p in guided_sequence()[::2]])
    write_video(d / "still.mkv", [scene.render(ap.Pose.rest().to_array()).frame] * 30)
    cv2.imwrite(str(d / "bg.png"), scene.background)
    camera.save(d / "camera.json")
    return d, body


def _args(d, video, out, *extra):
    return [
        "fit-body",
        str(d / video),
        "--camera",
        str(d / "camera.json"),
        "--background",
        str(d / "bg.png"),
        "-o",
        str(out),
        "--width",
        "320",
        *map(str, extra),
    ]


@pytest.mark.slow
def test_fit_body_writes_the_body_and_the_report(recorded, gpu, capsys, tmp_path):
    d, body = recorded
    out = tmp_path / "body.json"
    # few frames: the command's work, not the fit's accuracy (tests/bodyfit has that)
    assert main(_args(d, "moves.mkv", out, "--frames", "4", "--report", tmp_path / "fit.json")) == 0
    text = capsys.readouterr().out
    assert "upper_arm_length" in text and "frames used" in text and "body:" in text
    fitted = ap.BodyModel.load(out)
    assert abs(fitted.shoulder_width - body.shoulder_width) < 0.02
    report = json.loads((tmp_path / "fit.json").read_text())
    assert report["body"] == fitted.to_dict() and len(report["frames_used"]) == 4
    assert {p["name"] for p in report["parameters"]} >= {"shoulder_width", "forearm_length", "forearm_radius"}
    # nothing the user has is overwritten without --force
    before = out.read_text()
    assert main(_args(d, "moves.mkv", out)) == 2
    assert "--force" in capsys.readouterr().err and out.read_text() == before


def test_fit_body_refuses_a_still_video_and_writes_nothing(recorded, gpu, capsys, tmp_path):
    d, _ = recorded
    out = tmp_path / "body.json"
    assert main(_args(d, "still.mkv", out)) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # after the progress bar: one line
    assert last.startswith("armpose-gpu: error: not enough motion to fit the body") and "T-pose" in last
    assert not out.exists()


def test_fit_body_checks_its_arguments(recorded, capsys, tmp_path):
    d, _ = recorded
    assert main(_args(d, "moves.mkv", tmp_path / "body.txt")) == 2
    assert "written as JSON" in capsys.readouterr().err
    args = _args(d, "moves.mkv", tmp_path / "b.json") + ["--camera", str(d / "camera.json")]
    assert main(args) == 2
    assert "pair up in order" in capsys.readouterr().err
