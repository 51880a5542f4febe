"""The command line loses nothing and says what went wrong: outputs, inputs, errors and help (issue 21)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import build_parser, main
from armpose_gpu.camera.camera import default_camera

DATA = Path(__file__).parents[1] / "data"
SUBCOMMANDS = [
    "demo",
    "run",
    "batch",
    "poses",
    "build-library",
    "fit-body",
    "calibration-target",
    "calibrate",
    "cameras",
    "bench",
    "serve",
    "info",
]


def call(args) -> int:
    """main(args) as the console script sees it: argparse's own errors exit through SystemExit."""
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)


def stderr_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip() and "\r" not in line]


def one_error(capsys, *words) -> str:
    err = capsys.readouterr().err
    lines = [line.split("\r")[-1] for line in err.splitlines() if line.split("\r")[-1].strip()]
    lines = [line for line in lines if not line.startswith(("matching [", "building templates ["))]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("armpose-gpu"), lines
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def checksums(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def scene(tmp_path_factory, gpu):
    """A 4-frame demo at 320x240 (video, camera, body, background) and a cache with its library."""
    root = tmp_path_factory.mktemp("cli")
    demo = root / "demo"
    assert (
        main(
            [
                "demo",
                "-o",
                str(demo),
                "--frames",
                "4",
                "--size",
                "320x240",
                "--width",
                "320",
                "--cache-dir",
                str(root / "cache"),
                "--no-refine",
            ]
        )
        == 0
    )
    return root, demo


def run_args(scene, *extra):
    root, demo = scene
    return [
        "run",
        demo / "demo.mkv",
        "--camera",
        demo / "camera.json",
        "--background",
        demo / "background.png",
        "--width",
        "320",
        "--cache-dir",
        root / "cache",
        "--no-refine",
        *extra,
    ]


# -- 1. --force loses nothing ---------------------------------------------------------------------------
def test_an_output_on_the_input_is_refused_even_with_force(scene, capsys):
    _, demo = scene
    before = checksums(demo)
    assert call(run_args(scene, "-o", demo / "demo.mkv", "--force")) == 2
    one_error(capsys, "also an input", "--force does not change this")
    assert call(run_args(scene, "-o", demo / "x.jsonl", "--overlay", demo / "demo.mkv", "--force")) == 2
    one_error(capsys, "also an input")
    assert checksums(demo) == before


def test_a_run_that_fails_partway_keeps_the_previous_files(scene, tmp_path, capsys):
    root, demo = scene
    frames = tmp_path / "frames"
    frames.mkdir()
    cap = cv2.VideoCapture(str(demo / "demo.mkv"))
    for k in range(3):
        ok, img = cap.read()
        assert ok
        cv2.imwrite(str(frames / f"{k:03d}.png"), img if k < 2 else cv2.resize(img, (160, 120)))
    cap.release()
    outs = {
        "-o": tmp_path / "p.jsonl",
        "--csv": tmp_path / "p.csv",
        "--bvh": tmp_path / "p.bvh",
        "--overlay": tmp_path / "o.mp4",
    }
    for path in outs.values():
        path.write_text("the good results of yesterday\n")
    args = run_args(scene, "--force", *[v for kv in outs.items() for v in kv])
    args[1] = frames
    assert call(args) == 2
    line = one_error(capsys, "002.png", "160x120", "000.png", "320x240")
    assert "\r" not in line  # the error stands on its own line, after the progress bar
    for path in outs.values():
        assert path.read_text() == "the good results of yesterday\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["frames", *(p.name for p in outs.values())])


def test_a_successful_run_replaces_with_force_and_keeps_normal_permissions(scene, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    out.write_text("old\n")
    assert call(run_args(scene, "-o", out)) == 2
    one_error(capsys, "exists", "--force")
    assert call(run_args(scene, "-o", out, "--force")) == 0
    assert len(out.read_text().splitlines()) == 4
    assert out.stat().st_mode & 0o044  # not the private mode of a temporary file
    assert [p.name for p in tmp_path.iterdir()] == ["p.jsonl"]


# -- 2. exit 0 with wrong or missing output ------------------------------------------------------------------
def test_outputs_the_writers_cannot_write_are_refused_up_front(scene, tmp_path, capsys):
    assert call(run_args(scene, "-o", tmp_path / "p.jsonl", "--overlay", tmp_path / "x.txt")) == 2
    one_error(capsys, "x.txt", ".mp4")
    (tmp_path / "folder").mkdir()
    assert call(run_args(scene, "-o", tmp_path / "p.jsonl", "--overlay", tmp_path / "folder")) == 2
    one_error(capsys, "is a folder")
    assert call(run_args(scene, "-o", tmp_path / "p.jsonl", "--csv", tmp_path / "p.jsonl")) == 2
    one_error(capsys, "same file")
    assert call(run_args(scene, "-o", tmp_path / "missing" / "p.jsonl")) == 2
    one_error(capsys, "does not exist")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_a_truncated_video_is_reported_and_writes_nothing(scene, tmp_path, capsys):
    _, demo = scene
    data = (demo / "demo.mkv").read_bytes()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: int(len(data) * 0.4)])
    args = run_args(scene, "-o", tmp_path / "p.jsonl")
    args[1] = cut
    assert call(args) == 2
    one_error(capsys, "cut.mkv", "of the 4 frames", "--allow-partial")
    assert not (tmp_path / "p.jsonl").exists()
    args = run_args(scene, "-o", tmp_path / "p.jsonl", "--allow-partial")
    args[1] = cut
    assert call(args) == 0
    assert "warning" in capsys.readouterr().err
    assert 0 < len((tmp_path / "p.jsonl").read_text().splitlines()) < 4


