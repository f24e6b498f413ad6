"""The Ray evaluator, on a real local Ray: equal to the batched evaluator bit for bit,
thread-safe and fair between concurrent calls, exact through a killed worker, on the
loopback interface only when it starts its own Ray, usable on a separately started
two-node cluster, and following a cluster whose nodes join and leave.

One local Ray session serves the module (4 logical CPUs on whatever cores there
are); the cluster tests, last, shut it down first and start their nodes one by one
(`ray_nodes`), stopping only those, never `ray stop`.
"""

import dataclasses
import functools
import ipaddress
import json
import math
import os
import pickle
import secrets
import signal
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import ray
import ray_nodes
from candidates import near_theta0

from stepstone.distributed import RayEvaluator
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.tasks import TASKS

RAY_BIN = Path(sys.executable).with_name("ray")
_SHARED: list[RayEvaluator] = []


def _mixed(name, n, seed):
    """Near-theta0 candidates plus one that blows up and a repeat of the nominal one."""
    task = TASKS[name]
    cands = near_theta0(task, n, seed)
    cands.insert(1, Candidate(task.gamma0, tuple(task.theta0()), speed_scale=1e4))  # diverges
    cands.append(Candidate(task.gamma0, tuple(task.theta0())))
    return cands


@functools.cache
def _reference(name, n, seed):
    cands = _mixed(name, n, seed)
    return cands, BatchedEvaluator().evaluate(name, cands)


def _same(a, b):
    return (a.failed == b.failed and a.reason == b.reason and a.terms == b.terms
            and (a.f == b.f or (math.isnan(a.f) and math.isnan(b.f)))
            and a.step_lengths_m == b.step_lengths_m and a.steps == b.steps
            and a.sim_time_s == b.sim_time_s and a.distance_m == b.distance_m)


def _all_same(got, want):
    assert len(got) == len(want)
    return all(_same(a, b) for a, b in zip(got, want, strict=True))


@pytest.fixture(scope="module")
def _ray_module():
    yield
    ray.shutdown()


@pytest.fixture
def ray_session(_ray_module):
    if not ray.is_initialized():
        ray.init(address="local", num_cpus=4, include_dashboard=False, log_to_driver=False)
    yield


@pytest.fixture(scope="module")
def shared(_ray_module):
    """Two workers with small chunks (4 candidates), shared by the non-destructive tests."""
    if not ray.is_initialized():
        ray.init(address="local", num_cpus=4, include_dashboard=False, log_to_driver=False)
    with RayEvaluator(num_workers=2, max_batch=4) as ev:
        _SHARED.append(ev)
        yield ev


def test_candidates_and_results_pickle():
    cands, results = _reference("HILL", 3, 5)
    assert pickle.loads(pickle.dumps(cands)) == cands
    back = pickle.loads(pickle.dumps(results))
    assert _all_same(back, results)
    assert any(r.failed and math.isnan(r.f) for r in back)  # the diverged one survives as nan


@pytest.mark.parametrize("name", ["HILL", "STEPOVER"])
def test_equals_batched_bit_for_bit(shared, name):
    cands, want = _reference(name, 9, 11)
    got = shared.evaluate(name, cands)
    assert _all_same(got, want)
    assert got[1].failed and got[1].reason == "simulation diverged"
    assert len({r.f for r in want if not r.failed}) > 1  # the candidates really differ
    assert shared.evaluate(TASKS[name], cands[:3]) and shared.evaluate(name, []) == []


def test_a_3d_task_runs_on_the_same_workers(shared):
    """A task object carries its character: the planar-default pool evaluates the 3D biped too."""
    from stepstone.tasks import get_task

    task = get_task("HILL", "3d")
    cands = near_theta0(task, 4, 5)
    want = BatchedEvaluator(character="3d").evaluate(task, cands)
    assert _all_same(shared.evaluate(task, cands), want)
    assert not all(r.failed for r in want)


def test_bad_input_raises_in_the_caller_and_the_workers_survive(shared):
    with pytest.raises(InvalidInput):
        shared.evaluate("NOPE", [Candidate(0.0, (0.0,))])
    with pytest.raises(InvalidInput):  # not a registered task: cannot be sent by name
        shared.evaluate(dataclasses.replace(TASKS["HILL"], title="mine"), [Candidate(0.0, (0.0,))])
    with pytest.raises(ValueError):  # raised inside a worker: theta of the wrong length
        shared.evaluate("HILL", [Candidate(0.0, (1.0,))])
    cands, want = _reference("HILL", 9, 11)
    assert _all_same(shared.evaluate("HILL", cands), want)


