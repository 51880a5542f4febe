"""armpose-gpu serve with several cameras (issue 15): frames paired by capture time, the skew in /metrics and
/health, the stream's multi-view keys, one overlay per view on the page, and the argument counts."""

import asyncio
import json
import re
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_serve import DEADLINE, TOKEN, _get, spawned_server, wait_for

from armpose_gpu.app.capture import CaptureSet, CaptureThread, FrameSlot


def _set_with(histories):
    """A CaptureSet over capture threads (never started) whose histories are ``histories[v]``: (index, time)."""
    caps = [CaptureThread(f"cam{v}") for v in range(len(histories))]
    cs = CaptureSet(caps)
    for cap, hist in zip(caps, histories):
        for i, t in hist:
            cap.history.append(FrameSlot(np.full((2, 2, 3), i, np.uint8), i, t))
    return cs, caps


def test_frames_are_paired_by_capture_time():
    # camera 1 runs at 60 frames/s, camera 0 at 30, 10 ms out of phase
    cs, caps = _set_with([[(0, 1.000), (1, 1.033)], [(0, 0.985), (1, 1.002), (2, 1.018), (3, 1.035)]])
    s = cs.latest(timeout=0)
    # the newest moment both reached is camera 0's 1.033: camera 1's frame nearest it is 3 (1.035)
    assert s.indices == [1, 3] and s.index == 1 and s.time == 1.033
    assert s.skew_ms == pytest.approx(2.0) and [f[0, 0, 0] for f in s.frame] == [1, 3]
    assert cs.latest(timeout=0) is None  # no new frame from either: no set (nothing is taken twice)
    caps[1].history.append(FrameSlot(np.zeros((2, 2, 3), np.uint8), 4, 1.052))
    assert cs.latest(timeout=0) is None  # camera 0 has nothing new yet
    caps[0].history.append(FrameSlot(np.zeros((2, 2, 3), np.uint8), 2, 1.066))
    caps[1].history.append(FrameSlot(np.zeros((2, 2, 3), np.uint8), 5, 1.068))
    s = cs.latest(timeout=0)
    assert s.indices == [2, 5] and s.skew_ms == pytest.approx(2.0)
    # frames read and never in a set: camera 0 its 0, camera 1 its 0, 1, 2 and 4
    caps[0].frames_read, caps[1].frames_read = 3, 6
    assert [v["frames_dropped"] for v in cs.per_view()] == [1, 4] and cs.frames_dropped == 5
    assert cs.frames_read == 9 and cs.views == 2
    assert cs.skew() == {"last": 2.0, "median": 2.0, "max": 2.0, "sets": 2}


def test_the_reference_is_the_newest_moment_every_source_reached():
    # camera 0's newest frame is 25 ms after camera 1's: camera 0 gives its older frame, nearer camera 1's
    cs, _ = _set_with([[(0, 2.000), (1, 2.033)], [(0, 2.008)]])
    s = cs.latest(timeout=0)
    assert s.indices == [0, 0] and s.skew_ms == pytest.approx(8.0)


def test_a_set_waits_for_every_source_and_a_source_state_is_named():
    cs, caps = _set_with([[(0, 1.0)], []])
    t = time.monotonic()
    assert cs.latest(timeout=0.2) is None and time.monotonic() - t >= 0.19
    caps[0].state, caps[1].state = "ok", "reconnecting in 0.50 s (cable pulled)"
    assert cs.state == "view 1 (cam1): reconnecting in 0.50 s (cable pulled)"
    caps[1].error = "cable pulled"
    assert cs.error == "view 1 (cam1): cable pulled"
    assert cs.skew()["sets"] == 0 and cs.skew()["median"] is None


class _Counter:
    """A 30 frames/s camera whose frames say their own number."""

    def __init__(self):
        self.n = 0

    def isOpened(self):
        return True

    def read(self):
        time.sleep(1 / 30)
        self.n += 1
        return True, np.full((4, 4, 3), self.n % 256, np.uint8)

    def release(self):
        pass


