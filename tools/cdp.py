"""Headless Chromium driven over the DevTools protocol (CDP): the live page's end-to-end test
(tests/app/test_page.py), its screenshot and its benchmark (tools/bench_page.py).

Only what they need: open a page, evaluate JavaScript in it, and log every request the page
makes (to show that none leaves the server). aiohttp's WebSocket client speaks the protocol.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import subprocess
import time

__all__ = ["Browser", "have_chromium"]


def have_chromium() -> bool:
    return shutil.which("chromium") is not None


class Browser:
    """``async with Browser(tmp_path) as b: page = await b.open(url)``; ``await page.eval(js)``."""

    def __init__(self, tmp_path, *, size=(1280, 900), nice: int = 0) -> None:
        self.tmp = tmp_path
        self.size = size
        self.nice = nice  # run Chromium, all its processes, at this priority
        self.proc = None
        self.session = None
        self.ws = None
        self._id = 0
        self._pending: dict[int, asyncio.Future] = {}
        self.requests: list[str] = []  # every URL a page asked for
        self._reader = None

    async def __aenter__(self) -> Browser:
        import aiohttp

        env = {
            **os.environ,
            "HOME": str(self.tmp / "home"),
            "XDG_CONFIG_HOME": str(self.tmp / "config"),
            "XDG_CACHE_HOME": str(self.tmp / "cache"),
        }
        self.proc = subprocess.Popen(
            (["nice", "-n", str(self.nice)] if self.nice else [])
            + [
                "chromium",
                "--headless",
                "--no-sandbox",
                # WebGL on the CPU (the page's 3D view): SwiftShader through ANGLE
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                # ...but the page composited by Chromium's software compositor: through SwiftShader's GL
                # every frame of the live page cost ~130 ms of CPU (9 frames/s on 1.3 cores); this way
                # 20 ms (60 frames/s, every result redrawn, on 0.6 cores)
                "--disable-gpu-compositing",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                # every page drawn as if in front: no throttled timers or frames for the ones behind
                "--disable-background-timer-throttling",
                "--disable-renderer-backgrounding",
                "--disable-backgrounding-occluded-windows",
                f"--user-data-dir={self.tmp / 'profile'}",
                f"--window-size={self.size[0]},{self.size[1]}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        url = None
        end = time.monotonic() + 60
        while url is None and time.monotonic() < end:
            line = await asyncio.get_running_loop().run_in_executor(None, self.proc.stderr.readline)
            if not line and self.proc.poll() is not None:
                break
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            url = m.group(1) if m else None
        if url is None:
            raise RuntimeError("chromium did not start its DevTools endpoint")
        self.session = aiohttp.ClientSession()
        self.ws = await self.session.ws_connect(url, max_msg_size=0)
        self._reader = asyncio.ensure_future(self._read())
        return self

    async def __aexit__(self, *exc) -> None:
        if self._reader is not None:
            self._reader.cancel()
        if self.ws is not None:
            await self.ws.close()
        if self.session is not None:
            await self.session.close()
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()

    async def _read(self) -> None:
        async for msg in self.ws:
            data = json.loads(msg.data)
            if "id" in data and data["id"] in self._pending:
                self._pending.pop(data["id"]).set_result(data)
            elif data.get("method") == "Network.requestWillBeSent":
                self.requests.append(data["params"]["request"]["url"])
            elif data.get("method") == "Network.webSocketCreated":
                self.requests.append(data["params"]["url"])

    async def send(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._id += 1
        fut = asyncio.get_running_loop().create_future()
        self._pending[self._id] = fut
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        await self.ws.send_str(json.dumps(msg))
        data = await asyncio.wait_for(fut, 60)
        if "error" in data:
            raise RuntimeError(f"{method}: {data['error']}")
        return data.get("result", {})

    async def open(self, url: str) -> Page:
        # a window of its own: every page in front (a tab behind another gets no animation frames)
        target = await self.send("Target.createTarget", {"url": "about:blank", "newWindow": True})
        attached = await self.send("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True})
        page = Page(self, attached["sessionId"])
        await page.send("Network.enable")
        await page.send("Runtime.enable")
        await page.send("Page.navigate", {"url": url})
        return page


class Page:
    def __init__(self, browser: Browser, session: str) -> None:
        self.browser = browser
        self.session = session

    async def send(self, method: str, params: dict | None = None) -> dict:
        return await self.browser.send(method, params, self.session)

    async def eval(self, expression: str):
        """The value of a JavaScript expression (awaited if it is a promise)."""
        got = await self.send(
            "Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True}
        )
        if "exceptionDetails" in got:
            raise RuntimeError(f"{expression}: {got['exceptionDetails']}")
        return got["result"].get("value")

    async def wait_for(self, expression: str, timeout: float = 60.0, what: str = ""):
        """Poll ``expression`` until it is truthy; its value, or AssertionError after ``timeout`` s."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                value = await self.eval(expression)
            except RuntimeError:
                value = None
            if value:
                return value
            await asyncio.sleep(0.25)
        raise AssertionError(f"not within {timeout:.0f} s: {what or expression}")

    async def screenshot(self, path) -> None:
        import base64

        jpeg = str(path).lower().endswith((".jpg", ".jpeg"))
        params = {"format": "jpeg", "quality": 85} if jpeg else {"format": "png"}
        got = await self.send("Page.captureScreenshot", params)
        path.write_bytes(base64.b64decode(got["data"]))
