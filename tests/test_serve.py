"""armpose-gpu serve end to end against a real server process on loopback, and its parts."""

import asyncio
import json
import re
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from armpose_gpu import quaternion as quat
from armpose_gpu.capture import CaptureThread
from armpose_gpu.exports import euler_zxy, matrix_zxy
from armpose_gpu.filters import OneEuroFilter

TOKEN = "s3cret"


@pytest.fixture(scope="module")
def server(tmp_path_factory, gpu):
    """`armpose-gpu serve --source synthetic` in its own process; yields (base url, folder, process)."""
    d = tmp_path_factory.mktemp("serve")
    cmd = [sys.executable, "-m", "armpose_gpu.cli", "serve", "--source", "synthetic", "--port", "0", "--token", TOKEN,
           "--width", "320", "--no-refine", "--cache-dir", str(d / "cache"), "--max-frames", "600",
           "--record-jsonl", str(d / "r.jsonl"), "--record-bvh", str(d / "r.bvh"), "--record-csv", str(d / "r.csv")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = None
    deadline = time.time() + 240
    while time.time() < deadline:
        line = proc.stdout.readline()
        m = re.search(r"serving (http://127\.0\.0\.1:\d+)/", line or "")
        if m:
            url = m.group(1)
            break
        if proc.poll() is not None:
            break
    if url is None:
        proc.kill()
        pytest.fail(f"the server did not start: {proc.stderr.read()[-2000:]}")
    yield url, d, proc
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=30)


def _get(url, headers=None):
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def test_health_metrics_and_auth(server):
    url, _, _ = server
    status, body = _get(url + "/health")  # no token needed
    assert status == 200 and json.loads(body)["source"] == "ok"
    assert _get(url + "/metrics")[0] == 401
    assert _get(url + "/metrics?token=wrong")[0] == 401
    status, body = _get(url + "/metrics", {"Authorization": f"Bearer {TOKEN}"})
    assert status == 200 and "frames_processed" in json.loads(body)
    assert _get(url + "/no-such-page?token=" + TOKEN)[0] == 404


def test_malformed_requests_get_4xx(server):
    import urllib.error
    import urllib.request

    url, _, _ = server
    for q in ("frames=abc", "frames=100000"):
        req = urllib.request.Request(f"{url}/background?token={TOKEN}&{q}", method="POST")
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=30)
        assert e.value.code == 400 and b"frames" in e.value.read()
    assert _get(f"{url}/background?token={TOKEN}")[0] == 405  # GET on a POST endpoint


def test_websocket_streams_results(server):
    import aiohttp

    url, _, _ = server

    async def receive(n):
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url.replace("http", "ws") + f"/ws?token={TOKEN}") as ws:
                return [json.loads((await ws.receive(timeout=60)).data) for _ in range(n)]

    msgs = asyncio.run(receive(3))
    frames = [m["frame"] for m in msgs]
    assert frames == sorted(frames) and len(set(frames)) == 3
    for m in msgs:
        assert {"frame", "timestamp", "left", "right", "timings"} <= set(m)
        assert m["left"]["found"] and len(m["left"]["shoulder_quat"]) == 4

    async def refused():
        async with aiohttp.ClientSession() as s:
            with pytest.raises(aiohttp.WSServerHandshakeError):
                await s.ws_connect(url.replace("http", "ws") + "/ws?token=wrong")

    asyncio.run(refused())


