"""armpose-gpu serve end to end against a real server process on loopback, and its parts."""

import asyncio
import hashlib
import json
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from armpose_gpu.app.capture import CaptureThread
from armpose_gpu.app.exports import euler_zxy, matrix_zxy
from armpose_gpu.app.smoothing import OneEuroFilter
from armpose_gpu.model import quaternion as quat

TOKEN = "s3cret"
# Every wait below is on a condition with a generous deadline, never a fixed sleep: on a loaded
# 2-core machine the server may match only a frame or two a second, and that must still pass.
DEADLINE = 300.0
# Per-client limits for the server under test: a client that stops reading fills the 4 KiB kernel
# buffers within a few results and is dropped at the first byte the kernel does not take, however
# slowly the matcher runs (the defaults, 8 results and 256 KiB, would take minutes at a frame a second).
SERVER_ENV = {"ARMPOSE_GPU_WS_SNDBUF": "4096", "ARMPOSE_GPU_WS_MAX_PENDING": "1", "ARMPOSE_GPU_WS_QUEUE": "4"}


def wait_for(condition, what: str, timeout: float = DEADLINE, every: float = 0.2):
    """Poll ``condition()`` until it returns something truthy (returned); fail after ``timeout`` s."""
    end = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > end:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(every)


def spawned_server(cmd: list, d, *, startup_s: float):
    """Run ``armpose-gpu serve`` (``cmd``) in its own process, wait up to ``startup_s`` for its
    "serving http://..." line and yield (base url, folder ``d``, process); stop it afterwards."""
    # a file, not a pipe nobody reads: progress bars cannot fill it and block the server
    err = open(d / "stderr.txt", "w")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True, env={**os.environ, **SERVER_ENV})
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()
    url = None
    end = time.monotonic() + startup_s
    while url is None and time.monotonic() < end and proc.poll() is None:
        try:
            m = re.search(r"serving (http://127\.0\.0\.1:\d+)/", lines.get(timeout=1.0))
        except queue.Empty:
            continue
        url = m.group(1) if m else None
    if url is None:
        proc.kill()
        proc.wait(timeout=30)
        err.close()
        pytest.fail(f"the server did not start: {(d / 'stderr.txt').read_text()[-2000:]}")
    yield url, d, proc
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=60)
    err.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory, gpu):
    """`armpose-gpu serve --source synthetic` in its own process; yields (base url, folder, process).

    It runs until test_recordings_and_bvh_reimport stops it with SIGINT (Ctrl-C), or the module ends.
    """
    d = tmp_path_factory.mktemp("serve")
    cmd = [
        sys.executable,
        "-m",
        "armpose_gpu.app.cli",
        "serve",
        "--source",
        "synthetic",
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
        "--record-bvh",
        str(d / "r.bvh"),
        "--record-csv",
        str(d / "r.csv"),
    ]
    # the first start renders the synthetic loop and builds the library
    yield from spawned_server(cmd, d, startup_s=600)


def _get(url, headers=None):
    import urllib.error
    import urllib.request

    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _metrics(url):
    return json.loads(_get(f"{url}/metrics?token={TOKEN}")[1])


@pytest.mark.slow
def test_health_metrics_and_auth(server):
    url, _, _ = server
    status, body = _get(url + "/health")  # no token needed
    assert status == 200 and json.loads(body)["source"] == "ok"
    assert _get(url + "/metrics")[0] == 401
    assert _get(url + "/metrics?token=wrong")[0] == 401
    status, body = _get(url + "/metrics", {"Authorization": f"Bearer {TOKEN}"})
    assert status == 200 and "frames_processed" in json.loads(body)
    assert _get(url + "/no-such-page?token=" + TOKEN)[0] == 404


@pytest.mark.slow
def test_bearer_scheme_is_case_insensitive(server):
    url, _, _ = server
    for header in (f"bearer {TOKEN}", f"BEARER {TOKEN}", f"BeArEr   {TOKEN} "):  # RFC 7235: any case, 1+ spaces
        assert _get(url + "/metrics", {"Authorization": header})[0] == 200, header
    for header in (f"Basic {TOKEN}", "bearer wrong", f"bearer{TOKEN}", "bearer", f"{TOKEN}"):
        assert _get(url + "/metrics", {"Authorization": header})[0] == 401, header


