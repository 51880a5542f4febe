"""The batch manifest (issue 20): JSON and CSV, and every bad manifest refused before any work, naming the
session and the field."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.batch.manifest import ManifestError, load_manifest

from conftest import write_video

SIZE = (160, 120)


def call(args) -> int:
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture()
def files(tmp_path):
    """Two cameras' files, backgrounds and 4-frame videos of 160x120, and a body file."""
    cam = ap.Camera.look_at(eye=(0, 0.9, 2.2), target=(0, 0.5, 0), image_size=SIZE, fov_y_deg=48.0)
    for v in range(2):
        cam.save(tmp_path / f"cam{v}.json")
        cv2.imwrite(str(tmp_path / f"bg{v}.png"), np.full((SIZE[1], SIZE[0], 3), 90, np.uint8))
        write_video(tmp_path / f"v{v}.mkv", [np.full((SIZE[1], SIZE[0], 3), 90, np.uint8)] * (4 + v))
    ap.BodyModel().save(tmp_path / "body.json")
    return tmp_path


def good(**change) -> dict:
    entry = {
        "name": "s1",
        "videos": ["v0.mkv"],
        "cameras": ["cam0.json"],
        "backgrounds": ["bg0.png"],
        "body": "body.json",
    }
    entry.update(change)
    return {k: v for k, v in entry.items() if v is not None}


def write(folder: Path, *sessions) -> Path:
    p = folder / "m.json"
    p.write_text(json.dumps({"sessions": list(sessions)}))
    return p


def test_a_json_manifest_gives_its_sessions_with_paths_from_its_folder(files):
    two = good(
        name="s2",
        videos=["v0.mkv", "v1.mkv"],
        cameras=["cam0.json", "cam1.json"],
        backgrounds=["bg0.png", "bg1.png"],
        frame_offsets=[1],
    )
    s1, s2 = load_manifest(write(files, good(), two))
    assert s1.videos == [files / "v0.mkv"] and s1.body == files / "body.json"
    assert s1.frame_count == 4 and s1.skips == [0]
    assert s2.skips == [0, 1] and s2.frame_count == 4  # 4 frames, and 5 - 1 of the second video


def test_a_csv_manifest_is_one_row_per_camera(files):
    p = files / "m.csv"
    p.write_text(
        "session,video,camera,background,body,frame_offset\n"
        "s1,v0.mkv,cam0.json,bg0.png,body.json,\n"
        "s2,v0.mkv,cam0.json,bg0.png,body.json,\n"
        "s2,v1.mkv,cam1.json,bg1.png,,1\n"
    )
    s1, s2 = load_manifest(p)
    assert len(s1.videos) == 1 and len(s2.videos) == 2 and s2.frame_offsets == [1]
    assert s2.body == files / "body.json"


@pytest.mark.parametrize(
    "entry, words",
    [
        (good(videos=["missing.mkv"]), ["session 's1'", "'videos[0]'", "missing.mkv does not exist"]),
        (good(cameras=["cam0.json", "cam1.json"]), ["session 's1'", "'cameras'", "2 for 1 video"]),
        (good(videos="v0.mkv"), ["session 's1'", "'videos'", "list of file paths"]),
        (good(body=3), ["session 's1'", "'body'", "file path"]),
        (good(frame_offsets=[1]), ["'frame_offsets'", "0 expected"]),
        (good(name="a/b"), ["field 'name'"]),
        (good(body=None), ["session 's1'", "'body': missing"]),
        (good(extra=1), ["unknown field 'extra'"]),
        (good(backgrounds=["body.json"]), ["'backgrounds[0]'"]),
        (good(cameras=["body.json"]), ["'cameras[0]'", "camera file"]),
        (good(name="batch-report.json"), ["field 'name'"]),
        (
            good(videos=["v0.mkv", "v0.mkv"], cameras=["cam0.json", "cam1.json"], backgrounds=["bg0.png", "bg1.png"]),
            ["'videos': a file is given twice"],
        ),
        (good(poses="body.json"), ["'poses'", "not a pose set"]),
        (good(poses="bg0.png"), ["'poses'"]),
    ],
)
def test_a_bad_session_is_refused_naming_the_session_and_the_field(files, entry, words):
    with pytest.raises(ManifestError) as e:
        load_manifest(write(files, entry))
    for w in words:
        assert w in str(e.value), str(e.value)


def test_a_csv_from_a_spreadsheet_with_a_byte_order_mark_reads(files):
    p = files / "m.csv"
    p.write_bytes("\ufeffsession,video,camera,background,body\ns1,v0.mkv,cam0.json,bg0.png,body.json\n".encode())
    assert [s.name for s in load_manifest(p)] == ["s1"]
    p.write_text("session,video,camera,background,body,frame_offset\ns1,v0.mkv,cam0.json,bg0.png,body.json,2\n")
    with pytest.raises(ManifestError, match="'frame_offset': the first camera's row takes none"):
        load_manifest(p)


def test_names_that_differ_only_in_case_are_refused(files):
    with pytest.raises(ManifestError, match="also in case"):
        load_manifest(write(files, good(), good(name="S1")))


def test_every_problem_is_reported_at_once_and_nothing_runs(files, tmp_path, capsys):
    m = write(files, good(), good(name="s2", videos=["nope.mkv"]), good(name="s1"))
    out = tmp_path / "out"
    assert call(["batch", m, "-o", out]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "session 's2', field 'videos[0]'" in err and "used by an earlier session" in err, err
    assert "Nothing was run" in err
    assert not out.exists()  # refused before any work: not even the output folder


def test_a_video_of_another_size_than_its_camera_is_refused(files):
    cam = ap.Camera.load(files / "cam0.json")
    ap.Camera(cam.C, image_size=(320, 240)).save(files / "big.json")
    with pytest.raises(ManifestError, match=r"'backgrounds\[0\]'.*160x120.*320x240"):
        load_manifest(write(files, good(cameras=["big.json"])))


def test_not_json_or_no_sessions(files):
    (files / "m.json").write_text("{")
    with pytest.raises(ManifestError, match="not valid JSON"):
        load_manifest(files / "m.json")
    (files / "m.json").write_text('{"sessions": []}')
    with pytest.raises(ManifestError, match="no sessions"):
        load_manifest(files / "m.json")
    (files / "m.txt").write_text("")
    with pytest.raises(ManifestError, match=".json or .csv"):
        load_manifest(files / "m.txt")


def test_an_output_folder_of_other_files_is_refused_without_force(files, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert call(["batch", write(files, good()), "-o", out]) == 2
    assert "holds no earlier batch job" in capsys.readouterr().err
    assert (out / "mine.txt").read_text() == "keep"
