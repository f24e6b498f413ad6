"""API latency benchmark: p50 / p99 of list, get and path with 50 concurrent
clients, and event delivery latency to 100 SSE listeners, against a real
`stepstone serve` process on SQLite (its runner off; a writer stands in for it).

    python -m stepstone_service.bench_api [--out docs/bench/api.json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from stepstone.runspec import RunSpec
from stepstone.tasks import get_task
from stepstone_service.storage import Storage

CLIENTS = 50
REQUESTS_PER_CLIENT = 20
LISTENERS = 100
SSE_POINTS = 20


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _populate(storage: Storage, jobs: int = 40, points: int = 60) -> list[int]:
    theta = get_task("HILL").named(get_task("HILL").theta0())
    ids = []
    for k in range(jobs):
        job = storage.create_job(RunSpec(task="HILL", method="STOC2", budget=1000, seed=k))
        storage.claim_job("bench", lease_s=3600)
        storage.record_step(job.id, "bench", lease_s=3600, checkpoint={"k": k}, progress={"gamma_reached": 1.0},
                            points=[_point(i, theta) for i in range(points)])
        storage.finish_job(job.id, "bench", state="finished", stop_reason="budget spent")
        ids.append(job.id)
    return ids


def _point(i: int, theta: dict) -> dict:
    return {"seq": i, "gamma": 0.5 * i, "theta": theta, "f": 0.1, "terms": {"step_length": 0.1},
            "evaluations": 10 * i, "simulations": 12 * i, "wall_s": float(i), "kind": "advance"}


def _stats(samples: list[float]) -> dict:
    ms = np.asarray(samples) * 1e3
    return {"n": len(ms), "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max())}


async def _requests(base: str, paths: list[str]) -> list[float]:
    lat: list[float] = []
    async with httpx.AsyncClient(base_url=base, timeout=60, limits=httpx.Limits(max_connections=CLIENTS)) as c:
        async def client(k: int):
            for r in range(REQUESTS_PER_CLIENT):
                t0 = time.perf_counter()
                resp = await c.get(paths[(k + r) % len(paths)])
                resp.raise_for_status()
                lat.append(time.perf_counter() - t0)

        await asyncio.gather(*(client(k) for k in range(CLIENTS)))
    return lat


async def _sse(base: str, storage: Storage) -> dict:
    job = storage.create_job(RunSpec(task="HILL", method="STOC2", budget=1000, seed=99))
    storage.claim_job("bench-sse", lease_s=3600)
    theta = get_task("HILL").named(get_task("HILL").theta0())
    written: dict[int, float] = {}
    received: list[float] = []
    connected = 0

    async def listener(c: httpx.AsyncClient):
        nonlocal connected
        async with c.stream("GET", f"/api/jobs/{job.id}/events") as resp:
            connected += 1
            async for line in resp.aiter_lines():
                if line.startswith("data:"):
                    data = json.loads(line[5:])
                    seq = data.get("point", {}).get("seq")
                    if seq is not None and seq in written:
                        received.append(time.perf_counter() - written[seq])
                if line.startswith("event: end"):
                    return

    async def writer():
        while connected < LISTENERS:
            await asyncio.sleep(0.05)
        for i in range(SSE_POINTS):
            written[i] = time.perf_counter()
            await asyncio.to_thread(storage.record_step, job.id, "bench-sse", lease_s=3600, checkpoint={},
                                    progress={}, points=[_point(i, theta)])
            await asyncio.sleep(0.2)
        await asyncio.to_thread(storage.finish_job, job.id, "bench-sse", state="finished")

    limits = httpx.Limits(max_connections=LISTENERS + 10)
    async with httpx.AsyncClient(base_url=base, timeout=120, limits=limits) as c:
        await asyncio.gather(writer(), *(listener(c) for _ in range(LISTENERS)))
    out = _stats(received)
    out["listeners"] = LISTENERS
    out["events_expected"] = LISTENERS * SSE_POINTS
    return out


def run() -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="stepstone-bench-"))
    url = f"sqlite:///{tmp / 'bench.db'}"
    storage = Storage(url)
    ids = _populate(storage)
    port = _free_port()
    env = {**os.environ, "DATABASE_URL": url, "STEPSTONE_POLL_S": "0.25", "STEPSTONE_EXAMPLES": "false"}
    server = subprocess.Popen([sys.executable, "-m", "stepstone", "serve", "--no-runner", "--port", str(port)],
                              env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        result = {"clients": CLIENTS, "requests_per_client": REQUESTS_PER_CLIENT, "database": "sqlite"}
        for name, paths in (("list", ["/api/jobs?limit=20"]),
                            ("get", [f"/api/jobs/{i}" for i in ids]),
                            ("path", [f"/api/jobs/{i}/path" for i in ids])):
            asyncio.run(_requests(base, paths[:5]))  # warm up
            result[name] = _stats(asyncio.run(_requests(base, paths)))
        result["sse"] = asyncio.run(_sse(base, storage))
    finally:
        server.terminate()
        server.wait(10)
        storage.close()
    return result


def table(r: dict) -> str:
    rows = ["| request | p50 ms | p99 ms | max ms | n |", "|---|---|---|---|---|"]
    for name in ("list", "get", "path"):
        s = r[name]
        rows.append(f"| GET {name} ({r['clients']} clients) | {s['p50_ms']:.1f} | {s['p99_ms']:.1f} | "
                    f"{s['max_ms']:.1f} | {s['n']} |")
    s = r["sse"]
    rows.append(f"| SSE delivery ({s['listeners']} listeners) | {s['p50_ms']:.1f} | {s['p99_ms']:.1f} | "
                f"{s['max_ms']:.1f} | {s['n']} of {s['events_expected']} |")
    return "\n".join(rows) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out")
    args = parser.parse_args()
    result = run()
    print(table(result))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2) + "\n")
        out.with_suffix(".md").write_text(
            "# API benchmark\n\nMade by `python -m stepstone_service.bench_api --out " + args.out +
            "` (`make bench`), SQLite, one `stepstone serve` process, on this 2-core machine.\n\n" + table(result) +
            "\nSSE delivery: time from a runner's write of a path point to its arrival at each listener "
            "(the stream polls storage every 0.25 s here).\n")


if __name__ == "__main__":
    main()
