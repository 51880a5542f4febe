"""`armpose-gpu batch` on a local Ray with 2 workers (issue 20): three short synthetic sessions of held-out
motion, one of them with two cameras. The outputs must equal `armpose-gpu run`'s on each session; a worker
killed mid-run must cost no frame; a rerun must skip the finished chunks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

import armpose_gpu as ap
from armpose_gpu.app.cli import main
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import rig
from armpose_gpu.poses.mocap import read_bvh, retarget

from conftest import write_video

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray")

SIZE = (320, 240)
FRAMES = 30  # per session
CHUNK = ["--chunk-frames", "10", "--warmup", "3"]


def call(args) -> int:
    try:
        return main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def archive(tmp_path_factory, gpu):
    """Three sessions of 30 frames of the held-out clip at 320x240: s1 and s3 one camera (an .mkv and an
    .mp4), s2 the frontal+45-degree pair (view 1's video two frames ahead, synchronised by frame_offsets);
    a reduced pose set and a cache holding both cameras' libraries. Returns (folder, manifest path)."""
    root = tmp_path_factory.mktemp("archive")
    poses = ap.PoseSet(ap.PoseSet.default().poses[::40])
    poses.save(root / "poses.npz")
    body = ap.BodyModel()
    body.save(root / "body.json")
    clip = retarget(read_bvh(Path(ap.__file__).parent / "data" / "demo_heldout.bvh"))
    cameras = rig("front+45", SIZE).cameras
    for v, cam in enumerate(cameras):
        cam.save(root / f"camera_{v}.json")
    sessions = []
    for k, (name, views, suffix, seed) in enumerate((("s1", 1, ".mkv", 1), ("s2", 2, ".mkv", 2), ("s3", 1, ".mp4", 3))):
        scene = MultiViewScene.capsules(cameras[:views], body, noise_sigma=2.0, seed=seed)
        truth = clip[k * 20 : k * 20 + FRAMES + 2]
        shown = [scene.render(p) for p in truth]
        entry = {
            "name": name,
            "videos": [],
            "cameras": [],
            "backgrounds": [],
            "body": "body.json",
            "poses": "poses.npz",
        }
        for v in range(views):
            lead = 2 if v == 1 else 0  # view 1 starts two frames earlier
            write_video(
                root / f"{name}_{v}{suffix}", [mv.frames[v] for mv in shown[2 - lead : 2 - lead + FRAMES + lead]]
            )
            cv2.imwrite(str(root / f"{name}_bg_{v}.png"), scene.backgrounds[v])
            entry["videos"].append(f"{name}_{v}{suffix}")
            entry["cameras"].append(f"camera_{v}.json")
            entry["backgrounds"].append(f"{name}_bg_{v}.png")
        if views == 2:
            entry["frame_offsets"] = [2]
        sessions.append(entry)
    manifest = root / "sessions.json"
    manifest.write_text(json.dumps({"sessions": sessions}, indent=1))
    return root, manifest, sessions


def run_args(root: Path, entry: dict, out: Path) -> list:
    return [
        "run",
        *(root / v for v in entry["videos"]),
        *[a for c in entry["cameras"] for a in ("--camera", root / c)],
        *[a for b in entry["backgrounds"] for a in ("--background", root / b)],
        *[a for k in entry.get("frame_offsets", []) for a in ("--frame-offset", k)],
        "--body",
        root / entry["body"],
        "--poses",
        root / entry["poses"],
        "--width",
        "320",
        "--cache-dir",
        root / "cache",
        "-o",
        out,
        "--csv",
        out.with_suffix(".csv"),
        "--bvh",
        out.with_suffix(".bvh"),
        "--force",
    ]


def batch_args(manifest: Path, out: Path, *extra) -> list:
    return [
        "batch",
        manifest,
        "-o",
        out,
        "--workers",
        "2",
        "--width",
        "320",
        "--cache-dir",
        manifest.parent / "cache",
        *CHUNK,
        *extra,
    ]


def without_timings(path: Path) -> list:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    for r in rows:
        r.pop("timings")
    return rows


@pytest.fixture(scope="module")
def runs(archive, tmp_path_factory):
    """`armpose-gpu run` on each session: {name: (jsonl, csv, bvh)}."""
    root, _, sessions = archive
    out = tmp_path_factory.mktemp("runs")
    paths = {}
    for entry in sessions:
        jsonl = out / f"{entry['name']}.jsonl"
        assert call(run_args(root, entry, jsonl)) == 0
        paths[entry["name"]] = (jsonl, jsonl.with_suffix(".csv"), jsonl.with_suffix(".bvh"))
    return paths


def assert_same_as_run(out: Path, runs: dict) -> None:
    for name, (jsonl, csv_path, bvh) in runs.items():
        got = out / name
        assert without_timings(got / "poses.jsonl") == without_timings(jsonl), name
        assert (got / "angles.csv").read_bytes() == csv_path.read_bytes(), name
        assert (got / "arms.bvh").read_bytes() == bvh.read_bytes(), name


def test_the_outputs_equal_run_on_each_session_and_a_rerun_skips_the_chunks(archive, runs, tmp_path, capsys):
    root, manifest, _ = archive
    out = tmp_path / "out"
    assert call(batch_args(manifest, out)) == 0
    text = capsys.readouterr().out
    assert "3 of 3 sessions written" in text, text
    report = json.loads((out / "batch-report.json").read_text())
    assert [s["frames"] for s in report["sessions"]] == [FRAMES] * 3
    assert all(s["computed"] == s["chunks"] == 3 for s in report["sessions"]), report
    assert_same_as_run(out, runs)
    # the records of one chunk lost: the rerun matches that chunk alone, and writes the same outputs
    chunk = next((out / ".armpose-batch" / "s2").rglob("chunk-000000010.pkl"))
    chunk.unlink()
    (out / "s2" / "poses.jsonl").unlink()
    assert call(batch_args(manifest, out)) == 0
    report = json.loads((out / "batch-report.json").read_text())
    by = {s["name"]: s for s in report["sessions"]}
    assert by["s2"]["computed"] == 1 and by["s2"]["reused"] == 2, by["s2"]
    assert by["s1"]["status"] == by["s3"]["status"] == "done before"
    assert by["s1"]["computed"] == by["s3"]["computed"] == 0
    assert_same_as_run(out, runs)


def _workers() -> list:
    """PIDs of the Ray actor processes of this machine's batch workers."""
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [int(line.split()[0]) for line in out.splitlines()[1:] if "ray::ChunkWorker" in line]


def test_a_worker_killed_mid_run_loses_and_duplicates_no_frame(archive, runs, tmp_path):
    root, manifest, _ = archive
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "armpose_gpu", *map(str, batch_args(manifest, out, "--chunk-frames", "5"))]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.monotonic() + 300
    try:
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            done = list((out / ".armpose-batch").rglob("chunk-*.pkl")) if (out / ".armpose-batch").exists() else []
            pids = _workers()
            if done and pids:  # the job is under way: kill a worker, whatever it is doing
                killed = pids[0]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "the job ended before a worker could be killed"
    assert proc.returncode == 0, stderr
    report = json.loads((out / "batch-report.json").read_text())
    assert report["workers_lost"] >= 1, report
    assert "lost and replaced" in stdout
    assert_same_as_run(out, runs)
    for name in runs:  # every frame once, in order
        frames = [json.loads(line)["frame"] for line in (out / name / "poses.jsonl").read_text().splitlines()]
        assert frames == list(range(FRAMES))