def test_a_client_that_stops_reading_is_dropped(server):
    import socket

    url, _, _ = server
    host, port = re.match(r"http://([\d.]+):(\d+)", url).groups()
    before = json.loads(_get(f"{url}/metrics?token={TOKEN}")[1])["clients_dropped"]
    raw = socket.create_connection((host, int(port)))
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    raw.sendall((f"GET /ws?token={TOKEN} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                 "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    try:
        deadline = time.time() + 120
        dropped = before
        while time.time() < deadline and dropped == before:
            time.sleep(1.0)
            dropped = json.loads(_get(f"{url}/metrics?token={TOKEN}")[1])["clients_dropped"]
        assert dropped > before  # never read: dropped, while the server goes on
        assert json.loads(_get(url + "/health")[1])["source"] == "ok"
    finally:
        raw.close()


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_page_in_headless_chromium_shows_the_overlay(server, tmp_path):
    import cv2

    url, _, _ = server
    shot = tmp_path / "page.png"
    subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tmp_path / 'profile'}", "--window-size=900,800", "--virtual-time-budget=8000",
                    f"--screenshot={shot}", f"{url}/?token={TOKEN}"], capture_output=True, timeout=120)
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[0] > 300
    b, g, r = (img[..., k].astype(int) for k in range(3))
    red = (r > 180) & (g < 110) & (b < 110)  # the left arm's drawn links
    green = (g > 180) & (r < 110) & (b < 110)  # the right arm's
    skin = (r > 150) & (g > 110) & (b > 80) & (r > b)  # the camera image itself
    assert red.sum() > 50 and green.sum() > 50 and skin.sum() > 500


def test_recordings_and_bvh_reimport(server):
    from bvh import Bvh

    url, d, proc = server
    try:
        proc.wait(timeout=300)  # stops after --max-frames and writes the BVH
    except subprocess.TimeoutExpired:
        proc.terminate()
        proc.wait(timeout=30)
    rows = [json.loads(line) for line in (d / "r.jsonl").read_text().splitlines()]
    assert len(rows) >= 100
    mocap = Bvh((d / "r.bvh").read_text())  # an independent reader
    assert mocap.nframes == len(rows)
    assert set(mocap.get_joints_names()) >= {"Waist", "LeftShoulder", "LeftElbow", "RightShoulder", "RightElbow"}
    worst = 0.0
    for i in range(0, len(rows), 7):
        for side, name in (("left", "Left"), ("right", "Right")):
            a = rows[i][side]
            if not a["found"]:
                continue
            zxy = np.radians(mocap.frame_joint_channels(i, f"{name}Shoulder", ["Zrotation", "Xrotation", "Yrotation"]))
            q = quat.from_matrix(matrix_zxy(zxy))
            d_ang = 2 * np.degrees(np.arccos(min(1.0, abs(float(np.dot(q, quat.canonical(a["shoulder_quat"])))))))
            elbow = -mocap.frame_joint_channel(i, f"{name}Elbow", "Xrotation")
            worst = max(worst, d_ang, abs(elbow - np.degrees(a["elbow_angle"])))
    assert worst < 1.0
    header = (d / "r.csv").read_text().splitlines()[0]
    assert header.startswith("frame,time,left_found")


def test_euler_round_trip():
    q = quat.canonical(np.random.default_rng(0).normal(size=(200, 4)))
    R = quat.to_matrix(q)
    np.testing.assert_allclose(matrix_zxy(euler_zxy(R)), R, atol=1e-9)


def test_one_euro_filter_smooths_and_follows():
    f = OneEuroFilter(min_cutoff=1.0, beta=0.05)
    rng = np.random.default_rng(0)
    t = np.arange(300) / 30.0
    noisy = 1.0 + rng.normal(0, 0.05, 300)
    out = np.array([f(np.array([v]), ti)[0] for v, ti in zip(noisy, t)])
    assert out[60:].std() < 0.5 * noisy[60:].std()
    f.reset()
    step = np.where(t < 5, 0.0, 1.0)
    out = np.array([f(np.array([v]), ti)[0] for v, ti in zip(step, t)])
    assert out[-1] == pytest.approx(1.0, abs=0.02)


class _Flaky:
    """A source that fails every few frames and returns empty frames in between."""

    opened = 0

    def __init__(self):
        _Flaky.opened += 1
        self.n = 0

    def isOpened(self):
        return True

    def read(self):
        self.n += 1
        if self.n % 5 == 0:
            raise OSError("cable pulled")
        if self.n % 7 == 0:
            return True, np.zeros((0, 0, 3), np.uint8)
        return True, np.full((4, 4, 3), self.n, np.uint8)

    def release(self):
        pass