def test_capture_threads_pair_live_and_take_a_median_background():
    cs = CaptureSet.of(["a", "b"], openers=[lambda spec, loop: _Counter()] * 2).start()
    try:
        sets = []
        end = time.monotonic() + 60
        while len(sets) < 10 and time.monotonic() < end:
            s = cs.latest(timeout=1.0)
            if s is not None:
                sets.append(s)
        bg = cs.median_background(3)
    finally:
        cs.stop()
    assert len(sets) == 10
    assert all(b.index > a.index for a, b in zip(sets, sets[1:]))
    assert all(s.skew_ms < 1000 for s in sets) and cs.skew()["sets"] >= 13  # the background's sets counted too
    assert len(bg) == 2 and bg[0].shape == (4, 4, 3)


def test_synthetic_views_play_the_same_pose_on_one_clock(tmp_path):
    from armpose_gpu.app.capture import SyntheticSource, synthetic_views
    from armpose_gpu.eval.rigs import rig

    cams = rig("front+45", (128, 96)).cameras
    views = synthetic_views(cams, fps=50, cache_dir=tmp_path, n_frames=6)
    # view 0 is the one-camera loop itself (the same cached file); view 1 its own, of the same poses
    one = SyntheticSource(size=(128, 96), cache_dir=tmp_path, n_frames=6)
    assert views[0].cache_path == one.cache_path and not one.rendered
    assert views[1].cache_path != views[0].cache_path and views[1].camera is cams[1]
    np.testing.assert_array_equal(views[0].poses, views[1].poses)
    for _ in range(8):  # through the loop's end: each read of view 1 right after view 0's is the same frame
        views[0].read()
        views[1].read()
        assert views[0].truth.index == views[1].truth.index
        np.testing.assert_array_equal(views[0].truth.pose, views[1].truth.pose)
    assert not np.array_equal(views[0].truth.frame, views[1].truth.frame)
    time.sleep(0.2)  # a reader that falls behind skips to the frame due now, as a camera does
    before = views[1].truth.index
    views[1].read()
    assert views[1].truth.index >= before + 5


BAD_COUNTS = [
    (["--source", "0", "--source", "1", "--camera", "a.json"], "1 --camera for 2 views"),
    (["--camera", "a.json", "--camera", "b.json", "--source", "x.mp4"], "2 --camera for 1 view"),
    (["--source", "synthetic", "--views", "2", "--camera", "a.json"], "1 --camera for 2 views"),
    (["--source", "synthetic", "--views", "2", "--background", "a.png"], "1 --background for 2 views"),
    (
        ["--camera", "a.json", "--source", "a.mp4", "--camera", "b.json", "--source", "b.mp4", "--background", "a"],
        "1 --background for 2 views",
    ),
    (["--source", "a.mp4", "--source", "b.mp4", "--views", "3"], "--views 3 but 2 --source"),
    (["--source", "synthetic", "--views", "5"], "argument --views: must be at most 3"),
    (["--source", "synthetic", "--source", "synthetic"], "cannot be paired with other sources"),
    (["--source", "0", "--source", "synthetic", "--views", "2"], "cannot be paired with other sources"),
]


@pytest.mark.parametrize("argv, message", BAD_COUNTS)
def test_counts_that_disagree_are_one_line_before_the_port(tmp_path, monkeypatch, capsys, argv, message):
    import armpose_gpu.app.serve
    from armpose_gpu.app.cli import main

    def must_not_bind(*a, **k):
        raise AssertionError("bound the port before checking the arguments")

    monkeypatch.setattr(armpose_gpu.app.serve, "bind_socket", must_not_bind)
    monkeypatch.chdir(tmp_path)
    rc = main(["serve", *argv, "--port", "0", "--cache-dir", str(tmp_path / "cache")])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1 and re.match(r"armpose-gpu( serve)?: error: ", err)
    assert not (tmp_path / "cache").exists()


