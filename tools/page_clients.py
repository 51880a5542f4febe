#!/usr/bin/env python3
"""Clients that ask a live server for what the live page asks for, without drawing it.

    python tools/page_clients.py --url http://127.0.0.1:8080 [--clients 19] [--seconds 20] [--token T]

Each client does what ``web/page.js`` and the body-fit panel do, on the same timers: the WebSocket
stream (every message parsed), the overlay image fetched again 100 ms after each one arrives,
``/health`` then ``/metrics`` every second, ``/recording`` every second, ``/fit-body`` every half
second, and ``/settings`` and ``/scene`` once. What a viewer's browser costs the *server* is
these requests; its drawing runs on the viewer's machine. ``tools/bench_page.py`` runs them beside
real Chromium pages when one small machine must play server and viewers at once.

Prints (and with ``--json`` writes) each client's messages and overlay images per second.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from pathlib import Path


async def _client(session, url: str, headers: dict, stop: float, counts: dict) -> None:
    async def polls(paths, every):
        while time.monotonic() < stop:
            for p in paths:
                async with session.get(url + p, headers=headers) as r:
                    await r.read()
            await asyncio.sleep(every)

    async def overlay():
        while time.monotonic() < stop:
            async with session.get(url + f"/overlay.jpg?t={time.time()}", headers=headers) as r:
                data = await r.read()
            if r.status == 200 and data:
                counts["overlays"] += 1
                await asyncio.sleep(0.1)
            else:
                await asyncio.sleep(0.5)

    async def stream():
        async with session.ws_connect(url + "/ws", headers=headers) as ws:
            while time.monotonic() < stop:
                try:
                    msg = await asyncio.wait_for(ws.receive(), timeout=max(0.05, stop - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                if msg.type.name != "TEXT":
                    counts["closed"] = msg.type.name
                    break
                json.loads(msg.data)
                counts["messages"] += 1

    for p in ("/settings", "/scene"):
        async with session.get(url + p, headers=headers) as r:
            await r.read()
    await asyncio.gather(
        stream(), overlay(), polls(["/health", "/metrics"], 1.0), polls(["/recording"], 1.0), polls(["/fit-body"], 0.5)
    )


async def run(url: str, clients: int, seconds: float, token: str | None = None) -> list[dict]:
    import aiohttp

    headers = {"Authorization": f"Bearer {token}"} if token else {}
    counts = [{"messages": 0, "overlays": 0, "closed": None} for _ in range(clients)]
    connector = aiohttp.TCPConnector(limit=0)  # every client's requests at once, as separate browsers make them
    async with aiohttp.ClientSession(connector=connector) as session:
        t0 = time.monotonic()
        stop = t0 + seconds
        await asyncio.gather(*(_client(session, url, headers, stop, c) for c in counts))
        dt = time.monotonic() - t0
    return [
        {"messages_per_s": c["messages"] / dt, "overlays_per_s": c["overlays"] / dt, "closed": c["closed"]}
        for c in counts
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", required=True, help="the server, e.g. http://127.0.0.1:8080")
    p.add_argument("--clients", type=int, default=19)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--token")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    out = asyncio.run(run(args.url.rstrip("/"), args.clients, args.seconds, args.token))
    m = sorted(c["messages_per_s"] for c in out)
    o = sorted(c["overlays_per_s"] for c in out)
    print(
        f"{args.clients} clients: results {m[len(m) // 2]:.1f}/s median ({m[0]:.1f} the fewest), "
        f"overlay images {o[len(o) // 2]:.1f}/s median"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
