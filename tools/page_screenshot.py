#!/usr/bin/env python3
"""docs/images/live_page.jpg: the live page of `armpose-gpu serve --source synthetic`, after it has
streamed long enough to fill its plots and made a short recording, in headless Chromium
(tools/cdp.py).

    python tools/page_screenshot.py [-o docs/images/live_page.jpg] [--seconds 12] [--size 1400x1250]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_page import start_server  # noqa: E402
from cdp import Browser  # noqa: E402


async def _shoot(url: str, out: Path, seconds: float, size, workdir: Path) -> None:
    async with Browser(workdir / "chromium", size=size) as browser:
        page = await browser.open(url + "/")
        await page.wait_for("window.armposeCounts && window.armposeCounts.redraws > 3", timeout=120)
        # a short recording made and stopped: its download links shown
        await page.eval("document.getElementById('recbtn').click(); true")
        await asyncio.sleep(max(1.0, seconds - 3.0))
        await page.eval("document.getElementById('recbtn').click(); true")
        await page.wait_for("document.querySelectorAll('#recfiles a').length > 0", timeout=60)
        await asyncio.sleep(2.0)
        await page.screenshot(out)


def main(argv=None) -> int:
    ap_ = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap_.add_argument("-o", "--output", type=Path, default=Path("docs/images/live_page.jpg"))
    ap_.add_argument("--seconds", type=float, default=12.0)
    ap_.add_argument("--size", default="1400x1250")
    args = ap_.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    workdir = Path(tempfile.mkdtemp(prefix="page-shot-"))
    proc, url = start_server(workdir)
    try:
        time.sleep(3.0)
        asyncio.run(_shoot(url, args.output, args.seconds, (w, h), workdir))
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