@pytest.mark.parametrize(
    "option, value",
    [
        ("--smooth-beta", "nan"),
        ("--smooth-cutoff", "0"),
        ("--smooth-cutoff", "inf"),
        ("--width", "10"),
        ("--width", "wide"),
    ],
)
def test_numeric_options_are_finite_and_in_range(scene, tmp_path, capsys, option, value):
    assert call(run_args(scene, "-o", tmp_path / "p.jsonl", "--smooth", option, value)) == 2
    one_error(capsys, option)
    assert not (tmp_path / "p.jsonl").exists()


def test_a_pose_set_outside_the_joint_limits_is_refused(tmp_path, capsys):
    poses = ap.PoseSet.default().poses[:20].copy()
    poses[7, 8] = 10.0  # a left elbow flexed by 10 rad
    np.savez_compressed(tmp_path / "bad.npz", poses=poses.astype(np.float32), provenance=np.array("{}"))
    with pytest.raises(ValueError, match="pose 7"):
        ap.PoseSet.load(tmp_path / "bad.npz")
    default_camera((320, 240)).save(tmp_path / "camera.json")
    assert call(["build-library", "--camera", tmp_path / "camera.json", "--poses", tmp_path / "bad.npz"]) == 2
    one_error(capsys, "bad.npz", "outside the joint limits", "pose 7")


