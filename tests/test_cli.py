import json

from armpose_gpu.cli import main


def test_demo_writes_video_frames_and_truth(tmp_path, gpu, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--frames", "3", "--size", "160x120"]) == 0
    text = capsys.readouterr().out
    assert "wrote:" in text and "IoU" in text
    assert (out / "demo.mp4").stat().st_size > 0
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["00000.png", "00001.png", "00002.png"]
    rows = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    assert len(rows) == 3 and set(rows[0]["joints3d"]) == {"left", "right"}
    assert (out / "body.glb").stat().st_size > 0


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

    from armpose_gpu.poseset import PoseSet

    data = Path(__file__).parent / "data"
    out = tmp_path / "p.npz"
    assert main(["poses", str(data / "daz_cmu94_04_first30.bvh"), "-o", str(out), "--n", "25"]) == 0
    assert "25 poses" in capsys.readouterr().out
    assert len(PoseSet.load(out)) == 25
    assert main(["poses", str(data / "daz_cmu94_04_first30.bvh"), "-o", str(out)]) == 2  # no overwrite
    assert "exists" in capsys.readouterr().err
    assert main(["poses", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "q.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