def test_concurrent_calls_get_their_own_results_in_order(shared):
    jobs = [("HILL", 9, 11), ("STEPOVER", 9, 11), ("HILL", 5, 21), ("STEPOVER", 6, 22), ("HILL", 1, 23)]
    refs = {job: _reference(*job) for job in jobs}
    before = shared.stats()["evaluations"]
    with ThreadPoolExecutor(len(jobs) * 2) as pool:
        futures = {pool.submit(shared.evaluate, job[0], refs[job][0]): job for job in jobs * 2}
        for fut, job in futures.items():
            assert _all_same(fut.result(timeout=120), refs[job][1])
    assert shared.stats()["evaluations"] - before == 2 * sum(len(r[0]) for r in refs.values())


def test_a_small_call_is_not_stuck_behind_a_big_one(shared):
    """Round-robin over calls: a 2-candidate call submitted while a 64-candidate call runs
    (16 chunks on 2 workers) is served by the next free workers, so it finishes first."""
    big, _ = _reference("STEPOVER", 62, 31)
    small, small_want = _reference("HILL", 0, 32)
    done = {}

    def run(tag, name, cands):
        out = shared.evaluate(name, cands)
        done[tag] = time.monotonic()
        return out

    start = shared.stats()["chunks"]
    with ThreadPoolExecutor(2) as pool:
        fut_big = pool.submit(run, "big", "STEPOVER", big)
        deadline = time.monotonic() + 60
        while shared.stats()["chunks"] < start + 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        fut_small = pool.submit(run, "small", "HILL", small)
        assert _all_same(fut_small.result(timeout=120), small_want)
        assert len(fut_big.result(timeout=120)) == len(big)
    assert done["small"] < done["big"]


@pytest.mark.parametrize("ray_retries", [3, 0], ids=["ray-retries", "our-retries"])
def test_a_killed_worker_loses_and_duplicates_nothing(ray_session, ray_retries):
    """SIGKILL a worker process mid-batch. With Ray's task retries the restarted actor runs the
    chunk again; with none, the chunk fails and the evaluator resubmits it itself."""
    cands, want = _reference("STEPOVER", 46, 41)
    with RayEvaluator(num_workers=2, max_batch=4, max_task_retries=ray_retries) as ev:
        victim = ev.worker_pids()[0]
        out = {}
        th = threading.Thread(target=lambda: out.setdefault("r", ev.evaluate("STEPOVER", cands)))
        th.start()
        deadline = time.monotonic() + 60
        while not (ev.stats()["chunks"] >= 2 and ev.stats()["per_worker"][0]["state"] == "busy"):
            assert time.monotonic() < deadline
            time.sleep(0.005)
        os.kill(victim, signal.SIGKILL)
        th.join(timeout=120)
        assert not th.is_alive()
        assert _all_same(out["r"], want)
        stats = ev.stats()
        assert stats["evaluations"] == len(cands)  # every candidate answered exactly once
        assert sum(w["evaluations"] for w in stats["per_worker"]) == len(cands)
        if ray_retries == 0:  # the chunk failed on the killed worker and was resubmitted
            assert stats["retries"] >= 1 and stats["per_worker"][0]["failures"] >= 1
        # the slot comes back with Ray's restarted process (the other worker may have
        # finished the call before it did)
        while ev.stats()["per_worker"][0]["state"] != "idle":
            assert time.monotonic() < deadline + 60
            time.sleep(0.05)
        assert ev.stats()["per_worker"][0]["restarts"] >= 1 and ev.worker_pids()[0] != victim
        # and the pool still works afterwards
        assert _all_same(ev.evaluate("STEPOVER", cands[:5]), want[:5])
    with pytest.raises(RuntimeError):
        ev.evaluate("STEPOVER", cands[:1])


def _cluster_env(tmp_path):
    """Token authentication on, with a token of the test's own."""
    token = tmp_path / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token),
           "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    return env


def _leave_no_ray(port):
    deadline = time.monotonic() + 20
    while ray_nodes.processes_mentioning(rf":{port}\b") and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not ray_nodes.processes_mentioning(rf":{port}\b"), "the cluster left processes running"


