"""The cost of ordering events (storage.Storage._order_events) on the record_step write path.

    .venv/bin/python scripts/bench_events.py [--url postgresql://root@127.0.0.1:5432/test] [--steps 300]

Against a scratch database made on that server (dropped afterwards), or a SQLite file for `--url
sqlite`. Each "runner" is a thread with its own job, writing `--steps` steps of one point (12
parameters, a 2 kB checkpoint), as the runner does after a continuation step. Cases: one writer;
three writers on one experiment (one event stream: their steps' tails are serialised); three
writers on three experiments (three streams). Each with the ordering on and off (off is the
code before it: a no-op `_order_events`). Prints the median and 95th percentile of a step's
latency and the steps per second of all writers together.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from tempfile import TemporaryDirectory

from stepstone.runspec import ExperimentSpec
from stepstone_service.storage import Storage

THETA = {f"p{i}": 0.1 * i for i in range(12)}
CHECKPOINT = {"theta": [0.1] * 12, "history": [[0.01 * i] * 12 for i in range(12)], "pad": "x" * 400}


def _point(seq: int) -> dict:
    return {"seq": seq, "gamma": 0.01 * seq, "theta": THETA, "f": 0.5, "terms": {"g": 0.1, "effort": 0.2},
            "evaluations": seq, "simulations": seq, "wall_s": 0.1, "kind": "advance"}


@contextmanager
def _scratch(url: str):
    if url == "sqlite":
        with TemporaryDirectory() as tmp:
            yield f"sqlite:///{Path(tmp) / 'bench.db'}"
        return
    import psycopg

    name = f"stepstone_bench_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"{url.rsplit('/', 1)[0]}/{name}"
    finally:
        with psycopg.connect(url, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _case(storage: Storage, writers: int, streams: int, steps: int) -> tuple[list[float], float]:
    """`writers` threads, their jobs spread over `streams` experiments; step latencies and steps/s."""
    per = -(-writers // streams)
    job_ids = []
    for _ in range(streams):
        exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD", "STOC2", "CMA"][:per],
                                                       budget=1000, seed=0))
        job_ids += exp.job_ids
    owners = []
    for i in range(writers):
        got = storage.claim_job(f"bench-{i}", lease_s=600)
        assert got is not None
        owners.append((got[0].id, f"bench-{i}"))
    latencies: list[float] = []
    lock = threading.Lock()
    start = threading.Barrier(writers + 1)

    def write(job_id: int, owner: str) -> None:
        mine = []
        start.wait()
        for seq in range(steps):
            t = time.perf_counter()
            assert storage.record_step(job_id, owner, points=[_point(seq)], progress={"gamma_reached": 0.01 * seq},
                                       checkpoint=CHECKPOINT, lease_s=600)
            mine.append(time.perf_counter() - t)
        with lock:
            latencies.extend(mine)

    threads = [threading.Thread(target=write, args=o) for o in owners]
    for t in threads:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - t0
    for job_id, owner in owners:
        storage.finish_job(job_id, owner, state="finished", stop_reason="reached target")
    for job_id in set(job_ids) - {j for j, _ in owners}:
        storage.request_cancel(job_id)
    return latencies, writers * steps / elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="postgresql://root@127.0.0.1:5432/test")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3, help="each case this many times, on and off interleaved")
    args = ap.parse_args()
    with _scratch(args.url) as url:
        storage = Storage(url)
        print(f"{storage.dialect}: {args.steps} steps per writer, {args.rounds} rounds")
        print(f"{'case':<34} {'ordering':<8} {'median ms':>9} {'p95 ms':>8} {'steps/s':>8}")
        ordered = Storage._order_events
        for name, writers, streams in (("1 writer", 1, 1), ("3 writers, one experiment", 3, 1),
                                       ("3 writers, three experiments", 3, 3)):
            results = {"on": ([], []), "off": ([], [])}
            for _ in range(args.rounds):
                for mode in ("on", "off"):
                    Storage._order_events = ordered if mode == "on" else (lambda self, s, job: None)
                    lat, rate = _case(storage, writers, streams, args.steps)
                    results[mode][0].extend(lat)
                    results[mode][1].append(rate)
            Storage._order_events = ordered
            for mode, (lat, rates) in results.items():
                lat.sort()
                print(f"{name:<34} {mode:<8} {1000 * statistics.median(lat):9.2f} "
                      f"{1000 * lat[int(0.95 * (len(lat) - 1))]:8.2f} {statistics.median(rates):8.0f}")
        storage.close()


if __name__ == "__main__":
    main()
