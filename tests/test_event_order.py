"""SSE delivers every event exactly once, in order, while several runners write at once (SQLite and PostgreSQL).

On PostgreSQL an event's id is assigned at INSERT and becomes visible at COMMIT, so without ordering a
stream that resumes after the highest id it has seen would skip an id committed later by a slower
writer. Storage takes a per-stream transaction-level advisory lock before the first event a
transaction inserts (storage.py, `_order_events`), so ids of a stream become visible in id order;
SQLite's writers are serialised by BEGIN IMMEDIATE.
"""

import contextlib
import json
import random
import socket
import threading
import time

import httpx
import uvicorn
from sqlalchemy import event

from stepstone.methods import METHODS
from stepstone.runspec import ExperimentSpec, RunSpec
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings


def _point(seq):
    return {"seq": seq, "gamma": float(seq), "theta": {"a": 1.0}, "f": 0.5, "terms": {"g": 0.5},
            "evaluations": seq, "simulations": seq, "wall_s": 0.1, "kind": "advance"}


def _run_jobs(storage, owner, steps, errors):
    """A runner: claim jobs until none is left; each gets `steps` steps (every fourth without points,
    so it writes a progress event; some with two points) and a finish."""
    try:
        while (got := storage.claim_job(owner, lease_s=120)) is not None:
            job, seq = got[0], 0
            for k in range(steps):
                n = 0 if k % 4 == 3 else 2 if k % 5 == 0 else 1
                pts = [_point(seq + i) for i in range(n)]
                seq += n
                assert storage.record_step(job.id, owner, points=pts, progress={"gamma_reached": float(k)},
                                           checkpoint={"k": k}, lease_s=120)
            assert storage.finish_job(job.id, owner, state="finished", stop_reason="reached target")
    except BaseException as err:  # noqa: BLE001 - reported by the test
        errors.append(err)


@contextlib.contextmanager
def _slow_commits(storage, max_s=0.004):
    """Every write transaction waits a little between its last statement and its COMMIT: the window in
    which an event id exists but is not yet visible, widened so a race shows up in a short test."""
    def pause(_conn):
        time.sleep(random.random() * max_s)

    event.listen(storage._write_engine, "commit", pause)
    try:
        yield
    finally:
        event.remove(storage._write_engine, "commit", pause)


@contextlib.contextmanager
def _serve(app):
    """The app under uvicorn on a free port, in a thread: real HTTP, so a client can drop a stream."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.time() + 30
    while not server.started:
        assert time.time() < deadline and thread.is_alive(), "the server did not start"
        time.sleep(0.01)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()


def _events(lines):
    current = {}
    for line in lines:
        if not line:
            if current:
                yield current
            current = {}
        elif not line.startswith(":"):
            key, _, value = line.partition(":")
            current[key] = value[1:] if value.startswith(" ") else value


def _consume(url, seen, errors, rng):
    """Read a stream to its end, dropping the connection every few events and resuming with
    Last-Event-ID as a browser's EventSource does."""
    try:
        last = None
        with httpx.Client(timeout=120) as client:
            while True:
                headers = {"Last-Event-ID": last} if last is not None else {}
                drop_after = rng.randint(3, 40)
                with client.stream("GET", url, headers=headers) as resp:
                    assert resp.status_code == 200, resp.read()
                    for ev in _events(resp.iter_lines()):
                        if ev.get("event") == "end":
                            return
                        seen.append((int(ev["id"]), ev["event"], json.loads(ev["data"])))
                        last = ev["id"]
                        drop_after -= 1
                        if drop_after == 0:
                            break
    except BaseException as err:  # noqa: BLE001 - reported by the test
        errors.append(err)


