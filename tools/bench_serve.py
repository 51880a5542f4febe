#!/usr/bin/env python3
"""Load and soak benchmark of `armpose-gpu serve` on loopback.

    python tools/bench_serve.py [--viewers 20] [--phase 40] [--soak 600] [--json out.json]

First, in this process and before the server starts (so that nothing else
runs on the cores), the baseline: ``match_frame`` alone on the synthetic
source's frames with the server's options, frames/s over --baseline-frames
frames in memory. Then starts the server (synthetic source, no refinement
unless --refine) as its own process on 127.0.0.1 and measures the matcher's
frame rate from /metrics: first with no viewers, then with --viewers
WebSocket clients that read everything plus one deliberately slow client
that never reads. Reports the frame-rate change, the served rate as a
fraction of the baseline, whether the slow client was dropped, and, over
the --soak seconds, the server's resident memory every 10 s (it must stay
flat). Only loopback traffic; every loop is bounded in count and time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def metrics(url: str) -> dict:
    with urllib.request.urlopen(url + "/metrics", timeout=30) as r:
        return json.loads(r.read())


def fps_over(url: str, seconds: float) -> float:
    a = metrics(url)
    t0 = time.time()
    time.sleep(seconds)
    b = metrics(url)
    return (b["frames_processed"] - a["frames_processed"]) / (time.time() - t0)


async def viewers_phase(url: str, n: int, seconds: float) -> dict:
    import aiohttp

    received = [0] * n
    stop = asyncio.Event()

    async def viewer(i, session):
        async with session.ws_connect(url.replace("http", "ws") + "/ws") as ws:
            while not stop.is_set():
                try:
                    msg = await ws.receive(timeout=1.0)
                except asyncio.TimeoutError:
                    continue
                if msg.type != aiohttp.WSMsgType.TEXT:
                    break
                received[i] += 1

    # the slow client: a raw WebSocket handshake, then it never reads
    host, port = re.match(r"http://([\d.]+):(\d+)", url).groups()
    import socket

    raw = socket.create_connection((host, int(port)))
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a small window, like a slow network
    reader, writer = await asyncio.open_connection(sock=raw, limit=1024)
    writer.write(
        (
            f"GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    await writer.drain()
    writer.transport.pause_reading()
    async with aiohttp.ClientSession() as session:
        tasks = [asyncio.ensure_future(viewer(i, session)) for i in range(n)]
        loop = asyncio.get_running_loop()
        fps = await loop.run_in_executor(None, fps_over, url, seconds)
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
    m = await loop.run_in_executor(None, metrics, url)
    writer.close()
    return {
        "fps": fps,
        "received_min": min(received),
        "received_max": max(received),
        "clients_dropped": m["clients_dropped"],
        "viewers_connected_at_end": m["clients"],
    }


def baseline_fps(args) -> float:
    """match_frame alone, frames/s, on the frames the server's synthetic source plays."""
    import armpose_gpu as ap
    from armpose_gpu.app.capture import SyntheticSource

    try:
        src = SyntheticSource(cache_dir=args.cache_dir)
    except TypeError:  # an older armpose-gpu (rendered every frame): the same frames, rendered here
        src = SyntheticSource()
    src.fps = 1e9  # no pacing: these frames go to memory first
    frames = [src.read()[1] for _ in range(args.baseline_frames)]
    matcher = ap.Matcher(src.camera, src.body, refine=args.refine, working_width=640, cache_dir=args.cache_dir)
    matcher.set_background(src.background)
    for f in frames[:10]:  # warm-up: pipelines, buffers, the tracker's first full search
        matcher.match_frame(f)
    t0 = time.perf_counter()
    for f in frames:
        matcher.match_frame(f)
    return len(frames) / (time.perf_counter() - t0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--viewers", type=int, default=20)
    p.add_argument("--phase", type=float, default=40.0, help="seconds per measurement phase")
    p.add_argument("--soak", type=float, default=600.0, help="seconds of the memory soak (0: none)")
    p.add_argument("--refine", action="store_true")
    p.add_argument("--baseline-frames", type=int, default=150, help="frames of the match_frame baseline (0: none)")
    p.add_argument("--cache-dir", help="template libraries and the synthetic loop (default: armpose-gpu's cache)")
    p.add_argument(
        "--source-fps",
        type=float,
        default=30.0,
        help="the synthetic source's playback rate (default 30, a camera's: the served rate is at most this)",
    )
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    base_mf = baseline_fps(args) if args.baseline_frames > 0 else float("nan")
    if args.baseline_frames > 0:
        print(f"baseline: match_frame alone {base_mf:.2f} frames/s ({args.baseline_frames} synthetic frames in memory)")
    cmd = [sys.executable, "-m", "armpose_gpu.app.cli", "serve", "--source", "synthetic", "--port", "0"]
    if not args.refine:
        cmd.append("--no-refine")
    if args.cache_dir:
        cmd += ["--cache-dir", args.cache_dir]
    if args.source_fps != 30.0:
        cmd += ["--synthetic-fps", str(args.source_fps)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        url = None
        end = time.time() + 300
        while time.time() < end and url is None:
            m = re.search(r"serving (http://127\.0\.0\.1:\d+)/", proc.stdout.readline())
            url = m.group(1) if m else None
        if url is None:
            print("the server did not start", file=sys.stderr)
            return 1
        time.sleep(5)  # warm up
        base = fps_over(url, args.phase)
        load = asyncio.run(viewers_phase(url, args.viewers, args.phase))
        after = fps_over(url, args.phase)
        res = {
            "source_fps": args.source_fps,
            "match_frame_fps": base_mf,
            "fps_no_viewers": base,
            "fps_with_viewers": load["fps"],
            "fps_after": after,
            "served_of_baseline": base / base_mf,
            "change": load["fps"] / base - 1.0,
            **{k: v for k, v in load.items() if k != "fps"},
        }
        print(
            f"matcher frame rate: {base:.2f} fps alone, {load['fps']:.2f} fps with {args.viewers} viewers "
            f"and a slow one ({res['change']:+.1%}), {after:.2f} fps after"
        )
        print(f"served with no viewers: {base / base_mf:.0%} of the match_frame baseline ({base_mf:.2f} frames/s)")
        print(
            f"viewers received {load['received_min']}-{load['received_max']} results each; "
            f"clients dropped: {load['clients_dropped']}"
        )
        if args.soak > 0:
            samples = []
            t0 = time.time()
            while time.time() - t0 < args.soak:
                samples.append((round(time.time() - t0), rss_mb(proc.pid)))
                time.sleep(10)
            res["rss_mb"] = samples
            first = samples[min(3, len(samples) - 1)][1]
            print(
                f"soak {args.soak:.0f} s: resident memory {first:.1f} MB at 30 s, {samples[-1][1]:.1f} MB at the end "
                f"(max {max(s[1] for s in samples):.1f} MB)"
            )
        if args.json:
            args.json.write_text(json.dumps(res, indent=2) + "\n")
        return 0
    finally:
        proc.terminate()
        proc.wait(timeout=30)


if __name__ == "__main__":
    sys.exit(main())