def test_token_check_in_every_form():
    from types import SimpleNamespace

    from armpose_gpu.app.serve import ServerState, _authorised

    state = ServerState(matcher_factory=None, capture=None, token=TOKEN)

    def ok(query=None, header=None):
        return _authorised(
            state, SimpleNamespace(query=query or {}, headers={"Authorization": header} if header else {})
        )

    assert ok(query={"token": TOKEN}) and not ok(query={"token": "wrong"}) and not ok()
    for header in (f"Bearer {TOKEN}", f"bearer {TOKEN}", f"BEARER {TOKEN}", f"  bEaReR \t {TOKEN}  "):
        assert ok(header=header), header  # RFC 7235: the scheme is case-insensitive
    for header in (f"Basic {TOKEN}", f"Bearer {TOKEN}x", f"Bearer{TOKEN}", "Bearer", TOKEN, f"Bearer {TOKEN[:-1]}"):
        assert not ok(header=header), header
    assert _authorised(
        ServerState(matcher_factory=None, capture=None), SimpleNamespace(query={}, headers={})
    )  # no token set


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_a_client_that_stops_reading_is_dropped(server):
    url, _, _ = server
    host, port = re.match(r"http://([\d.]+):(\d+)", url).groups()
    before = _metrics(url)["clients_dropped"]
    raw = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connecting: the window it offers stays small
    raw.settimeout(60)
    raw.connect((host, int(port)))
    raw.sendall(
        (
            f"GET /ws?token={TOKEN} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    try:
        # it never reads: after the ~16 KiB of kernel buffers on both ends hold a dozen results, the next byte
        # the kernel does not take drops it (SERVER_ENV); counted in results, not seconds
        wait_for(lambda: _metrics(url)["clients_dropped"] > before, "the server to drop the client that never reads")
        assert json.loads(_get(url + "/health")[1])["source"] == "ok"  # and the server goes on
        n = _metrics(url)["frames_processed"]
        wait_for(lambda: _metrics(url)["frames_processed"] > n, "a result after the drop")
    finally:
        raw.close()


def chromium_home(tmp_path) -> dict:
    """Chromium's home and XDG folders under ``tmp_path``: --user-data-dir alone leaves its crash-report
    database (``~/.config/chromium/Crash Reports``) in the user's home."""
    return {
        "HOME": str(tmp_path / "home"),
        "XDG_CONFIG_HOME": str(tmp_path / "config"),
        "XDG_CACHE_HOME": str(tmp_path / "cache"),
    }


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_page_in_headless_chromium_shows_the_overlay(server, tmp_path):
    import cv2

    url, _, _ = server
    shot = tmp_path / "page.png"
    subprocess.run(
        [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=900,800",
            "--virtual-time-budget=8000",
            f"--screenshot={shot}",
            f"{url}/?token={TOKEN}",
        ],
        capture_output=True,
        timeout=DEADLINE,
        env={**os.environ, **chromium_home(tmp_path)},
    )
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[0] > 300
    b, g, r = (img[..., k].astype(int) for k in range(3))
    red = (r > 180) & (g < 110) & (b < 110)  # the left arm's drawn links
    green = (g > 180) & (r < 110) & (b < 110)  # the right arm's
    skin = (r > 150) & (g > 110) & (b > 80) & (r > b)  # the camera image itself
    assert red.sum() > 50 and green.sum() > 50 and skin.sum() > 500


@pytest.mark.slow
def test_recordings_and_bvh_reimport(server):
    from bvh import Bvh

    url, d, proc = server
    wait_for(lambda: _metrics(url)["frames_processed"] >= 100, "100 recorded results")
    proc.send_signal(signal.SIGINT)  # Ctrl-C: the server stops, closes the recordings and writes the BVH
    assert proc.wait(timeout=DEADLINE) == 0
    rows = [json.loads(line) for line in (d / "r.jsonl").read_text().splitlines()]
    assert len(rows) >= 100
    assert f"recorded {len(rows)} frames" in (d / "stderr.txt").read_text()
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
    end = time.monotonic() + 60  # ends at 20 frames (a fraction of a second unless the machine is loaded)
    while time.monotonic() < end and len(got) < 20:
        s = cap.latest(timeout=1.0)
        if s is not None:
            got.append(s.index)
    cap.stop()
    assert len(got) >= 20 and got == sorted(got)
    assert cap.reconnects >= 3 and _Flaky.opened >= 3


def test_slow_websocket_client_is_dropped():
    from armpose_gpu.app.serve import QUEUE_SIZE, ServerState, _Client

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

    from armpose_gpu.app.serve import ServerState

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
            from armpose_gpu.app.capture import FrameSlot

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


@pytest.mark.slow
def test_server_survives_a_source_that_fails_every_few_seconds(gpu, tmp_path):
    """The whole server in-process with a source that dies every 20 frames and stays away ~1 s: it reconnects and
    goes on.
    """
    import armpose_gpu as ap
    from armpose_gpu.app.capture import SyntheticSource
    from armpose_gpu.app.serve import ServerState, run_server

    synth = SyntheticSource(size=(320, 240), fps=15, cache_dir=tmp_path)
    outage = {"opens_to_refuse": 0}

    class Dying:
        def __init__(self):
            self.n = 0

        def isOpened(self):
            return True

        def read(self):
            self.n += 1
            if self.n > 20:  # about 1.5 s of frames, then the cable is pulled...
                outage["opens_to_refuse"] = 2  # ...and the next two reopenings fail: degraded for 0.25 + 0.5 + 0.5 s
                raise OSError("camera disconnected")
            return synth.read()

        def release(self):
            pass

    def opener(spec, loop):
        if outage["opens_to_refuse"] > 0:
            outage["opens_to_refuse"] -= 1
            raise OSError("no camera at /dev/video0")
        return Dying()

    capture = CaptureThread("dying", opener=opener, max_backoff=0.5)
    state = ServerState(
        matcher_factory=lambda: ap.Matcher(synth.camera, synth.body, refine=False, cache_dir=tmp_path), capture=capture
    )
    state.matcher = state.matcher_factory()
    state.set_background(synth.background)
    ports = []
    t = threading.Thread(target=run_server, args=(state,), kwargs={"port": 0, "ready": ports.append}, daemon=True)
    t.start()
    wait_for(lambda: ports, "the server to listen")
    seen = set()

    def enough():
        try:
            seen.add(json.loads(_get(f"http://127.0.0.1:{ports[0]}/health")[1])["status"])
        except OSError:
            pass
        return state.frames_processed >= 60 and capture.reconnects >= 2 and {"ok", "degraded"} <= seen

    try:
        wait_for(enough, "60 results across the source's failures, /health saying degraded and ok", every=0.1)
        state.max_frames = state.frames_processed + 1  # the next result stops the server, as --max-frames does
        t.join(timeout=DEADLINE)
        assert not t.is_alive(), "max_frames did not stop the server"
    finally:
        if t.is_alive():
            state.stop.set()
            state.loop.call_soon_threadsafe(state.loop.stop)
            t.join(timeout=60)
    assert state.frames_processed >= 60 and capture.reconnects >= 2  # it kept matching across the failures


def test_a_client_whose_unsent_bytes_pile_up_is_dropped():
    from armpose_gpu.app.serve import ServerState, _Client

    class WS:
        closed = False

        async def close(self, **kw):
            self.closed = True

    class Transport:
        def __init__(self, pending):
            self.pending = pending

        def is_closing(self):
            return False

        def get_write_buffer_size(self):
            return self.pending

    async def scenario():
        state = ServerState(matcher_factory=None, capture=None)
        ok = _Client(WS(), maxsize=8, transport=Transport(100), max_pending=1000)
        stuck = _Client(WS(), maxsize=8, transport=Transport(5000), max_pending=1000)
        state.clients |= {ok, stuck}
        state._broadcast("msg")  # the stuck one's queue is far from full, its socket is not
        await asyncio.sleep(0)
        return state, ok, stuck

    state, ok, stuck = asyncio.run(scenario())
    assert stuck.dropped and stuck.ws.closed and stuck not in state.clients
    assert ok in state.clients and ok.qsize() == 1 and state.clients_dropped == 1


@pytest.mark.parametrize("value", ["abc", "0", "-3"])
def test_a_bad_client_limit_in_the_environment_is_one_clear_error(monkeypatch, value):
    from armpose_gpu.app.serve import ServerState

    monkeypatch.setenv("ARMPOSE_GPU_WS_QUEUE", value)
    with pytest.raises(ValueError, match=r"\$ARMPOSE_GPU_WS_QUEUE must be .*unset it for the default 8"):
        ServerState(matcher_factory=None, capture=None)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_serve_on_a_taken_port_fails_at_once_and_changes_nothing(tmp_path, monkeypatch, capsys):
    """Issue 21: the port is bound before the matcher is built or a recording is opened (even with --force)."""
    import armpose_gpu.app.capture
    import armpose_gpu.matching.matcher
    from armpose_gpu.app.cli import main

    def must_not_run(*a, **k):
        raise AssertionError("built something before binding the port")

    monkeypatch.setattr(armpose_gpu.matching.matcher, "Matcher", must_not_run)
    monkeypatch.setattr(armpose_gpu.app.capture, "SyntheticSource", must_not_run)
    rec = tmp_path / "old.jsonl"
    rec.write_text('{"frame": 0}\n' * 50)
    before = _sha(rec), rec.stat().st_mtime_ns
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen(1)
    port = holder.getsockname()[1]
    try:
        rc = main(
            [
                "serve",
                "--source",
                "synthetic",
                "--port",
                str(port),
                "--record-jsonl",
                str(rec),
                "--force",
                "--cache-dir",
                str(tmp_path / "cache"),
            ]
        )
    finally:
        holder.close()
    out = capsys.readouterr()
    assert rc == 2
    lines = out.err.strip().splitlines()
    assert lines == [
        f"armpose-gpu: error: port {port} on 127.0.0.1 is in use; choose another --port (0 picks a free one)"
    ]
    assert "Traceback" not in out.err + out.out
    assert (_sha(rec), rec.stat().st_mtime_ns) == before  # the recording given with --force is untouched
    assert not (tmp_path / "cache").exists()  # nothing rendered or built
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.jsonl"]


def test_serve_on_a_host_that_does_not_resolve_is_one_clear_error(tmp_path, capsys):
    from armpose_gpu.app.cli import main

    assert (
        main(
            ["serve", "--source", "synthetic", "--host", "no-such-host.invalid", "--cache-dir", str(tmp_path / "cache")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("armpose-gpu: error: --host 'no-such-host.invalid' is not an address of this machine")
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "cache").exists()


def test_the_synthetic_loop_is_rendered_once_and_then_played(tmp_path):
    from armpose_gpu.app.capture import SyntheticSource
    from armpose_gpu.eval.scene import SceneRenderer

    first = SyntheticSource(size=(128, 96), fps=1000, cache_dir=tmp_path, n_frames=12)
    assert first.rendered and first.cache_path.parent == tmp_path and first.cache_path.name.startswith("synthetic-")
    assert [p.name for p in tmp_path.iterdir()] == [first.cache_path.name]  # written under a temporary name, renamed
    again = SyntheticSource(size=(128, 96), fps=1000, cache_dir=tmp_path, n_frames=12)
    assert not again.rendered and again.cache_path == first.cache_path
    # the cached loop holds exactly what the renderer makes, frames and truth
    scene = SceneRenderer(again.camera, again.body, noise_sigma=2.0, seed=0)
    np.testing.assert_array_equal(again.background, scene.background)
    for i in range(3):
        want = scene.render(again.poses[i], index=i)
        ok, frame = again.read()
        assert ok and frame.shape == (96, 128, 3)
        np.testing.assert_array_equal(frame, want.frame)
        np.testing.assert_array_equal(again.truth.labels, want.labels)
        np.testing.assert_allclose(again.truth.joints2d, want.joints2d)
        assert again.truth.index == i
    frame[:] = 0  # a consumer that draws on its frame does not change the loop
    assert again.loop["frames"][2].any()
    for _ in range(len(again) - 3):
        again.read()
    ok, frame = again.read()  # the loop starts over
    np.testing.assert_array_equal(frame, again.loop["frames"][0])
    assert again.truth.index == len(again)
    # what changes the frames changes the key: another seed, another size, other poses
    assert SyntheticSource(size=(128, 96), cache_dir=tmp_path, n_frames=11).cache_path != first.cache_path
    assert SyntheticSource(size=(128, 96), seed=1, cache_dir=tmp_path, n_frames=12).cache_path != first.cache_path
    assert SyntheticSource(size=(160, 96), cache_dir=tmp_path, n_frames=12).cache_path != first.cache_path
    # a damaged file is rendered again, and replaced
    first.cache_path.write_bytes(b"not a zip")
    fixed = SyntheticSource(size=(128, 96), cache_dir=tmp_path, n_frames=12)
    assert fixed.rendered
    np.testing.assert_array_equal(fixed.loop["frames"], first.loop["frames"])
    assert not SyntheticSource(size=(128, 96), cache_dir=tmp_path, n_frames=12).rendered
