"""`armpose-gpu run` and `demo` with several cameras (issue 15): videos paired by frame index, the multi-view
outputs, and the arguments that do not pair up."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.app.exports import Recorder
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import rig

from conftest import write_video

SIZE = (320, 240)


def call(args) -> int:
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)


def one_error(capsys, *words) -> str:
    err = capsys.readouterr().err
    lines = [line.split("\r")[-1] for line in err.splitlines() if line.split("\r")[-1].strip()]
    lines = [line for line in lines if not line.startswith(("matching [", "building templates ["))]
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("armpose-gpu") and "error: " in lines[0], err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def checksums(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.rglob("*") if p.is_file()
    }


@pytest.fixture(scope="module")
def rig_clip(tmp_path_factory, gpu):
    """Four poses of a reduced pose set rendered by the frontal+45-degree rig at 320x240: view 0's video has the
    four frames, view 1's one more at its start (so --frame-offset 1 synchronises them); their cameras,
    backgrounds, the pose set, and a cache that holds both views' libraries."""
    root = tmp_path_factory.mktemp("views")
    poses = ap.PoseSet(ap.PoseSet.default().poses[::40])
    poses.save(root / "poses.npz")
    cameras = rig("front+45", SIZE).cameras
    scene = MultiViewScene.capsules(cameras, ap.BodyModel(), noise_sigma=2.0, seed=0)
    truth = poses.poses[[3, 17, 42, 77]]
    shown = [scene.render(p) for p in np.concatenate([poses.poses[[5]], truth])]
    for v, cam in enumerate(cameras):
        cam.save(root / f"camera_{v}.json")
        cv2.imwrite(str(root / f"bg_{v}.png"), scene.backgrounds[v])
    write_video(root / "A.mkv", [mv.frames[0] for mv in shown[1:]])
    write_video(root / "B.mkv", [mv.frames[1] for mv in shown])
    return root, shown[1:]


def run_args(root: Path, *extra, videos=("A.mkv", "B.mkv"), cameras=(0, 1), backgrounds=(0, 1)):
    return [
        "run",
        *(root / v for v in videos),
        *[a for v in cameras for a in ("--camera", root / f"camera_{v}.json")],
        *[a for v in backgrounds for a in ("--background", root / f"bg_{v}.png")],
        "--poses",
        root / "poses.npz",
        "--width",
        "320",
        "--cache-dir",
        root / "cache",
        *extra,
    ]


def test_two_videos_are_matched_together_with_every_output(rig_clip, tmp_path, capsys):
    root, truth = rig_clip
    outs = {"-o": "p.jsonl", "--csv": "p.csv", "--bvh": "p.bvh", "--overlay": "o.mp4"}
    args = run_args(root, "--frame-offset", "1", *[a for k, v in outs.items() for a in (k, tmp_path / v)])
    assert call(args) == 0
    out = capsys.readouterr().out
    assert "4 frames of 2 views" in out and "view 1 (" in out
    lines = [json.loads(line) for line in (tmp_path / "p.jsonl").read_text().splitlines()]
    assert len(lines) == 4
    for d, mv in zip(lines, truth):
        for s, side in enumerate(("left", "right")):
            a = d[side]
            assert a["found"]
            assert len(a["joints2d_views"]) == len(a["view_scores"]) == 2
            assert a["joints2d_views"][0] == a["joints2d"]
            for v in range(2):  # the pose is in the pose set: each view's wrist lies on its truth
                err = np.linalg.norm(np.array(a["joints2d_views"][v]["wrist"]) - mv.joints2d[v][s, 2])
                assert err < 8.0, (d["frame"], side, v, err)
    header = (tmp_path / "p.csv").read_text().splitlines()[0].split(",")
    assert header == Recorder.CSV_FIELDS  # the CSV holds no 2D joints: the same columns as one camera's
    assert len((tmp_path / "p.csv").read_text().splitlines()) == 5
    assert "Frames: 4" in (tmp_path / "p.bvh").read_text()
    cap = cv2.VideoCapture(str(tmp_path / "o.mp4"))
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    assert (w, h, n) == (2 * SIZE[0], SIZE[1], 4)  # the views side by side


