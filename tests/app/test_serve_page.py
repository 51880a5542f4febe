"""The live page's server side: its files, the switches it sets, the angles it plots (issue 22)."""

import asyncio
import json
from types import SimpleNamespace

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.serve import PAGE, STATIC, ServerState, _angles_deg, make_app, views_page
from armpose_gpu.app.smoothing import PoseFilter


class FakeMatcher:
    def __init__(self):
        self.track = True
        self.resets = 0

    def reset_tracking(self):
        self.resets += 1


def test_settings_switch_smoothing_and_tracking_and_refuse_bad_values():
    state = ServerState(matcher_factory=None, capture=None)
    state.matcher = FakeMatcher()
    assert state.settings() == {"smoothing": False, "smooth_cutoff": 1.0, "smooth_beta": 0.05, "track": True}
    got = state.apply_settings({"smoothing": True, "smooth_cutoff": 0.5})
    assert got["smoothing"] and got["smooth_cutoff"] == 0.5
    assert isinstance(state.pose_filter, PoseFilter) and state.pose_filter.options["min_cutoff"] == 0.5
    got = state.apply_settings({"track": "off"})  # as a query parameter gives it
    assert got["track"] is False and state.matcher.track is False and state.matcher.resets == 1
    # a new matcher (a GPU reset, a fitted body) keeps the switch
    state.matcher = FakeMatcher()
    state.matcher_factory = FakeMatcher
    state._ensure_matcher()
    assert state.matcher.track is False
    for bad, word in (
        ({"smoothness": 1}, "unknown setting"),
        ({"smooth_cutoff": "fast"}, "smooth_cutoff must be a number"),
        ({"smooth_cutoff": float("nan")}, "smooth_cutoff must be in"),
        ({"smooth_cutoff": 100}, "smooth_cutoff must be in"),
        ({"track": "maybe"}, "track must be true or false"),
    ):
        before = state.settings()
        with pytest.raises(ValueError, match=word):
            state.apply_settings(bad)
        assert state.settings() == before  # nothing changed
    state.apply_settings({"smoothing": False})
    assert state.pose_filter is None


def test_the_angles_the_page_plots():
    pose = ap.Pose.rest().to_array().copy()
    arms = [
        SimpleNamespace(side="left", found=True, elbow_angle=np.radians(90.0)),
        SimpleNamespace(side="right", found=False, elbow_angle=None),
    ]
    row = pose.copy()
    row[4:8] = np.nan
    result = SimpleNamespace(arms=arms, pose_array=lambda: row)
    got = _angles_deg(result)
    assert got["right"] is None
    assert got["left"]["flexion"] == pytest.approx(90.0) and got["left"]["elevation"] == pytest.approx(0.0)
    assert got["left"]["azimuth"] is None  # a hanging arm has no azimuth
    json.dumps(got)  # plain JSON


def test_page_and_its_files_need_no_token_and_the_rest_does():
    from aiohttp.test_utils import TestClient, TestServer

    state = ServerState(matcher_factory=None, capture=SimpleNamespace(views=1), token="t0k")

    async def run():
        async with TestClient(TestServer(make_app(state))) as client:
            r = await client.get("/")
            assert r.status == 200 and "const VIEWS = 1" in await r.text()
            for name in STATIC:
                r = await client.get("/static/" + name)
                assert r.status == 200 and len(await r.read()) > 100, name
            assert (await client.get("/static/../serve.py")).status in (401, 404)  # never the file
            assert (await client.get("/static/nope.js")).status == 404
            assert (await client.get("/settings")).status == 401
            auth = {"Authorization": "Bearer t0k"}
            r = await client.get("/settings", headers=auth)
            assert r.status == 200 and (await r.json())["smoothing"] is False
            r = await client.post("/settings", data="not json", headers=auth)
            assert r.status == 400 and "JSON" in (await r.json())["error"]
            r = await client.post("/settings", json={"smoothing": True}, headers=auth)
            assert r.status == 200 and (await r.json())["smoothing"] is True
            r = await client.get("/scene", headers=auth)
            assert r.status == 503  # no matcher yet

    asyncio.run(run())


def test_the_page_loads_nothing_from_elsewhere():
    for page in (PAGE, views_page(3)):
        assert "http://" not in page and "https://" not in page and "//cdn" not in page
        for src in ("/static/uPlot.iife.min.js", "/static/three.min.js", "/static/page.js", "/static/page.css"):
            assert src in page
    assert "const VIEWS = 3" in views_page(3)


def test_page_like_clients_get_the_stream_and_ask_for_what_the_page_asks_for():
    """tools/page_clients.py (the page benchmark's viewers): every message, the page's requests."""
    import sys
    from pathlib import Path

    from aiohttp import web
    from aiohttp.test_utils import TestServer

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
    import page_clients

    state = ServerState(matcher_factory=None, capture=SimpleNamespace(views=1, state="ok", error=None), token="t0k")
    seen = []

    @web.middleware
    async def log(request, handler):
        seen.append(request.path)
        return await handler(request)

    async def run():
        app = make_app(state)
        app.middlewares.append(log)
        server = TestServer(app)
        await server.start_server()
        state.loop = asyncio.get_running_loop()

        async def produce():
            for i in range(100):
                state._broadcast(json.dumps({"frame": i}))
                await asyncio.sleep(0.02)

        try:
            url = str(server.make_url("")).rstrip("/")
            got, _ = await asyncio.gather(page_clients.run(url, 3, 1.5, token="t0k"), produce())
        finally:
            await server.close()
        return got

    got = asyncio.run(run())
    assert len(got) == 3 and all(c["messages_per_s"] > 10 and c["closed"] is None for c in got)
    for path in ("/ws", "/overlay.jpg", "/health", "/metrics", "/recording", "/fit-body", "/settings", "/scene"):
        assert path in seen, path
