#!/usr/bin/env python3
"""The live page under load: N pages open on one server; how often each updates, and what it costs
the matcher.

    python tools/bench_page.py [--pages 20] [--seconds 20] [--nice 19] [--json out.json]

Starts ``armpose-gpu serve --source synthetic`` (refinement and tracking on) in its own process, then,
in one run:

1. the matcher's rate with no page open (frames processed per second, from /metrics), ``--seconds``;
2. ``--pages`` pages open in one headless Chromium (tools/cdp.py): each page's updates per second
   (results taken and plots redrawn: ``window.armposeCounts``) and the matcher's rate, over the same
   ``--seconds``;
3. the matcher's rate with the pages closed again.

The drop is the rate with the pages against the mean of before and after. On one small machine the
pages' own drawing competes with the matcher for the CPU, which a viewer's browser on another machine
does not: ``--nice`` (default 19) runs Chromium at that priority, so that the figure is the server's
cost of serving them; ``--nice 0`` measures both on one machine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import queue
import re
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cdp import Browser  # noqa: E402


def _metrics(url: str) -> dict:
    with urllib.request.urlopen(url + "/metrics", timeout=30) as r:
        return json.loads(r.read())


def _rate(url: str, seconds: float) -> float:
    a = _metrics(url)["frames_processed"]
    t0 = time.perf_counter()
    time.sleep(seconds)
    b = _metrics(url)["frames_processed"]
    return (b - a) / (time.perf_counter() - t0)


def start_server(workdir: Path):
    """`armpose-gpu serve --source synthetic` on a free port: (process, base url) once it serves."""
    cmd = [sys.executable, "-m", "armpose_gpu.app.cli", "serve", "--source", "synthetic", "--port", "0"]
    err = open(workdir / "serve.err", "w")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    end = time.monotonic() + 900
    while time.monotonic() < end and proc.poll() is None:
        try:
            m = re.search(r"serving (http://127\.0\.0\.1:\d+)/", lines.get(timeout=1.0))
        except queue.Empty:
            continue
        if m:
            return proc, m.group(1)
    proc.kill()
    raise SystemExit(f"the server did not start: {(workdir / 'serve.err').read_text()[-2000:]}")


async def _with_pages(url: str, n: int, seconds: float, nice: int, workdir: Path) -> tuple[list, float]:
    async with Browser(workdir / "chromium", nice=nice) as browser:
        pages = [await browser.open(url + "/") for _ in range(n)]
        for p in pages:  # every page streaming
            await p.wait_for("window.armposeCounts && window.armposeCounts.redraws > 3", timeout=120)
        await asyncio.sleep(2.0)
        start = [await p.eval("JSON.stringify(window.armposeCounts)") for p in pages]
        t0 = time.perf_counter()
        rate = await asyncio.get_running_loop().run_in_executor(None, _rate, url, seconds)
        end = [await p.eval("JSON.stringify(window.armposeCounts)") for p in pages]
        dt = time.perf_counter() - t0
    per_page = []
    for a, b in zip(start, end, strict=True):
        a, b = json.loads(a), json.loads(b)
        per_page.append({k: (b[k] - a[k]) / dt for k in ("messages", "redraws")})
    return per_page, rate


def main(argv=None) -> int:
    ap_ = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap_.add_argument("--pages", type=int, default=20)
    ap_.add_argument("--seconds", type=float, default=20.0)
    ap_.add_argument("--nice", type=int, default=19, help="Chromium's priority (0: as the server's)")
    ap_.add_argument("--warmup", type=float, default=10.0, help="seconds of matching before the first measure")
    ap_.add_argument("--json", type=Path)
    args = ap_.parse_args(argv)
    workdir = Path(tempfile.mkdtemp(prefix="bench-page-"))
    proc, url = start_server(workdir)
    try:
        time.sleep(args.warmup)
        before = _rate(url, args.seconds)
        per_page, during = asyncio.run(_with_pages(url, args.pages, args.seconds, args.nice, workdir))
        time.sleep(3.0)
        after = _rate(url, args.seconds)
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    redraws = sorted(p["redraws"] for p in per_page)
    messages = sorted(p["messages"] for p in per_page)
    drop = 1.0 - during / ((before + after) / 2)
    out = {
        "pages": args.pages,
        "seconds": args.seconds,
        "nice": args.nice,
        "matcher_fps": {"before": before, "with_pages": during, "after": after, "drop": drop},
        "page_redraws_per_s": {"min": redraws[0], "median": redraws[len(redraws) // 2]},
        "page_messages_per_s": {"min": messages[0], "median": messages[len(messages) // 2]},
    }
    print(
        f"matcher {before:.1f} frames/s before, {during:.1f} with {args.pages} pages, {after:.1f} after: "
        f"drop {100 * drop:.1f} % (aim < 10 %)\n"
        f"each page: {out['page_redraws_per_s']['median']:.1f} redraws/s median, {redraws[0]:.1f} the slowest "
        f"(aim >= 15); results taken {out['page_messages_per_s']['median']:.1f}/s median"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