def _driver(script, env, timeout=240):
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


def test_a_local_ray_listens_on_the_loopback_interface_only(tmp_path):
    """Without an address the evaluator starts its own Ray: every port its processes listen on
    (the driver, GCS, raylet, agents, the worker actors) is a loopback one."""
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    out = tmp_path / "ports.json"
    _driver(f"""
        import json, ray
        import psutil  # Ray's own (ray/thirdparty_files), on the path once ray is imported
        from stepstone.distributed import RayEvaluator
        from stepstone.evaluation import Candidate
        from stepstone.tasks import TASKS
        with RayEvaluator(num_workers=1) as ev:
            task = TASKS["HILL"]
            assert len(ev.evaluate("HILL", [Candidate(task.gamma0, tuple(task.theta0()))])) == 1
            me = psutil.Process()
            ports = []
            for p in [me, *me.children(recursive=True)]:
                try:
                    ports += [[p.pid, p.name(), c.laddr.ip, c.laddr.port]
                              for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
                except psutil.Error:
                    pass
            json.dump({{"ports": ports, "node": ray.nodes()[0]["NodeManagerAddress"]}}, open({str(out)!r}, "w"))
    """, env)
    found = json.loads(out.read_text())
    assert found["node"] == "127.0.0.1"
    assert len({p[1] for p in found["ports"]}) >= 3, found  # the driver, gcs_server, raylet, ... were seen
    wide = [p for p in found["ports"] if not ipaddress.ip_address(p[2].removeprefix("::ffff:")).is_loopback]
    assert not wide, f"listening beyond loopback: {wide}"


@pytest.mark.slow
def test_a_separately_started_two_node_cluster(tmp_path):
    """`ray start --head` plus a second `ray start --address` node (one CPU each), token auth on;
    a driver subprocess connects by address, and each worker lands on its own node."""
    for ev in _SHARED:  # this module's Ray session is not needed any more
        ev.close()
    ray.shutdown()
    env = _cluster_env(tmp_path)
    port = ray_nodes.free_port()
    address = f"127.0.0.1:{port}"
    cands, want = _reference("HILL", 5, 51)
    (tmp_path / "cands.pkl").write_bytes(pickle.dumps(cands))
    head = node = None
    try:
        head = ray_nodes.start([str(RAY_BIN), "start", "--head", f"--port={port}", "--num-cpus=1",
                                "--disable-usage-stats", "--include-dashboard=false", "--block"],
                               env, tmp_path / "head.log")
        node = ray_nodes.start([str(RAY_BIN), "start", f"--address={address}", "--num-cpus=1",
                                "--disable-usage-stats", "--block"], env, tmp_path / "node.log")
        _driver(f"""
            import pickle, sys
            from stepstone.distributed import RayEvaluator
            cands = pickle.load(open({str(tmp_path / "cands.pkl")!r}, "rb"))
            with RayEvaluator(address={address!r}, num_workers=2, max_batch=4, ready_timeout_s=60) as ev:
                results = ev.evaluate("HILL", cands)
                nodes = {{w["node_id"] for w in ev.workers()}}
                stats = ev.stats()
            pickle.dump((results, nodes, stats), open({str(tmp_path / "out.pkl")!r}, "wb"))
        """, env, timeout=180)
    finally:
        ray_nodes.stop(node)
        ray_nodes.stop(head)
    results, nodes, stats = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert _all_same(results, want)
    assert len(nodes) == 2  # one worker per node
    assert stats["evaluations"] == len(cands) and stats["retries"] == 0
    _leave_no_ray(port)