def test_every_event_arrives_once_in_order_with_concurrent_runners(storage):
    """Three runners write steps, claims and finishes for two experiments at once (commits slowed at
    random); SSE clients of one experiment and of one of its jobs, which drop and resume their
    streams, receive exactly the stored events of their stream, each once, in increasing order."""
    methods = list(METHODS)
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=methods, budget=100, seed=0))
    storage.create_experiment(ExperimentSpec(task="ICE", methods=methods[:3], budget=100, seed=0))  # noise
    storage.create_job(RunSpec(task="PUSH", method="GRAD", budget=100, seed=0))
    watched_job = exp.job_ids[2]
    settings = Settings(database_url=storage.url, embedded_runner=False, poll_s=0.002, examples=False)
    errors: list[BaseException] = []
    exp_seen: list = []
    job_seen: list = []
    with _serve(create_app(settings, storage=storage)) as base, _slow_commits(storage):
        consumers = [threading.Thread(target=_consume, args=(f"{base}/api/experiments/{exp.id}/events", exp_seen,
                                                             errors, random.Random(1))),
                     threading.Thread(target=_consume, args=(f"{base}/api/jobs/{watched_job}/events", job_seen,
                                                             errors, random.Random(2)))]
        for c in consumers:
            c.start()
        time.sleep(0.2)  # the streams are open before the runners start
        runners = [threading.Thread(target=_run_jobs, args=(storage, f"runner-{i}", 12, errors)) for i in range(3)]
        for r in runners:
            r.start()
        for t in runners + consumers:
            t.join(300)
            assert not t.is_alive()
    assert not errors, errors

    stored = [e.id for e in storage.events(experiment_id=exp.id, limit=100_000)]
    got = [i for i, _, _ in exp_seen]
    # per job: created, claimed, 12 steps (3 of them progress only, 3 with two points), finished
    assert len(stored) == len(methods) * (1 + 1 + 15 + 1)
    assert got == stored, f"missing {sorted(set(stored) - set(got))}, extra {len(got) - len(set(got))}"
    assert [i for i, _, _ in job_seen] == [e.id for e in storage.events(job_id=watched_job, limit=100_000)]
    for job_id in exp.job_ids:  # and each job's points arrive once each, in seq order
        seqs = [d["point"]["seq"] for _, kind, d in exp_seen if kind == "point" and d["job"]["id"] == job_id]
        assert seqs == list(range(storage.get_job(job_id).points_count))


def _step(storage, job_id, owner, seq):
    return storage.record_step(job_id, owner, points=[_point(seq)], progress={}, checkpoint={}, lease_s=120)


def test_a_slow_commit_is_never_overtaken_by_a_later_event(storage):
    """Runner A has written its step's event and is slow to commit; runner B's step for another job of the
    same experiment must not become visible first (it waits), so a reader polling meanwhile never skips
    A's id. A third runner on another experiment is not held up on PostgreSQL (the lock is per stream)."""
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD", "STOC2"], budget=100, seed=0))
    other = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD"], budget=100, seed=0))
    for name in ("a", "b", "c"):
        assert storage.claim_job(name, lease_s=120) is not None  # a, b: exp's jobs; c: other's
    job_a, job_b = exp.job_ids
    last = storage.events(experiment_id=exp.id)[-1].id
    in_commit, release = threading.Event(), threading.Event()
    holder = threading.local()

    def hold(_conn):
        if getattr(holder, "hold", False):
            in_commit.set()
            assert release.wait(60)

    def slow_a():
        holder.hold = True
        _step(storage, job_a, "a", 0)

    a = threading.Thread(target=slow_a)
    b = threading.Thread(target=_step, args=(storage, job_b, "b", 0))
    event.listen(storage._write_engine, "commit", hold)
    try:
        a.start()
        assert in_commit.wait(30)
        b.start()
        if storage.dialect == "postgresql":  # another stream's writer goes ahead
            assert _step(storage, other.job_ids[0], "c", 0)
        time.sleep(0.5)
        assert storage.events(experiment_id=exp.id, after=last) == []  # B's event is not visible before A's
        assert b.is_alive()
    finally:
        release.set()
        for t in (a, b):
            if t.is_alive():
                t.join(30)
        event.remove(storage._write_engine, "commit", hold)
    after = storage.events(experiment_id=exp.id, after=last)
    assert [(e.job_id, e.type) for e in after] == [(job_a, "point"), (job_b, "point")]
    assert after[0].id < after[1].id