def test_without_the_offset_the_run_stops_at_the_shortest_video_and_says_so(rig_clip, tmp_path, capsys):
    root, _ = rig_clip
    assert call(run_args(root, "-o", tmp_path / "p.jsonl", "--smooth")) == 0
    err = capsys.readouterr().err
    assert "A.mkv ends first: 4 frames pair" in err and "has 5" in err, err
    assert len((tmp_path / "p.jsonl").read_text().splitlines()) == 4
    # a negative offset skips the first video's frames instead
    assert call(run_args(root, "-o", tmp_path / "q.jsonl", "--frame-offset", "-2")) == 0
    assert "ends first: 2 frames pair after --frame-offset" in capsys.readouterr().err
    assert len((tmp_path / "q.jsonl").read_text().splitlines()) == 2


@pytest.mark.parametrize(
    "kw, extra, words",
    [
        (dict(cameras=(0,)), (), ["2 videos", "1 --camera", "2 --background", "as many of each"]),
        (dict(backgrounds=(0,)), (), ["2 videos", "2 --camera", "1 --background"]),
        (dict(videos=("A.mkv",)), (), ["1 video,", "2 --camera"]),
        (dict(), ("--frame-offset", "1", "--frame-offset", "2"), ["--frame-offset", "2 videos take 1, got 2"]),
        (dict(videos=("A.mkv",), cameras=(0,), backgrounds=(0,)), ("--frame-offset", "1"), ["1 video takes 0, got 1"]),
        (dict(cameras=(0, 0)), (), ["--camera", "given twice"]),
        (dict(videos=("A.mkv", "A.mkv")), (), ["A.mkv is given twice"]),
        (dict(backgrounds=(1, 0)), (), ["bg_1.png", "camera_0.json", "order of the --camera"]),
        (dict(), ("--frame-offset", "x"), ["--frame-offset", "integer"]),
    ],
)
def test_arguments_that_do_not_pair_up_are_one_line_and_change_nothing(rig_clip, tmp_path, capsys, kw, extra, words):
    root, _ = rig_clip
    if kw.get("backgrounds") == (1, 0):  # backgrounds of another size than their cameras
        small = tmp_path / "in"
        small.mkdir()
        for v in range(2):
            ap.Camera.load(root / f"camera_{v}.json").save(small / f"camera_{v}.json")
            img = cv2.imread(str(root / f"bg_{v}.png"))
            cv2.imwrite(str(small / f"bg_{v}.png"), cv2.resize(img, (160, 120)) if v == 1 else img)
        for name in ("A.mkv", "B.mkv", "poses.npz"):
            (small / name).symlink_to(root / name)
        root = small
        kw = dict(backgrounds=(1, 1))
    before = checksums(tmp_path)
    assert call(run_args(root, "-o", tmp_path / "p.jsonl", *extra, **kw)) == 2
    one_error(capsys, *words)
    assert checksums(tmp_path) == before


def test_a_video_of_another_size_than_its_camera_is_refused_and_writes_nothing(rig_clip, tmp_path, capsys):
    root, _ = rig_clip
    cap = cv2.VideoCapture(str(root / "B.mkv"))
    small = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        small.append(cv2.resize(img, (160, 120)))
    cap.release()
    write_video(tmp_path / "small.mkv", small)
    args = run_args(root, "-o", tmp_path / "p.jsonl", "--overlay", tmp_path / "o.mp4")
    args[2] = tmp_path / "small.mkv"
    assert call(args) == 2
    one_error(capsys, "small.mkv is 160x120", "camera_1.json", "320x240")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.mkv"]


@pytest.mark.slow
def test_demo_with_two_views_reports_each_view(tmp_path, gpu, capsys):
    out = tmp_path / "demo"
    args = ["demo", "--views", "2", "-o", out, "--frames", "3", "--size", "320x240", "--width", "320"]
    assert call([*args, "--cache-dir", tmp_path / "cache"]) == 0
    text = capsys.readouterr().out
    assert "accuracy on 3 frames" in text and "view 0" in text and "view 1" in text and "frames/s" in text
    for name in ("demo_0.mkv", "demo_1.mkv", "camera_0.json", "camera_1.json", "background_1.png", "overlay.mp4"):
        assert (out / name).stat().st_size > 0, name
    poses = [json.loads(line) for line in (out / "poses.jsonl").read_text().splitlines()]
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    assert len(poses) == len(truth) == 3
    assert len(poses[0]["left"]["joints2d_views"]) == len(truth[0]["joints2d_views"]) == 2