# -- 3. one working-width rule --------------------------------------------------------------------------------
def test_build_library_builds_what_run_looks_up(scene, tmp_path, capsys):
    root, demo = scene
    cache = tmp_path / "cache"
    cam = ap.Camera.load(demo / "camera.json").scaled(4.0)  # a 1280x960 camera: run works at 640
    cam.save(tmp_path / "camera.json")
    poses = ap.PoseSet(ap.PoseSet.default().poses[:40])
    poses.save(tmp_path / "poses.npz")
    assert (
        call(
            [
                "build-library",
                "--camera",
                tmp_path / "camera.json",
                "--poses",
                tmp_path / "poses.npz",
                "--cache-dir",
                cache,
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "at 640x480" in out and "built in" in out
    m = ap.Matcher(cam, poses=ap.PoseSet.load(tmp_path / "poses.npz"), cache_dir=cache, refine=False)
    assert not m.library_built  # found in the cache that build-library filled
    assert (
        call(
            [
                "build-library",
                "--camera",
                tmp_path / "camera.json",
                "--poses",
                tmp_path / "poses.npz",
                "--cache-dir",
                cache,
            ]
        )
        == 0
    )
    assert "already cached" in capsys.readouterr().out


def test_a_camera_that_does_not_see_the_subject_says_what_it_sees(tmp_path, capsys):
    C = default_camera((320, 240)).C @ np.array([[1, 0, 0, 3.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    ap.Camera(C, image_size=(320, 240)).save(tmp_path / "camera.json")
    assert (
        call(
            ["build-library", "--camera", tmp_path / "camera.json", "--cache-dir", tmp_path / "cache", "--width", "160"]
        )
        == 2
    )
    one_error(capsys, "does not see the subject", "shoulder at (")
    assert not list((tmp_path / "cache").glob("*.npz")) if (tmp_path / "cache").exists() else True
    behind = default_camera((320, 240)).C @ np.diag([1.0, 1.0, 1.0, 1.0])
    behind = ap.Camera(
        behind @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 10.0], [0, 0, 0, 1]]), image_size=(320, 240)
    )
    with pytest.raises(ValueError, match="behind"):
        ap.Matcher(behind, cache_dir=tmp_path / "cache", backend="numpy")


# -- 4. no tracebacks -------------------------------------------------------------------------------------------
def test_no_traceback_from_any_command(scene, tmp_path, capsys):
    root, demo = scene
    assert call(["poses", DATA / "daz_cmu94_04_first30.bvh", "-o", tmp_path / "p.npz", "--n", "0"]) == 2
    one_error(capsys, "--n")
    assert call(run_args(scene, "-o", tmp_path, "--force")) == 2
    one_error(capsys, "is a folder")
    assert call(["bench", "--compare", tmp_path / "a.json", tmp_path / "b.json"]) == 2
    one_error(capsys, "a.json", "does not exist")
    (tmp_path / "a.json").write_text("{}")
    assert call(["bench", "--compare", tmp_path / "a.json", tmp_path / "a.json"]) == 2
    one_error(capsys, "not a result")


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    import armpose_gpu.app.commands.adapter as adapter

    def broken(args):
        raise KeyError("a bug")

    monkeypatch.setattr(adapter, "cmd_info", broken)
    assert call(["info"]) == 1
    line = one_error(capsys, "internal error", "KeyError", "--debug")
    assert line.startswith("armpose-gpu: internal error")
    with pytest.raises(KeyError):
        main(["info", "--debug"])


# -- 5. messages that say what to do ------------------------------------------------------------------------------
def test_messages_name_the_file_and_the_value(scene, tmp_path, capsys):
    root, demo = scene
    (tmp_path / "text.npz").write_text("these are not poses\n")
    assert call(run_args(scene, "-o", tmp_path / "p.jsonl", "--poses", tmp_path / "text.npz")) == 2
    assert "allow_pickle" not in one_error(capsys, "text.npz", "armpose-gpu poses")
    cam = json.loads((demo / "camera.json").read_text())
    cam["image_size"] = "320x240"
    (tmp_path / "camera.json").write_text(json.dumps(cam))
    args = run_args(scene, "-o", tmp_path / "p.jsonl")
    args[args.index("--camera") + 1] = tmp_path / "camera.json"
    assert call(args) == 2
    one_error(capsys, "camera.json", "image_size", "[640, 480]", "'320x240'")
    m = ap.Matcher(ap.Camera.load(demo / "camera.json"), cache_dir=root / "cache", refine=False, working_width=320)
    with pytest.raises(ValueError, match="background is None"):
        m.set_background(None)


def test_a_skeleton_with_other_joint_names_is_read_with_a_joint_map(tmp_path, capsys):
    text = (DATA / "daz_cmu94_04_first30.bvh").read_text().replace("lShldr", "upperarm_left_x")
    (tmp_path / "odd.bvh").write_text(text)
    assert call(["poses", tmp_path / "odd.bvh", "-o", tmp_path / "p.npz", "--n", "10"]) == 2
    one_error(capsys, "--joint-map", "left shoulder")
    (tmp_path / "map.json").write_text(json.dumps({"left shoulder": "upperarm_left_x"}))
    assert (
        call(
            ["poses", tmp_path / "odd.bvh", "-o", tmp_path / "p.npz", "--n", "10", "--joint-map", tmp_path / "map.json"]
        )
        == 0
    )
    assert len(ap.PoseSet.load(tmp_path / "p.npz")) == 10
    (tmp_path / "map.json").write_text(json.dumps({"left shoulder joint": "x"}))
    assert call(["poses", tmp_path / "odd.bvh", "-o", tmp_path / "q.npz", "--joint-map", tmp_path / "map.json"]) == 2
    one_error(capsys, "unknown key", "left shoulder")


def test_an_error_after_a_progress_bar_starts_on_its_own_line(capsys):
    from armpose_gpu.app.progress import ProgressBar, end_line

    bar = ProgressBar("matching", "frames", interval=0.0)
    bar(1, 10)
    end_line()
    print("armpose-gpu: error: something", file=__import__("sys").stderr)
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == "armpose-gpu: error: something"


def test_a_bar_used_again_after_it_finished_times_the_new_run_from_there(capsys, monkeypatch):
    """Two cameras' libraries through one bar: the second's rate and time are its own."""
    from armpose_gpu.app import progress

    clock = iter([0.0, 20.0, 30.0, 40.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    bar = progress.ProgressBar("building templates", "templates", interval=0.0)  # starts at 0
    bar(100, 100)  # done at 20 s
    bar(50, 100)  # the next library: 50 in 10 s
    bar(100, 100)
    lines = [x for x in capsys.readouterr().err.replace("\r", "\n").split("\n") if x]
    assert "done in 20.0 s" in lines[0]
    assert "5 templates/s" in lines[1] and "10 s left" in lines[1]
    assert "done in 20.0 s" in lines[2]


# -- 6. help -----------------------------------------------------------------------------------------------------------
def test_every_subcommand_has_help_with_a_description_an_example_and_its_defaults(capsys):
    commands = build_parser()._subparsers._group_actions[0].choices
    assert sorted(commands) == sorted(SUBCOMMANDS)
    for name in SUBCOMMANDS:
        assert call([name, "--help"]) == 0
        text = capsys.readouterr().out
        assert "examples:" in text and f"armpose-gpu {name}" in text.split("examples:")[1], name
        parser = commands[name]
        assert parser.description, name
        formatter = parser._get_formatter()
        for action in parser._actions:
            if action.option_strings and action.default not in (None, False, "==SUPPRESS==") and action.dest != "help":
                assert "default" in formatter._get_help_string(action), (name, action.dest)  # shown in --help
        force = [a for a in parser._actions if "--force" in a.option_strings]
        assert all(a.help and ("replac" in a.help or "write" in a.help) for a in force), (
            name
        )  # --force says what it does
    assert call(["--help"]) == 0
    assert "COMMAND --help" in capsys.readouterr().out


def test_one_name_and_meaning_per_option():
    commands = build_parser()._subparsers._group_actions[0].choices
    helps: dict[str, set] = {}
    for _name, parser in commands.items():
        for action in parser._actions:
            for opt in action.option_strings:
                helps.setdefault(opt, set()).add(action.type.__name__ if action.type else "str")
    assert helps["--poses"] == {"str"}  # a pose set file wherever it appears
    assert len(helps["--width"]) == 1


# -- the matrix: every subcommand with bad arguments -------------------------------------------------------------------
BAD = [
    ["demo", "--frames", "0"],
    ["demo", "--step", "-1"],
    ["demo", "--size", "10x10"],
    ["demo", "--noise", "nan"],
    ["demo", "--width", "0"],
    ["demo", "-o", "camera.json"],
    ["run"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png"],
    ["run", "missing.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "out.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "video.mkv", "--force"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "existing.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "o.jsonl", "--overlay", "o.txt"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "o.jsonl", "--csv", "o.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "o.jsonl", "--smooth-beta", "nan"],
    ["run", "video.mkv", "--camera", "text.json", "--background", "bg.png", "-o", "o.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "text.json", "-o", "o.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "o.jsonl", "--poses", "text.json"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "sub"],
    ["poses"],
    ["poses", "clip.bvh", "-o", "p.npz", "--n", "0"],
    ["poses", "missing.bvh", "-o", "p.npz"],
    ["poses", "text.json", "-o", "p.npz"],
    ["poses", "clip.bvh", "-o", "clip.bvh", "--force"],
    ["build-library"],
    ["build-library", "--camera", "text.json"],
    ["build-library", "--camera", "camera.json", "--width", "-5"],
    ["build-library", "--camera", "camera.json", "--body", "text.json"],
    ["fit-body"],
    ["fit-body", "video.mkv", "--camera", "camera.json", "--background", "bg.png"],
    ["fit-body", "missing.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "b.json"],
    ["fit-body", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "b.txt"],
    ["fit-body", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "text.json"],
    ["fit-body", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "b.json", "--frames", "2"],
    ["fit-body", "video.mkv", "--camera", "camera.json", "--background", "bg.png", "-o", "b.json", "--initial", "x"],
    ["calibration-target", "--dpi", "0"],
    ["calibration-target", "--size", "0", "1", "1"],
    ["calibration-target", "--grid", "0", "3"],
    ["calibrate"],
    ["calibrate", "bg.png"],
    ["calibrate", "missing.png", "--box", "box.json", "-o", "cam.json"],
    ["calibrate", "bg.png", "--box", "text.json", "-o", "cam.json"],
    ["bench", "--compare", "a.json"],
    ["bench", "--compare", "a.json", "b.json"],
    ["bench", "--repeat", "0"],
    ["bench", "--size", "axb"],
    ["bench", "--json", "sub"],
    ["serve", "--port", "70000"],
    ["serve", "--port", "x"],
    ["serve", "--source", "0", "--camera", "missing.json"],
    ["serve", "--smooth-beta", "nan"],
    ["serve", "--fps", "0"],
    ["serve", "--max-frames", "-1"],
    ["info", "--bogus"],
    ["nosuchcommand"],
    [],
    # found by trying the commands as a new user
    ["calibrate", "bg.png", "--box", "text.json", "-o", "bg.png", "--force"],
    ["calibrate", "bg.png", "--box", "text.json", "-o", "c.json", "--show", "c.txt"],
    ["calibrate", "bg.png", "--box", "text.json", "-o", "c.json", "--show", "c.json"],
    ["calibrate", "--csv", "text.json", "-o", "text.json", "--force"],
    ["calibrate", "empty.png", "--box", "text.json", "-o", "c.json"],
    ["demo", "--size", "64x48"],
    ["demo", "--size", "99999x99999"],
    ["demo", "--seed", "-1"],
    ["poses", "clip.bvh", "-o", "p.json"],
    ["poses", "clip.bvh", "./clip.bvh", "-o", "p.npz"],
    ["calibrate", "bg.png", "bg.png", "--box", "text.json", "-o", "c.json"],
    ["poses", "clip.bvh", "-o", "p.npz", "--joint-map", "nope_map.json"],
    [
        "run",
        "video.mkv",
        "--camera",
        "camera.json",
        "--background",
        "bg.png",
        "-o",
        "o.jsonl",
        "--smooth-cutoff",
        "1e308",
    ],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "empty.png", "-o", "o.jsonl"],
    ["run", "video.mkv", "--camera", "camera.json", "--background", "sub", "-o", "o.jsonl"],
    ["run", "video.mkv", "--camera", "extra_camera.json", "--background", "bg.png", "-o", "o.jsonl"],
    [
        "run",
        "video.mkv",
        "--camera",
        "camera.json",
        "--body",
        "big_body.json",
        "--background",
        "bg.png",
        "-o",
        "o.jsonl",
    ],
    ["build-library", "--camera", "camera.json", "--cache-dir", "camera.json"],
    ["calibration-target", "--size", "5", "5", "5", "--dpi", "2400"],
    ["calibration-target", "-o", "sub"],
    ["bench", "--compare", "bad_bench.json", "bad_bench.json"],
    ["serve", "--source", "clip.bvh", "--camera", "camera.json", "--record-jsonl", "camera.json", "--force"],
    ["serve", "--source", "synthetic", "--camera", "camera.json", "--record-jsonl", "camera.json", "--force"],
    ["serve", "--source", "synthetic", "--record-jsonl", "r.jsonl", "--record-csv", "r.jsonl"],
    ["serve", "--source", "synthetic", "--record-video", "r.xyz"],
    ["serve", "--source", "synthetic", "--record-dir", "text.json"],
    ["serve", "--source", "nothere.mkv", "--camera", "camera.json"],
    ["serve", "--source", "sub", "--camera", "camera.json"],
    ["serve", "--source", "video.mkv", "--camera", "camera.json"],
    ["serve", "--fps", "1e308"],
    ["serve", "--source", "7", "--camera", "camera.json"],
]


@pytest.mark.parametrize("args", BAD, ids=[" ".join(a) or "(none)" for a in BAD])
def test_bad_arguments_give_one_line_exit_2_and_change_no_file(tmp_path, monkeypatch, capsys, args):
    monkeypatch.chdir(tmp_path)
    default_camera((320, 240)).save("camera.json")
    cv2.imwrite("bg.png", np.full((240, 320, 3), 90, np.uint8))
    Path("text.json").write_text("not json\n")
    Path("existing.jsonl").write_text("keep me\n")
    Path("video.mkv").write_bytes(b"\x1a\x45\xdf\xa3" + bytes(64))
    Path("clip.bvh").write_text((DATA / "daz_cmu94_04_first30.bvh").read_text())
    Path("empty.png").write_bytes(b"")
    Path("nope_map.json").write_text(json.dumps({"left shoulder": "Nope"}))
    Path("extra_camera.json").write_text(
        json.dumps({**json.loads(Path("camera.json").read_text()), "dist": [0.1, 0, 0, 0, 0]})
    )
    Path("big_body.json").write_text(json.dumps({"forearm_length": 25.0}))
    Path("bad_bench.json").write_text(json.dumps({"meta": {}, "kernels": {}, "frame": {}}))
    Path("sub").mkdir()
    (Path("sub") / "mine.txt").write_text("mine")
    before = checksums(tmp_path)
    assert call(args) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "error" in lines[0]
    assert checksums(tmp_path) == before


def test_a_truncated_background_or_frame_is_refused_with_its_name(scene, tmp_path, capsys):
    _, demo = scene
    data = (demo / "background.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    args = run_args(scene, "-o", tmp_path / "p.jsonl")
    args[args.index("--background") + 1] = tmp_path / "cut.png"
    assert call(args) == 2
    one_error(capsys, "cut.png", "truncated")
    assert not (tmp_path / "p.jsonl").exists()


def test_an_interrupted_demo_leaves_the_folder_as_it_was(tmp_path, monkeypatch, capsys):
    import armpose_gpu.app.commands.run as run

    out = tmp_path / "demo"
    out.mkdir()
    (out / "camera.json").write_text("yesterday's camera\n")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "_make_matcher", interrupted)  # after the video, camera and truth are written
    assert call(["demo", "-o", out, "--frames", "2", "--size", "320x240", "--force"]) == 130
    assert [p.name for p in out.iterdir()] == ["camera.json"]
    assert (out / "camera.json").read_text() == "yesterday's camera\n"


def test_calibration_target_writes_its_files_together(tmp_path, capsys):
    assert call(["calibration-target", "-o", tmp_path / "box", "--dpi", "100"]) == 0
    names = sorted(p.name for p in (tmp_path / "box").iterdir())
    assert names == ["box.json", "face_front.png", "face_left.png", "face_right.png", "face_top.png"]
