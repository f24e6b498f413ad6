"""The deployed topology of docker-compose.yml, started as processes: a Ray head
and a second Ray node (`ray start`), PostgreSQL, a runner process (a Ray
driver) and an API process; a job submitted over HTTP runs end to end.

Each Ray node offers one CPU and the runner asks for two one-CPU workers, so
the job's evaluations necessarily run on both nodes.
"""

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

RAY = str(Path(sys.executable).with_name("ray"))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray(*args, env, timeout=120):
    return subprocess.run([RAY, *args], env=env, capture_output=True, text=True, timeout=timeout)


def _spawn(args, env, cwd):
    return subprocess.Popen([sys.executable, "-m", "stepstone", *args], env=env, cwd=cwd, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=open(Path(cwd) / f"{args[0]}.log", "w"))


def _kill(proc):
    if proc is not None and proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.mark.slow
def test_a_job_runs_across_ray_nodes_postgres_runner_and_api(pg_database, tmp_path):
    import ray

    ray.shutdown()  # a Ray session left by another test module would hold this process
    token = tmp_path / "auth_token"
    token.write_text(secrets.token_hex(32))
    ray_port, api_port = _free_port(), _free_port()
    address = f"127.0.0.1:{ray_port}"
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token),
           "RAY_USAGE_STATS_ENABLED": "0", "DATABASE_URL": pg_database, "RAY_ADDRESS": address,
           "STEPSTONE_EVALUATOR": "ray", "STEPSTONE_RAY_WORKERS": "2", "STEPSTONE_POLL_S": "0.2"}
    runner = api = None
    base = f"http://127.0.0.1:{api_port}"
    try:
        head = _ray("start", "--head", f"--port={ray_port}", "--num-cpus=1", "--disable-usage-stats",
                    "--include-dashboard=false", env=env)
        assert head.returncode == 0, head.stdout + head.stderr
        node = _ray("start", f"--address={address}", "--num-cpus=1", "--disable-usage-stats", env=env)
        assert node.returncode == 0, node.stdout + node.stderr
        api = _spawn(["serve", "--no-runner", "--port", str(api_port)], env, tmp_path)
        runner = _spawn(["runner"], env, tmp_path)
        deadline = time.time() + 90
        while time.time() < deadline:
            try:
                if httpx.get(f"{base}/ready", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.5)
        job = httpx.post(f"{base}/api/jobs", timeout=10, json={
            "task": "HILL", "method": "STOC2", "budget": 60, "seed": 4,
            "options": {"batch_size": 8, "robustness_runs": 4}}).json()
        deadline = time.time() + 300
        while time.time() < deadline:
            state = httpx.get(f"{base}/api/jobs/{job['id']}", timeout=10).json()
            if state["state"] in ("finished", "failed", "cancelled"):
                break
            time.sleep(1)
        path = httpx.get(f"{base}/api/jobs/{job['id']}/path", timeout=30).json()
    finally:
        _kill(runner)
        _kill(api)
        _ray("stop", "--force", env=env)
    assert state["state"] == "finished", (state, (tmp_path / "runner.log").read_text()[-2000:])
    assert state["gamma_reached"] > 0 and state["evaluations"] <= 60
    assert path["schema"] == "stepstone.path/2" and len(path["points"]) == state["points_count"]
    assert path["final"]["robustness"]["runs"] == 4
