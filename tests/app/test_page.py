"""The live page end to end: a real `armpose-gpu serve` process, headless Chromium over CDP (issue 22)."""

import asyncio
import json
import sys
from pathlib import Path

import pytest
from test_serve import TOKEN, _get, spawned_server

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from cdp import Browser, have_chromium  # noqa: E402

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not installed"),
]


@pytest.fixture(scope="module")
def page_server(tmp_path_factory, gpu):
    """A server of its own: the page's background button replaces the synthetic scene's background."""
    d = tmp_path_factory.mktemp("page")
    cmd = [sys.executable, "-m", "armpose_gpu.app.cli", "serve", "--source", "synthetic", "--port", "0"]
    cmd += ["--token", TOKEN, "--width", "320", "--no-refine", "--record-dir", str(d / "recordings")]
    yield from spawned_server(cmd, d, startup_s=600)


# pixels of a plot's canvas drawn in the left (red) and the right (green) arm's colour
_PLOT_PIXELS = """
(() => {
  const out = {};
  for (const c of document.querySelectorAll('.plot canvas')) {
    const id = c.closest('.plot').id, d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let red = 0, green = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i] > 180 && d[i + 1] < 120 && d[i + 2] < 120) red++;
      if (d[i + 1] > 180 && d[i] < 120 && d[i + 2] < 120) green++;
    }
    out[id] = [red, green];
  }
  return out;
})()
"""


# the 3D view's WebGL canvas copied into a 2D one: pixels of the left arm's colour, and any lit pixel
_VIEW3D_PIXELS = """
(() => {
  const c = document.querySelector('#view3d canvas');
  if (!c) return null;
  const t = document.createElement('canvas');
  t.width = c.width; t.height = c.height;
  const g = t.getContext('2d');
  g.drawImage(c, 0, 0);
  const d = g.getImageData(0, 0, t.width, t.height).data;
  let red = 0, lit = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] > 150 && d[i + 1] < 110 && d[i + 2] < 110) red++;
    if (d[i] + d[i + 1] + d[i + 2] > 90) lit++;
  }
  return red > 30 && lit > 300 ? [red, lit] : null;
})()
"""


def test_page_asks_for_the_token_then_streams_plots_and_controls(page_server, tmp_path):
    url, d, _ = page_server
    asyncio.run(_drive(url, tmp_path))
    # the recording the page made: its folder on the server, every format it ticked
    (folder,) = (d / "recordings").iterdir()
    assert sorted(p.name for p in folder.iterdir()) == ["angles.csv", "motion.bvh", "overlay.mp4", "poses.jsonl"]
    assert len((folder / "poses.jsonl").read_text().splitlines()) >= 3
    # the switch the page set is the server's now
    status, body = _get(f"{url}/settings?token={TOKEN}")
    assert status == 200 and json.loads(body)["smoothing"] is True


async def _drive(url, tmp_path):
    async with Browser(tmp_path) as browser:
        page = await browser.open(url + "/")  # no token in the address
        # the token prompt, not a raw 401
        await page.wait_for("!document.getElementById('tokenform').hidden", what="the token prompt")
        await page.wait_for(
            "document.getElementById('notice').textContent.includes('token')", what="the notice asking for it"
        )
        await page.eval(
            "document.getElementById('tokeninput').value = 'wrong'; "
            "document.getElementById('tokenform').requestSubmit(); true"
        )
        await page.wait_for(
            "document.getElementById('tokenerror').textContent.includes('refused')", what="a wrong token refused"
        )
        await page.eval(
            f"document.getElementById('tokeninput').value = {json.dumps(TOKEN)}; "
            "document.getElementById('tokenform').requestSubmit(); true"
        )
        # the stream: the overlay, the status bar, both arms' curves in every plot
        await page.wait_for("!document.getElementById('view0').hidden", what="the overlay image")
        await page.wait_for("document.getElementById('stats').textContent.includes('results/s')", what="the status bar")
        pixels = await page.wait_for(
            f"(() => {{ const p = {_PLOT_PIXELS}; const v = Object.values(p);"
            " return v.length === 4 && v.every(([r, g]) => r > 20 && g > 20) ? p : null; })()",
            what="the four plots drawing both arms",
        )
        assert set(pixels) == {"plot-flexion", "plot-elevation", "plot-azimuth", "plot-twist"}
        # the 3D view: the torso, the camera and the left arm drawn
        await page.wait_for(_VIEW3D_PIXELS, what="the 3D view drawing the arms")
        assert await page.eval("sessionStorage.getItem('armpose-gpu-token')") == TOKEN
        # controls: smoothing on (POST /settings), the background after the countdown
        await page.eval("const s = document.getElementById('smooth'); s.checked = true; s.onchange(); true")
        await page.eval("document.getElementById('bgbtn').click(); true")
        state = await page.wait_for(
            "(() => { const t = document.getElementById('bgstate').textContent;"
            " return t.startsWith('background set') || t.startsWith('not set') ? t : null; })()",
            timeout=90,
            what="the background captured",
        )
        assert state.startswith("background set"), state
        # recording: every format ticked, a few results, stopped: the links download the files
        await page.eval("document.querySelector('.recfmt[value=video]').checked = true; true")
        await page.eval("document.getElementById('recbtn').click(); true")
        await page.wait_for(
            "(() => { const m = document.getElementById('recstate').textContent.match(/(\\d+) frames/);"
            " return m && Number(m[1]) >= 3; })()",
            timeout=60,
            what="the recording counting frames",
        )
        await page.eval("document.getElementById('recbtn').click(); true")
        links = await page.wait_for(
            "(() => { const a = [...document.querySelectorAll('#recfiles a')];"
            " return a.length === 4 ? a.map((x) => x.getAttribute('href')) : null; })()",
            timeout=60,
            what="the recording's download links",
        )
        jsonl = [u for u in links if u.split("?")[0].endswith("poses.jsonl")][0]
        lines = await page.eval(f"fetch({json.dumps(jsonl)}).then((r) => r.text()).then((t) => t.split('\\n').length)")
        assert lines >= 3
        await page.screenshot(tmp_path / "page.png")
    host = url.split("//", 1)[1]
    outside = [u for u in browser.requests if host not in u and not u.startswith(("about:", "data:"))]
    assert browser.requests and not outside, outside
