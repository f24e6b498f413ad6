"""Faults, with real processes: a runner killed with SIGKILL in mid-job, and the
API restarted while a job runs and an SSE client listens."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import httpx
import pytest

from stepstone.evaluation import BatchedEvaluator
from stepstone.runspec import RunSpec
from stepstone_service.storage import Storage

JOB = {"task": "HILL", "method": "STOC2", "budget": 150, "seed": 3,
       "options": {"batch_size": 4, "robustness_runs": 0}}


def _env(db_url):
    return {**os.environ, "DATABASE_URL": db_url, "STEPSTONE_EVALUATOR": "local", "STEPSTONE_LEASE_S": "2",
            "STEPSTONE_POLL_S": "0.1"}


def _spawn(args, env, cwd):
    return subprocess.Popen([sys.executable, "-m", "stepstone", *args], env=env, cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _kill(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


def _wait_for(pred, timeout, what):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def _reference_points():
    return RunSpec(**JOB).method_for(BatchedEvaluator()).run().points


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def db(tmp_path):
    url = f"sqlite:///{tmp_path / 'faults.db'}"
    storage = Storage(url)
    yield url, storage
    storage.close()


def test_a_runner_killed_mid_job_is_resumed_to_the_same_path(db, tmp_path):
    url, storage = db
    job = storage.create_job(RunSpec(**JOB).check())
    first = _spawn(["runner"], _env(url), tmp_path)
    try:
        _wait_for(lambda: storage.get_job(job.id).points_count >= 4, 120, "the first points")
    finally:
        _kill(first)
    killed = storage.get_job(job.id)
    assert killed.state == "running" and killed.points_count < 40
    second = _spawn(["runner"], _env(url), tmp_path)
    try:
        done = _wait_for(lambda: (j := storage.get_job(job.id)).state in ("finished", "failed") and j, 240,
                         "the job to finish")
    finally:
        _kill(second)
    assert done.state == "finished", done.failure_reason
    assert done.attempts == 2
    stored = storage.points(job.id)
    reference = _reference_points()
    assert len(stored) == len(reference)
    for p, q in zip(stored, reference, strict=True):
        assert (p.gamma, p.theta, p.f, p.evaluations, p.simulations, p.kind) == \
               (q.gamma, q.theta, q.f, q.evaluations, q.simulations, q.kind)


def _read_sse(resp, events, stop_after_points=None):
    current = {}
    for line in resp.iter_lines():
        if line.startswith(":"):
            continue
        if not line:
            if current:
                events.append(current)
                if current.get("event") == "end":
                    return True
                points = sum(e.get("event") == "point" for e in events)
                if stop_after_points is not None and points >= stop_after_points:
                    return False
            current = {}
            continue
        key, _, value = line.partition(":")
        current[key] = value.strip()
    return False


def test_the_api_restarts_while_a_job_runs_and_sse_clients_continue(db, tmp_path):
    url, storage = db
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    env = _env(url)
    runner = _spawn(["runner"], env, tmp_path)
    api = _spawn(["serve", "--no-runner", "--port", str(port)], env, tmp_path)
    events: list[dict] = []
    try:
        _wait_for(lambda: _up(base), 60, "the API")
        job = httpx.post(f"{base}/api/jobs", json=JOB, timeout=10).json()
        with httpx.stream("GET", f"{base}/api/jobs/{job['id']}/events", timeout=60) as resp:
            ended = _read_sse(resp, events, stop_after_points=3)
        assert not ended
        _kill(api)  # the API dies; the runner goes on
        time.sleep(1.0)
        api = _spawn(["serve", "--no-runner", "--port", str(port)], env, tmp_path)
        _wait_for(lambda: _up(base), 60, "the API again")
        last = events[-1]["id"]
        with httpx.stream("GET", f"{base}/api/jobs/{job['id']}/events", headers={"Last-Event-ID": last},
                          timeout=240) as resp:
            ended = _read_sse(resp, events)
        assert ended
        final = httpx.get(f"{base}/api/jobs/{job['id']}", timeout=10).json()
    finally:
        _kill(api)
        _kill(runner)
    assert final["state"] == "finished"
    seen = [int(e["id"]) for e in events if "id" in e]
    stored = [e.id for e in storage.events(job_id=job["id"], limit=10_000)]
    assert seen == stored  # every event once, in order, across the restart
    points = [json.loads(e["data"])["point"]["seq"] for e in events if e.get("event") == "point"]
    assert points == list(range(final["points_count"]))


def _up(base):
    try:
        return httpx.get(f"{base}/health", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False
