#!/usr/bin/env python3
"""The live page under load: N pages open on one server; how often each updates, and what it costs
the matcher.

    python tools/bench_page.py [--pages 20] [--browser-pages 1] [--rounds 3] [--seconds 15] [--json out.json]

Starts ``armpose-gpu serve --source synthetic`` (refinement and tracking on) in its own process, then
alternates, ``--rounds`` times, a window with no page open and a window with ``--pages`` open, and ends
with one more idle window; in each it reads the matcher's rate (frames processed per second, from
/metrics) and the server process's CPU (cores busy, from /proc). A loaded window's drop is its rate
against the mean of the idle windows either side of it (the synthetic clip's motion, and so the
matcher's work, changes over its 5 s loop and the shared machine is noisy: the median of the rounds).

Of the pages, ``--browser-pages`` are the real page in headless Chromium (tools/cdp.py): how often it
takes a result and redraws its plots (``window.armposeCounts``). The rest are page-like clients
(tools/page_clients.py) that make every request the page makes, on its timers, without drawing.
One 2-core machine cannot draw 20 pages' WebGL and plots in software and match at once; a
viewer's browser draws on the viewer's machine, and what it costs the server is its requests.
The viewers run at ``--nice`` (default 10) so that, where the CPU is short, the server comes first.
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


def start_server(workdir: Path, extra=()):
    """`armpose-gpu serve --source synthetic` on a free port: (process, base url) once it serves."""
    cmd = [sys.executable, "-m", "armpose_gpu.app.cli", "serve", "--source", "synthetic", "--port", "0"]
    cmd += ["--record-dir", str(workdir / "recordings"), *extra]  # the page's recordings: not in the caller's folder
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


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) that process ``pid`` and its threads used so far."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _window(url: str, pid: int, seconds: float) -> dict:
    """The matcher's rate and the server process's CPU (cores busy) over ``seconds``."""
    c0 = _cpu_s(pid)
    t0 = time.perf_counter()
    rate = _rate(url, seconds)
    dt = time.perf_counter() - t0
    return {"fps": rate, "server_cores": (_cpu_s(pid) - c0) / dt}


async def _rounds(args, url: str, pid: int, workdir: Path) -> dict:
    """``--rounds`` times: a window with nothing open, then one with every page open; a last idle one."""
    loop = asyncio.get_running_loop()
    emulated = args.pages - args.browser_pages
    idle, load, pages, clients = [], [], [], []
    async with Browser(workdir / "chromium", nice=args.nice) as browser:
        tabs = [await browser.open("about:blank") for _ in range(args.browser_pages)]
        for r in range(args.rounds):
            idle.append(await loop.run_in_executor(None, _window, url, pid, args.seconds))
            for t in tabs:
                await t.send("Page.navigate", {"url": url + "/"})
            proc = None
            if emulated:
                cmd = ["nice", "-n", str(args.nice), sys.executable, str(Path(__file__).with_name("page_clients.py"))]
                cmd += ["--url", url, "--clients", str(emulated), "--seconds", str(args.seconds + args.settle + 2)]
                cmd += ["--json", str(workdir / f"clients-{r}.json")]
                proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
            for t in tabs:  # every page streaming before the window starts
                await t.wait_for("window.armposeCounts && window.armposeCounts.redraws > 3", timeout=120)
            await asyncio.sleep(args.settle)
            start = [json.loads(await t.eval("JSON.stringify(window.armposeCounts)")) for t in tabs]
            t0 = time.perf_counter()
            load.append(await loop.run_in_executor(None, _window, url, pid, args.seconds))
            end = [json.loads(await t.eval("JSON.stringify(window.armposeCounts)")) for t in tabs]
            dt = time.perf_counter() - t0
            pages += [{k: (b[k] - a[k]) / dt for k in ("messages", "redraws")} for a, b in zip(start, end, strict=True)]
            for t in tabs:
                await t.send("Page.navigate", {"url": "about:blank"})
            if proc is not None:
                await loop.run_in_executor(None, proc.wait)
                clients += json.loads((workdir / f"clients-{r}.json").read_text())
            await asyncio.sleep(2.0)  # the clients' connections closed
        idle.append(await loop.run_in_executor(None, _window, url, pid, args.seconds))
    return {"idle": idle, "load": load, "pages": pages, "clients": clients}


def _median(values) -> float:
    v = sorted(values)
    n = len(v)
    return float(v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2) if n else float("nan")


def main(argv=None) -> int:
    ap_ = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap_.add_argument("--pages", type=int, default=20, help="pages open at once (browser pages + emulated)")
    ap_.add_argument(
        "--browser-pages", type=int, default=1, help="of those, real pages in headless Chromium (the rest emulated)"
    )
    ap_.add_argument("--seconds", type=float, default=15.0, help="seconds per measuring window")
    ap_.add_argument("--rounds", type=int, default=3, help="idle and loaded windows, alternated")
    ap_.add_argument("--settle", type=float, default=3.0, help="seconds with the pages open before a window")
    ap_.add_argument("--nice", type=int, default=10, help="the viewers' priority (Chromium and the clients)")
    ap_.add_argument("--warmup", type=float, default=15.0, help="seconds of matching before the first window")
    ap_.add_argument("--json", type=Path)
    args = ap_.parse_args(argv)
    if not 0 <= args.browser_pages <= args.pages:
        ap_.error("--browser-pages must be in 0..--pages")
    workdir = Path(tempfile.mkdtemp(prefix="bench-page-"))
    proc, url = start_server(workdir)
    try:
        time.sleep(args.warmup)
        got = asyncio.run(_rounds(args, url, proc.pid, workdir))
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    idle, load = got["idle"], got["load"]
    # each loaded window against the mean of the idle windows either side of it
    drops = [1.0 - w["fps"] / ((idle[r]["fps"] + idle[r + 1]["fps"]) / 2) for r, w in enumerate(load)]
    redraws = [p["redraws"] for p in got["pages"]]
    delivered = [p["messages"] for p in got["pages"]] + [c["messages_per_s"] for c in got["clients"]]
    out = {
        "pages": args.pages,
        "browser_pages": args.browser_pages,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "nice": args.nice,
        "matcher_fps": {
            "idle": [w["fps"] for w in idle],
            "with_pages": [w["fps"] for w in load],
            "drop_per_round": drops,
            "drop_median": _median(drops),
        },
        "server_cores": {"idle": [w["server_cores"] for w in idle], "with_pages": [w["server_cores"] for w in load]},
        "browser_page_redraws_per_s": {"min": min(redraws, default=None), "median": _median(redraws)},
        "results_per_page_per_s": {"min": min(delivered, default=None), "median": _median(delivered)},
        "overlays_per_client_per_s": _median([c["overlays_per_s"] for c in got["clients"]]),
        "clients_closed": [c["closed"] for c in got["clients"] if c["closed"]],
    }
    print(
        f"matcher {_median([w['fps'] for w in idle]):.1f} frames/s idle, "
        f"{_median([w['fps'] for w in load]):.1f} with {args.pages} pages: "
        f"drop {100 * out['matcher_fps']['drop_median']:.1f} % "
        f"median of {args.rounds} rounds ({', '.join(f'{100 * d:.1f}' for d in drops)}) (aim < 10 %)\n"
        f"server {_median(out['server_cores']['idle']):.2f} cores idle, "
        f"{_median(out['server_cores']['with_pages']):.2f} with the pages\n"
        f"results reaching each page {out['results_per_page_per_s']['median']:.1f}/s median, "
        f"{out['results_per_page_per_s']['min']:.1f} the fewest; the browser pages redrew "
        f"{out['browser_page_redraws_per_s']['median']:.1f}/s median (aim >= 15); overlay images "
        f"{out['overlays_per_client_per_s']:.1f}/s per emulated page"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