def test_two_real_sources_are_checked_like_one(tmp_path, capsys):
    from armpose_gpu.app.cli import main

    (tmp_path / "a.json").write_text("{}")
    (tmp_path / "b.json").write_text("{}")
    args = ["serve", "--port", "0", "--camera", str(tmp_path / "a.json"), "--camera", str(tmp_path / "b.json")]
    assert main([*args, "--source", str(tmp_path / "none.mp4"), "--source", str(tmp_path / "gone.mp4")]) == 2
    assert "none.mp4: no such video file" in capsys.readouterr().err
    assert main([*args, "--source", "rtsp://cam/1", "--source", "rtsp://cam/1"]) == 2
    assert "--source rtsp://cam/1 is given twice" in capsys.readouterr().err
    args[-1] = str(tmp_path / "a.json")
    assert main([*args, "--source", "rtsp://cam/1", "--source", "rtsp://cam/2"]) == 2
    assert "is given twice" in capsys.readouterr().err


@pytest.fixture(scope="module")
def server(tmp_path_factory, gpu):
    """`armpose-gpu serve --source synthetic --views 2` in its own process; yields (base url, folder, process)."""
    d = tmp_path_factory.mktemp("serve_views")
    cmd = [
        sys.executable,
        "-m",
        "armpose_gpu.app.cli",
        "serve",
        "--source",
        "synthetic",
        "--views",
        "2",
        "--port",
        "0",
        "--token",
        TOKEN,
        "--width",
        "320",
        "--no-refine",
        "--cache-dir",
        str(d / "cache"),
        "--record-jsonl",
        str(d / "r.jsonl"),
        "--record-video",
        str(d / "r.mp4"),
        "--record-dir",
        str(d / "recordings"),
    ]
    # the first start renders two synthetic loops and builds two libraries
    yield from spawned_server(cmd, d, startup_s=900)


def _json(url, path):
    return json.loads(_get(f"{url}{path}{'&' if '?' in path else '?'}token={TOKEN}")[1])


@pytest.mark.slow
def test_two_synthetic_sources_stream_results_of_both_views(server):
    import aiohttp

    url, _, _ = server

    async def receive(n):
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url.replace("http", "ws") + f"/ws?token={TOKEN}") as ws:
                return [json.loads((await ws.receive(timeout=60)).data) for _ in range(n)]

    msgs = asyncio.run(receive(5))
    assert len({m["frame"] for m in msgs}) == 5
    for m in msgs:
        assert {"frame", "timestamp", "view_frames", "view_timestamps", "skew_ms", "left", "right"} <= set(m)
        assert len(m["view_frames"]) == 2 and len(m["view_timestamps"]) == 2
        assert m["skew_ms"] == pytest.approx(1000 * (max(m["view_timestamps"]) - min(m["view_timestamps"])), abs=0.01)
        for side in ("left", "right"):
            assert len(m[side]["joints2d_views"]) == 2 and len(m[side]["view_scores"]) == 2
            assert m[side]["joints2d_views"][0] == m[side]["joints2d"]
    assert any(m["left"]["found"] and m["right"]["found"] for m in msgs)
    for a, b in zip(msgs, msgs[1:]):  # each source's capture index goes up: no frame is matched twice
        assert all(j > i for i, j in zip(a["view_frames"], b["view_frames"]))


@pytest.mark.slow
def test_the_skew_is_in_metrics_and_health(server):
    url, _, _ = server
    wait_for(lambda: _json(url, "/metrics")["skew_ms"]["sets"] >= 30, "30 paired sets")
    m = _json(url, "/metrics")
    assert set(m["skew_ms"]) == {"last", "median", "max", "sets"}
    # the synthetic views play one clock: their frames of a set are taken within milliseconds, far less than
    # the 33 ms between frames (a loaded machine may delay a capture thread's wake-up now and then: the median)
    assert 0 <= m["skew_ms"]["median"] < 1000 / 30 / 2 and m["skew_ms"]["max"] >= m["skew_ms"]["median"]
    assert [v["source"] for v in m["views"]] == ["synthetic view 0", "synthetic view 1"]
    assert m["frames_read"] == sum(v["frames_read"] for v in m["views"]) and m["errors"] == 0
    h = json.loads(_get(url + "/health")[1])  # no token needed
    assert h["status"] == "ok" and h["sources"] == ["ok", "ok"] and set(h["skew_ms"]) == {"median", "max"}