def test_chunks_that_start_cold_are_joined_by_fix_ups_into_the_same_run(archive, runs, tmp_path, capsys):
    """--warmup 0: every chunk after the first starts with no tracking state, unlike one run through the
    video; the fix-ups match each again from its predecessor's state until the two meet."""
    root, manifest, _ = archive
    out = tmp_path / "out"
    assert call(batch_args(manifest, out, "--warmup", "0")) == 0
    report = json.loads((out / "batch-report.json").read_text())
    print(json.dumps(report["sessions"], indent=1))
    assert all(s["fixups"] >= 1 for s in report["sessions"]), report
    assert_same_as_run(out, runs)


def test_a_chunk_that_fails_is_retried_then_its_session_reported_and_the_others_written(
    archive, runs, tmp_path, capsys
):
    root, manifest, sessions = archive
    folder = tmp_path / "frames"  # s1's frames as images, the 15th cut to another size
    folder.mkdir()
    cap = cv2.VideoCapture(str(root / "s1_0.mkv"))
    for i in range(FRAMES):
        ok, frame = cap.read()
        assert ok
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame if i != 15 else frame[:100, :100])
    cap.release()
    bad = {**sessions[0], "name": "bad", "videos": [str(folder)]}
    m = root / "with_bad.json"
    m.write_text(json.dumps({"sessions": [bad, sessions[2]]}))
    out = tmp_path / "out"
    assert call(batch_args(m, out, "--retries", "1")) == 1
    captured = capsys.readouterr()
    assert "bad: FAILED" in captured.out and "frame 15 is 100x100" in captured.out, captured.out
    assert "1 session failed (bad)" in captured.err
    report = {s["name"]: s for s in json.loads((out / "batch-report.json").read_text())["sessions"]}
    assert report["bad"]["status"] == "failed" and not (out / "bad" / "poses.jsonl").exists()
    # --retries 1: tried twice, the chunk that holds frame 15 and the next, which reads the frames before it
    # for the colours they teach the segmentation (Matcher.scene_memory)
    assert report["bad"]["retried"] == 2
    assert report["s3"]["status"] == "done"
    assert without_timings(out / "s3" / "poses.jsonl") == without_timings(runs["s3"][0])