def test_capture_recovers_from_a_failing_source_and_keeps_only_the_newest():
    cap = CaptureThread("flaky", opener=lambda spec, loop: _Flaky(), max_backoff=0.05).start()
    got = []
    end = time.time() + 3
    while time.time() < end and len(got) < 20:
        s = cap.latest(timeout=1.0)
        if s is not None:
            got.append(s.index)
    cap.stop()
    assert len(got) >= 20 and got == sorted(got)
    assert cap.reconnects >= 3 and _Flaky.opened >= 3


def test_slow_websocket_client_is_dropped():
    from armpose_gpu.serve import QUEUE_SIZE, ServerState, _Client

    class WS:
        closed = False

        async def close(self, **kw):
            self.closed = True

    async def scenario():
        state = ServerState(matcher_factory=None, capture=None)
        fast, slow = _Client(WS()), _Client(WS())
        state.clients |= {fast, slow}
        for i in range(QUEUE_SIZE + 3):
            state._broadcast(f"msg {i}")
            while not fast.empty():
                fast.get_nowait()  # the fast client keeps up
        await asyncio.sleep(0)
        return state, fast, slow

    state, fast, slow = asyncio.run(scenario())
    assert slow not in state.clients and slow.dropped and slow.ws.closed
    assert fast in state.clients and state.clients_dropped == 1


def test_matching_thread_survives_errors_and_recreates_a_lost_device(monkeypatch):
    import wgpu

    from armpose_gpu.serve import ServerState

    made = []

    class FakeMatcher:
        def __init__(self):
            made.append(self)
            self.calls = 0

        def set_background(self, bg):
            pass

        def match_frame(self, frame):
            self.calls += 1
            if len(made) == 1:
                raise wgpu.GPUError("device lost")  # the first matcher's device dies
            raise ValueError("frame is 1x1 but 640x480 was expected")

    class OneFrame:
        def __init__(self):
            self.n = 0

        def latest(self, timeout=0.5):
            from armpose_gpu.capture import FrameSlot

            self.n += 1
            if self.n > 3:
                state.stop.set()
                return None
            return FrameSlot(np.zeros((1, 1, 3), np.uint8), self.n, 0.0)

    resets = []
    monkeypatch.setattr("armpose_gpu.gpu.reset_gpu", lambda: resets.append(1))
    state = ServerState(matcher_factory=FakeMatcher, capture=OneFrame())
    state.background = np.zeros((1, 1, 3), np.uint8)
    state.run_matching()
    assert state.gpu_resets == 1 and resets == [1] and len(made) == 2
    assert state.errors == 3 and "640x480" in state.last_error


def test_server_survives_a_source_that_fails_every_few_seconds(gpu, tmp_path):
    """The whole server in-process with a source that dies every ~1.5 s: it reconnects and goes on."""
    import armpose_gpu as ap
    from armpose_gpu.capture import SyntheticSource
    from armpose_gpu.serve import ServerState, run_server

    synth = SyntheticSource(size=(320, 240), fps=15)

    class Dying:
        def __init__(self):
            self.n = 0

        def isOpened(self):
            return True

        def read(self):
            self.n += 1
            if self.n > 20:  # about 1.5 s of frames, then the cable is pulled
                raise OSError("camera disconnected")
            return synth.read()

        def release(self):
            pass

    capture = CaptureThread("dying", opener=lambda spec, loop: Dying(), max_backoff=0.5)
    state = ServerState(matcher_factory=lambda: ap.Matcher(synth.camera, synth.body, refine=False, cache_dir=tmp_path),
                        capture=capture, max_frames=60)
    state.matcher = state.matcher_factory()
    state.set_background(synth.background)
    ports = []
    t = threading.Thread(target=run_server, args=(state,), kwargs={"port": 0, "ready": ports.append}, daemon=True)
    t.start()
    health = []
    deadline = time.time() + 120
    while t.is_alive() and time.time() < deadline:
        if ports:
            try:
                health.append(json.loads(_get(f"http://127.0.0.1:{ports[0]}/health")[1]))
            except OSError:
                pass
        time.sleep(0.3)
    t.join(timeout=30)
    assert state.frames_processed >= 60  # it kept matching across the failures
    assert capture.reconnects >= 2
    assert any(h["status"] == "degraded" for h in health) and any(h["status"] == "ok" for h in health)