@pytest.mark.slow
def test_one_overlay_per_view_and_every_view_side_by_side(server):
    import cv2

    url, _, _ = server
    sizes = {}
    for q in ("view=0&", "view=1&", ""):
        status, body = _get(f"{url}/overlay.jpg?{q}token={TOKEN}")
        assert status == 200
        sizes[q] = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR).shape
    assert sizes["view=0&"] == sizes["view=1&"] == (480, 640, 3) and sizes[""] == (480, 1280, 3)
    for bad in ("view=2", "view=-1", "view=x"):
        assert _get(f"{url}/overlay.jpg?{bad}&token={TOKEN}")[0] == 400


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_page_in_headless_chromium_shows_both_views(server, tmp_path):
    import cv2

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
    from cdp import Browser

    url, _, _ = server
    shot = tmp_path / "page.png"

    async def drive():
        async with Browser(tmp_path, size=(1400, 900)) as browser:
            page = await browser.open(f"{url}/?token={TOKEN}")
            await page.wait_for(
                "!document.getElementById('view0').hidden && !document.getElementById('view1').hidden",
                what="both views' overlays",
            )
            await asyncio.sleep(1.0)
            rects = await page.eval(
                "[0, 1].map(v => { const r = document.getElementById('view' + v).getBoundingClientRect();"
                " return [r.left, r.top, r.right, r.bottom].map(Math.round); })"
            )
            await page.screenshot(shot)
        return rects

    rects = asyncio.run(drive())
    img = cv2.imread(str(shot))
    assert img is not None
    # the two views side by side, each a camera image with both arms drawn on it
    (l0, t0, r0, _), (l1, t1, _, _) = rects
    assert l1 >= r0 and abs(t1 - t0) < 5, rects
    for left, top, right, bottom in rects:
        view = img[top:bottom, left:right]
        b, g, r = (view[..., k].astype(int) for k in range(3))
        red = (r > 180) & (g < 110) & (b < 110)  # the left arm's drawn links
        green = (g > 180) & (r < 110) & (b < 110)  # the right arm's
        skin = (r > 150) & (g > 110) & (b > 80) & (r > b)  # the camera image itself
        assert red.sum() > 50 and green.sum() > 50 and skin.sum() > 500


@pytest.mark.slow
def test_stopping_records_the_views_and_their_overlay_video(server):
    import urllib.request

    url, d, proc = server
    # a recording from the page as well, still running when the server stops: finished and kept
    req = urllib.request.Request(
        f"{url}/recording?token={TOKEN}",
        data=json.dumps({"formats": ["jsonl", "bvh", "video"]}).encode(),
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    with urllib.request.urlopen(req, timeout=60) as r:
        assert r.status == 201
    wait_for(lambda: _json(url, "/recording")["frames"] >= 3, "3 results recorded from the page")
    wait_for(lambda: _json(url, "/metrics")["frames_processed"] >= 20, "20 results")
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=DEADLINE) == 0
    (page,) = (d / "recordings").iterdir()
    assert sorted(p.name for p in page.iterdir()) == ["motion.bvh", "overlay.mp4", "poses.jsonl"]
    page_rows = [json.loads(line) for line in (page / "poses.jsonl").read_text().splitlines()]
    assert len(page_rows) >= 3 and all(len(r["left"]["joints2d_views"]) == 2 for r in page_rows)
    rows = [json.loads(line) for line in (d / "r.jsonl").read_text().splitlines()]
    assert len(rows) >= 20 and all(len(r["left"]["joints2d_views"]) == 2 for r in rows)
    import cv2

    video = cv2.VideoCapture(str(d / "r.mp4"))  # the overlay video: the two views side by side
    ok, frame = video.read()
    n = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    video.release()
    assert ok and frame.shape == (480, 1280, 3) and n == len(rows)
