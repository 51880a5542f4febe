"""Recordings started and stopped from the page (issue 22): one new folder each, every format, downloads."""

import asyncio
import csv
import json
from types import SimpleNamespace

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.recording_job import FORMATS, RecordingJob
from armpose_gpu.app.serve import ServerState, make_app
from armpose_gpu.matching.result import ArmResult, FrameResult


def _result(i: int, elbow_deg: float = 30.0) -> FrameResult:
    q = np.array([1.0, 0.0, 0.0, 0.0])
    arm = ArmResult(
        side="left",
        found=True,
        status="found",
        shoulder_quat=q,
        elbow_angle=np.radians(elbow_deg),
        joints3d={"wrist": np.array([0.2, 0.1, 0.3])},
        score=0.2,
    )
    return FrameResult(arm, ArmResult(side="right", found=False, status="missing"), {}, frame_index=i)


def _job(tmp_path, clock=None):
    return RecordingJob(tmp_path / "recs", body_of=ap.BodyModel, fps=10.0, clock=clock or (lambda: 1_800_000_000.0))


def test_a_recording_writes_every_format_into_a_folder_of_its_own(tmp_path):
    job = _job(tmp_path)
    assert job.to_dict()["state"] == "idle" and not (tmp_path / "recs").exists()  # made when first needed
    frame = np.zeros((48, 64, 3), np.uint8)
    got = job.start(["jsonl", "csv", "bvh", "video"])
    assert got["state"] == "recording" and job.wants_video
    for i in range(5):
        job.write(_result(i, 20.0 + i), time=i / 10, frame=frame)
    assert job.to_dict()["frames"] == 5
    done = job.stop()
    assert done["state"] == "stopped" and done["frames"] == 5
    names = {f["name"] for f in done["files"]}
    assert names == set(FORMATS.values())
    here = tmp_path / "recs" / done["recording"]
    assert sorted(p.name for p in here.iterdir()) == sorted(names)  # no temporary file left
    lines = [json.loads(s) for s in (here / "poses.jsonl").read_text().splitlines()]
    assert [d["frame"] for d in lines] == [0, 1, 2, 3, 4]
    rows = list(csv.DictReader(open(here / "angles.csv")))
    assert float(rows[4]["left_elbow_deg"]) == pytest.approx(24.0) and rows[0]["right_found"] == "0"
    bvh = (here / "motion.bvh").read_text()
    assert bvh.startswith("HIERARCHY") and "Frames: 5" in bvh
    assert (here / "overlay.mp4").stat().st_size > 0
    for f in done["files"]:
        assert f["url"] == f"/recordings/{done['recording']}/{f['name']}" and f["bytes"] > 0
        assert job.file(done["recording"], f["name"]) == here / f["name"]
    assert job.file(done["recording"], "../../etc/passwd") is None and job.file("rec-nope", "poses.jsonl") is None


def test_no_recording_replaces_another(tmp_path):
    job = _job(tmp_path)  # the clock stands still: every recording has the same second
    seen = []
    for _ in range(3):
        job.start(["jsonl"])
        job.write(_result(0), time=0.0)
        seen.append(job.stop()["recording"])
    assert seen[0].startswith("rec-") and seen[1:] == [seen[0] + "-2", seen[0] + "-3"]
    for name in seen:
        assert len((tmp_path / "recs" / name / "poses.jsonl").read_text().splitlines()) == 1


def test_bad_requests_say_what_to_do(tmp_path):
    job = _job(tmp_path)
    with pytest.raises(ValueError, match="unknown format.*'gif'.*choose from jsonl, csv, bvh, video"):
        job.start(["jsonl", "gif"])
    with pytest.raises(ValueError, match="no format chosen"):
        job.start([])
    with pytest.raises(ValueError, match="not recording"):
        job.stop()
    job.start(["csv"])
    with pytest.raises(ValueError, match="already recording into rec-"):
        job.start(["csv"])
    job.stop()
    blocked = RecordingJob(tmp_path / "afile", body_of=ap.BodyModel)
    (tmp_path / "afile").write_text("mine")
    with pytest.raises(OSError, match="is a file"):
        blocked.start(["csv"])
    assert (tmp_path / "afile").read_text() == "mine"


def test_a_failed_write_ends_the_recording_not_the_server(tmp_path):
    job = _job(tmp_path)
    job.start(["jsonl"])
    job.write(_result(0), time=0.0)

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    job.recorder.write = full
    job.write(_result(1), time=0.1)  # no exception into the matching thread
    got = job.to_dict()
    assert got["state"] == "failed" and "No space left" in got["message"] and not job.recording
    assert got["files"][0]["name"] == "poses.jsonl"  # what was written before is kept


def test_the_server_closes_a_running_recording(tmp_path):
    job = _job(tmp_path)
    job.start(["jsonl", "bvh"])
    job.write(_result(0), time=0.0)
    job.close()  # what run_server does when it stops
    here = tmp_path / "recs" / job.name
    assert (here / "motion.bvh").is_file() and (here / "poses.jsonl").is_file()


def test_the_recording_endpoints(tmp_path):
    from aiohttp.test_utils import TestClient, TestServer

    state = ServerState(matcher_factory=None, capture=SimpleNamespace(views=1), token="t0k")
    state.recording = _job(tmp_path)
    auth = {"Authorization": "Bearer t0k"}

    async def run():
        async with TestClient(TestServer(make_app(state))) as client:
            assert (await client.get("/recording")).status == 401
            r = await client.get("/recording", headers=auth)
            assert r.status == 200 and (await r.json())["formats_available"] == list(FORMATS)
            r = await client.post("/recording", json={"formats": ["jsonl", "webm"]}, headers=auth)
            assert r.status == 400 and "webm" in (await r.json())["error"]
            r = await client.post("/recording", data="{", headers=auth)
            assert r.status == 400 and "JSON" in (await r.json())["error"]
            r = await client.post("/recording", json={"formats": "jsonl"}, headers=auth)  # as a list or "a,b"
            assert r.status == 201 and (await r.json())["formats"] == ["jsonl"]
            r = await client.post("/recording", json={}, headers=auth)
            assert r.status == 409 and "already recording" in (await r.json())["error"]
            for i in range(3):
                state._record(SimpleNamespace(frame=None, time=state.started + i / 10), _result(i), None, None)
            r = await client.post("/recording/stop", headers=auth)
            done = await r.json()
            assert r.status == 200 and done["frames"] == 3
            assert (await client.post("/recording/stop", headers=auth)).status == 409
            url = done["files"][0]["url"]
            assert (await client.get(url)).status == 401
            r = await client.get(url + "?token=t0k")  # the page's download links carry the token
            assert r.status == 200 and "attachment" in r.headers["Content-Disposition"]
            assert len((await r.text()).splitlines()) == 3
            r = await client.get(f"/recordings/{done['recording']}/..%2F..%2Fsecret", headers=auth)
            assert r.status == 404

    asyncio.run(run())
    bare = ServerState(matcher_factory=None, capture=SimpleNamespace(views=1))

    async def none():
        async with TestClient(TestServer(make_app(bare))) as client:
            r = await client.get("/recording")
            assert r.status == 404 and "records nothing" in (await r.json())["error"]

    asyncio.run(none())