def test_smoothing_runs_in_frame_order_as_run_smooths(archive, tmp_path):
    root, _, sessions = archive
    m = root / "only_s2.json"
    m.write_text(json.dumps({"sessions": [sessions[1]]}))
    ref = tmp_path / "run.jsonl"
    assert call(run_args(root, sessions[1], ref) + ["--smooth"]) == 0
    out = tmp_path / "out"
    assert call(batch_args(m, out, "--smooth")) == 0
    assert without_timings(out / "s2" / "poses.jsonl") == without_timings(ref)
    assert (out / "s2" / "arms.bvh").read_bytes() == ref.with_suffix(".bvh").read_bytes()
    # the same records, written again without smoothing: nothing is matched again
    assert call(batch_args(m, out)) == 0
    report = json.loads((out / "batch-report.json").read_text())["sessions"][0]
    assert report["computed"] == 0 and report["reused"] == 3 and report["status"] == "done"
    assert without_timings(out / "s2" / "poses.jsonl") != without_timings(ref)


def test_a_job_joins_a_running_cluster_with_address(archive, runs, tmp_path):
    """`ray start --head`, then `batch --address`: the job's workers are the cluster's, and the outputs the same."""
    import socket

    root, _, sessions = archive
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ray_cli = str(Path(sys.executable).parent / "ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    head = ["--head", "--port", str(port), "--num-cpus", "2", "--include-dashboard=false", "--disable-usage-stats"]
    # --block: the head lives as long as this process, which stops only its own cluster (`ray stop` would
    # stop every Ray on the machine, a driver's included)
    proc = subprocess.Popen(
        [ray_cli, "start", *head, "--block"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while (
            subprocess.run(
                [ray_cli, "status", "--address", f"127.0.0.1:{port}"], capture_output=True, env=env, timeout=60
            ).returncode
            != 0
        ):
            assert proc.poll() is None and time.monotonic() < deadline, "the Ray head did not start"
            time.sleep(1.0)
        m = root / "only_s1.json"
        m.write_text(json.dumps({"sessions": [sessions[0]]}))
        out = tmp_path / "out"
        assert call(batch_args(m, out, "--address", f"127.0.0.1:{port}")) == 0
        assert without_timings(out / "s1" / "poses.jsonl") == without_timings(runs["s1"][0])
        assert ray.is_initialized() is False  # the job disconnected, and left the cluster running
        assert (
            subprocess.run(
                [ray_cli, "status", "--address", f"127.0.0.1:{port}"], capture_output=True, env=env, timeout=60
            ).returncode
            == 0
        )
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_a_cluster_that_is_not_there_is_one_clear_error(archive, tmp_path, capsys):
    root, manifest, _ = archive
    assert call(batch_args(manifest, tmp_path / "out", "--address", "127.0.0.1:1")) == 2
    err = capsys.readouterr().err
    assert "cannot join the Ray cluster at 127.0.0.1:1" in err and "Traceback" not in err, err
