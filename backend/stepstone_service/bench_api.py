"""API latency benchmark: p50 / p99 of list, get and path with 50 concurrent
clients, and event delivery latency to 100 SSE listeners, against a real
`stepstone serve` process (its runner off) while a real job runs in a separate
`stepstone runner` (in-process evaluator: it keeps a core busy and writes a
step every few seconds), on SQLite and on PostgreSQL.

    python -m stepstone_service.bench_api [--out docs/bench/api.json] [--pg URL] [--database sqlite ...]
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


# The clients are aiohttp's: httpx's AsyncClient, which this benchmark used before, tops out near
# 190 requests/s on this machine, so it measured itself (p50 ~170 ms even for /health).
async def _requests(base: str, paths: list[str]) -> list[float]:
    import aiohttp

    lat: list[float] = []
    timeout = aiohttp.ClientTimeout(total=60)
    async with aiohttp.ClientSession(base, connector=aiohttp.TCPConnector(limit=CLIENTS), timeout=timeout) as c:
        async def client(k: int):
            for r in range(REQUESTS_PER_CLIENT):
                t0 = time.perf_counter()
                async with c.get(paths[(k + r) % len(paths)]) as resp:
                    await resp.read()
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

    async def listener(c):
        nonlocal connected
        async with c.get(f"/api/jobs/{job.id}/events") as resp:
            connected += 1
            async for raw in resp.content:
                line = raw.decode().rstrip("\r\n")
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

    import aiohttp

    async with aiohttp.ClientSession(base, connector=aiohttp.TCPConnector(limit=LISTENERS + 10),
                                     timeout=aiohttp.ClientTimeout(total=120)) as c:
        await asyncio.gather(writer(), *(listener(c) for _ in range(LISTENERS)))
    out = _stats(received)
    out["listeners"] = LISTENERS
    out["events_expected"] = LISTENERS * SSE_POINTS
    return out


PG_ADMIN_URL = os.environ.get("STEPSTONE_TEST_PG", "postgresql://root@127.0.0.1:5432/test")
RUNNING_JOB = {"task": "HILL", "method": "STOC2", "budget": 100_000, "seed": 7, "options": {"robustness_runs": 0}}


def _pg_database(admin_url: str):
    """A fresh PostgreSQL database for one run: (url, drop)."""
    import uuid

    import psycopg

    name = f"stepstone_bench_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(admin_url, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')

    def drop():
        with psycopg.connect(admin_url, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    return f"{admin_url.rsplit('/', 1)[0]}/{name}", drop


def _wait_healthy(base: str) -> None:
    for _ in range(300):
        try:
            if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"the server at {base} did not come up")


def run(database: str = "sqlite", *, pg_admin_url: str = PG_ADMIN_URL, cache: bool = True) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="stepstone-bench-"))
    drop = None
    if database == "sqlite":
        url = f"sqlite:///{tmp / 'bench.db'}"
    else:
        url, drop = _pg_database(pg_admin_url)
    storage = Storage(url)
    ids = _populate(storage)
    running = storage.create_job(RunSpec(**RUNNING_JOB).check())
    port = _free_port()
    env = {**os.environ, "DATABASE_URL": url, "STEPSTONE_POLL_S": "0.25", "STEPSTONE_EXAMPLES": "false",
           "STEPSTONE_EVALUATOR": "local", "STEPSTONE_RUNNER_JOBS": "1",
           **({} if cache else {"STEPSTONE_RESPONSE_CACHE_S": "0"})}
    quiet = {"env": env, "cwd": tmp, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    runner = subprocess.Popen([sys.executable, "-m", "stepstone", "runner"], **quiet)
    server = subprocess.Popen([sys.executable, "-m", "stepstone", "serve", "--no-runner", "--port", str(port)],
                              **quiet)
    base = f"http://127.0.0.1:{port}"
    try:
        _wait_healthy(base)
        deadline = time.time() + 120
        while storage.get_job(running.id).points_count == 0 and time.time() < deadline:
            time.sleep(0.5)  # measured while the job is running and writing steps
        result = {"clients": CLIENTS, "requests_per_client": REQUESTS_PER_CLIENT, "database": database,
                  "response_cache": cache}
        for name, paths in (("list", ["/api/jobs?limit=20"]),
                            ("get", [f"/api/jobs/{i}" for i in [*ids, running.id]]),
                            ("path", [f"/api/jobs/{i}/path" for i in ids])):
            asyncio.run(_requests(base, paths))  # warm up: every path once (steady state is what is measured)
            result[name] = _stats(asyncio.run(_requests(base, paths)))
        job = storage.get_job(running.id)
        result["running_job"] = {"state": job.state, "points_written": job.points_count,
                                 "evaluations": job.evaluations}
        result["sse"] = asyncio.run(_sse(base, storage))
    finally:
        for proc in (server, runner):
            proc.terminate()
            proc.wait(30)
        storage.close()
        if drop is not None:
            drop()
    return result


def table(results: list[dict]) -> str:
    rows = ["| database | response cache | request | p50 ms | p99 ms | max ms | n |",
            "|---|---|---|---|---|---|---|"]
    for r in results:
        head = f"| {r['database']} | {'on' if r['response_cache'] else 'off'} |"
        for name in ("list", "get", "path"):
            s = r[name]
            rows.append(f"{head} GET {name} ({r['clients']} clients) | {s['p50_ms']:.1f} | "
                        f"{s['p99_ms']:.1f} | {s['max_ms']:.1f} | {s['n']} |")
        s = r["sse"]
        rows.append(f"{head} SSE delivery ({s['listeners']} listeners) | {s['p50_ms']:.1f} | "
                    f"{s['p99_ms']:.1f} | {s['max_ms']:.1f} | {s['n']} of {s['events_expected']} |")
    return "\n".join(rows) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out")
    parser.add_argument("--database", action="append", choices=("sqlite", "postgresql"),
                        help="repeatable (default: both)")
    parser.add_argument("--pg", default=PG_ADMIN_URL, help="a PostgreSQL URL where a bench database may be created")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the runs with the response cache off (STEPSTONE_RESPONSE_CACHE_S=0)")
    args = parser.parse_args()
    results = [run(db, pg_admin_url=args.pg, cache=cache) for db in (args.database or ["sqlite", "postgresql"])
               for cache in ((True,) if args.no_baseline else (False, True))]
    print(table(results))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=2) + "\n")
        running = ", ".join(f"{r['database']} (cache {'on' if r['response_cache'] else 'off'}): "
                            f"{r['running_job']['points_written']} points written" for r in results)
        out.with_suffix(".md").write_text(
            "# API benchmark\n\nMade by `python -m stepstone_service.bench_api --out " + args.out +
            "` (`make bench`): one `stepstone serve` process (its runner off), a `stepstone runner` running a "
            f"real job meanwhile ({RUNNING_JOB['task']} {RUNNING_JOB['method']}, in-process evaluator; {running} "
            "when the reads were done), and the clients in the benchmark's own process, all on this 2-core "
            "machine.\n\n" + table(results) +
            "\nSSE delivery: time from a runner's write of a path point to its arrival at each listener "
            "(the stream polls storage every 0.25 s here).\n")


if __name__ == "__main__":
    main()
