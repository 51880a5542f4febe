import json

import pytest

from armpose_gpu.app.cli import main


@pytest.mark.slow
def test_demo_runs_the_main_job_on_held_out_motion(tmp_path, gpu, capsys):
    out = tmp_path / "demo"
    args = [
        "demo",
        "-o",
        str(out),
        "--frames",
        "3",
        "--size",
        "320x240",
        "--width",
        "320",
        "--cache-dir",
        str(tmp_path / "cache"),
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "accuracy on 3 frames" in text and "frames/s" in text and "wrote:" in text
    for name in ("demo.mkv", "overlay.mp4", "background.png", "camera.json", "body.json", "body.glb"):
        assert (out / name).stat().st_size > 0
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    poses = [json.loads(line) for line in (out / "poses.jsonl").read_text().splitlines()]
    assert len(truth) == len(poses) == 3
    assert set(poses[0]) >= {"frame", "time", "left", "right", "timings"}

    # the same video through `armpose-gpu run`
    run = [
        "run",
        str(out / "demo.mkv"),
        "--camera",
        str(out / "camera.json"),
        "--body",
        str(out / "body.json"),
        "--background",
        str(out / "background.png"),
        "-o",
        str(tmp_path / "p.jsonl"),
        "--width",
        "320",
        "--cache-dir",
        str(tmp_path / "cache"),
        "--no-refine",
        "--csv",
        str(tmp_path / "p.csv"),
        "--bvh",
        str(tmp_path / "p.bvh"),
        "--smooth",
    ]
    assert main(run) == 0
    assert "3 frames" in capsys.readouterr().out
    assert len((tmp_path / "p.jsonl").read_text().splitlines()) == 3
    assert len((tmp_path / "p.csv").read_text().splitlines()) == 4  # header + 3 frames
    assert "Frames: 3" in (tmp_path / "p.bvh").read_text()
    assert main(run) == 2  # refuses to overwrite its output
    assert "exists" in capsys.readouterr().err


def test_run_bad_inputs(tmp_path, capsys):
    from armpose_gpu.camera.camera import default_camera

    default_camera((320, 240)).save(tmp_path / "camera.json")
    (tmp_path / "bg.png").write_bytes(b"not a png")
    base = [
        "run",
        str(tmp_path / "none.mp4"),
        "--camera",
        str(tmp_path / "camera.json"),
        "-o",
        str(tmp_path / "o.jsonl"),
    ]
    assert main(base + ["--background", str(tmp_path / "bg.png")]) == 2
    assert "not an image" in capsys.readouterr().err
    assert main(base + ["--background", str(tmp_path / "missing.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_demo_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    (out / "mine.txt").write_text("precious")
    assert main(["demo", "-o", str(out), "--frames", "2"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "mine.txt").read_text() == "precious"


def test_bad_arguments(capsys):
    assert main(["demo", "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err


def test_poses_command_builds_a_pose_set(tmp_path, capsys):
    from pathlib import Path

    from armpose_gpu.poses.poseset import PoseSet

    data = Path(__file__).parents[1] / "data"
    out = tmp_path / "p.npz"
    assert main(["poses", str(data / "daz_cmu94_04_first30.bvh"), "-o", str(out), "--n", "25"]) == 0
    assert "25 poses" in capsys.readouterr().out
    assert len(PoseSet.load(out)) == 25
    assert main(["poses", str(data / "daz_cmu94_04_first30.bvh"), "-o", str(out)]) == 2  # no overwrite
    assert "exists" in capsys.readouterr().err
    assert main(["poses", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "q.npz")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_skin_model_option_chooses_the_segmentation():
    import argparse

    from armpose_gpu.app.commands.common import matcher_options, matching_options
    from armpose_gpu.segmentation import SegmentationConfig

    p = argparse.ArgumentParser()
    matching_options(p)
    assert matcher_options(p.parse_args([]))["segmentation"] == SegmentationConfig()
    assert matcher_options(p.parse_args(["--skin-model", "brightness"]))["segmentation"] == SegmentationConfig.paper()
    with pytest.raises(SystemExit):
        p.parse_args(["--skin-model", "hue"])