@pytest.mark.slow
def test_the_pool_follows_the_cluster_as_nodes_join_and_leave(tmp_path):
    """A head with no CPUs: the pool starts empty and a call waits. A node joins: its CPU gets a
    worker and the call is answered. A second joins and is used too; it is killed while a call is
    in flight: its worker is retired, its chunk goes back, and the answer is still exact."""
    ray.shutdown()
    env = _cluster_env(tmp_path)
    port = ray_nodes.free_port()
    address = f"127.0.0.1:{port}"
    cands, want = _reference("STEPOVER", 46, 41)
    (tmp_path / "cands.pkl").write_bytes(pickle.dumps(cands))
    steps = tmp_path / "steps"
    steps.mkdir()
    node_cmd = [str(RAY_BIN), "start", f"--address={address}", "--num-cpus=1", "--disable-usage-stats", "--block"]
    head = a = b = driver = None

    def reached(name, timeout=120):
        deadline = time.monotonic() + timeout
        while not (steps / name).exists():
            assert driver.poll() is None, (tmp_path / "driver.log").read_text()[-3000:]
            assert time.monotonic() < deadline, f"the driver did not reach {name}: " + (
                tmp_path / "driver.log").read_text()[-3000:]
            time.sleep(0.2)

    try:
        # the node's death is noticed within a few seconds (Ray's default is 30 s)
        env = {**env, "RAY_health_check_period_ms": "1000", "RAY_health_check_failure_threshold": "3",
               "RAY_health_check_timeout_ms": "1000"}
        head = ray_nodes.start([str(RAY_BIN), "start", "--head", f"--port={port}", "--num-cpus=0",
                                "--disable-usage-stats", "--include-dashboard=false", "--block"],
                               env, tmp_path / "head.log")
        script = textwrap.dedent(f"""
            import pickle, threading, time
            from pathlib import Path
            from stepstone.distributed import RayEvaluator
            steps = Path({str(steps)!r})
            cands = pickle.load(open({str(tmp_path / "cands.pkl")!r}, "rb"))
            def until(cond, what, timeout=120):
                deadline = time.monotonic() + timeout
                while not cond():
                    assert time.monotonic() < deadline, (what, ev.stats())
                    time.sleep(0.1)
            out = {{}}
            with RayEvaluator(address={address!r}, max_batch=4, resize_interval_s=0.5, ready_timeout_s=60) as ev:
                assert ev.num_workers == 0 and ev.elastic
                call = threading.Thread(target=lambda: out.setdefault("first", ev.evaluate("STEPOVER", cands)))
                call.start()
                time.sleep(2)
                assert call.is_alive() and ev.stats()["evaluations"] == 0  # waiting: no CPUs anywhere
                (steps / "waiting").touch()
                call.join(240)  # node A joins: its worker answers the call
                assert not call.is_alive()
                out["after_a"] = ev.stats()
                (steps / "answered").touch()
                until(lambda: ev.num_workers == 2, "node B's worker")  # node B joins
                out["second"] = ev.evaluate("STEPOVER", cands)
                out["after_b"] = ev.stats()
                out["nodes"] = {{w["node_id"] for w in ev.workers()}}
                call = threading.Thread(target=lambda: out.setdefault("third", ev.evaluate("STEPOVER", cands)))
                call.start()
                until(lambda: ev.stats()["chunks"] >= out["after_b"]["chunks"] + 2
                      and ev.stats()["in_flight"] == 2, "both workers busy")
                (steps / "kill_b").touch()
                call.join(240)
                assert not call.is_alive()
                until(lambda: ev.num_workers == 1, "node B's worker retired")
                out["after_kill"] = ev.stats()
            pickle.dump(out, open({str(tmp_path / "out.pkl")!r}, "wb"))
            (steps / "done").touch()
        """)
        log = open(tmp_path / "driver.log", "w")
        driver = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=log, stderr=subprocess.STDOUT,
                                  start_new_session=True)
        log.close()
        reached("waiting")
        a = ray_nodes.start(node_cmd, env, tmp_path / "a.log")
        reached("answered", 240)
        b = ray_nodes.start(node_cmd, env, tmp_path / "b.log")
        reached("kill_b", 240)
        ray_nodes.kill(b)
        reached("done", 240)
        assert driver.wait(60) == 0, (tmp_path / "driver.log").read_text()[-3000:]
    finally:
        for proc in (driver, b, a, head):
            ray_nodes.stop(proc)
    out = pickle.loads((tmp_path / "out.pkl").read_bytes())
    for name in ("first", "second", "third"):
        assert _all_same(out[name], want), name
    assert out["after_a"]["workers"] == 1 and out["after_a"]["evaluations"] == len(cands)
    assert len(out["nodes"]) == 2  # a worker on each node
    b_used = [w for w in out["after_b"]["per_worker"] if w["evaluations"] > 0]
    assert len(b_used) == 2  # node B's worker took part
    kill = out["after_kill"]
    assert kill["evaluations"] == 3 * len(cands)  # every candidate answered exactly once, per call
    assert kill["workers_removed"] >= 1
    _leave_no_ray(port)
