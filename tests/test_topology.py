"""The deployed topology of docker-compose.yml, started as processes with the commands and the
environments compose gives its services (read from the file; only the host names and ports
are made local): PostgreSQL, a Ray head with no CPUs, the runner (`scripts/ray-driver.sh`:
a CPU-less Ray node of its own, then the driver), the API, and a Ray worker that joins only
after the runner has started and claimed a job. The job can run only on that late worker's
CPU, so its finishing shows the runner's pool took it in. The services' healthchecks are
run too, and the API is shown to refuse to be published without a token.
"""

import json
import os
import re
import secrets
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
import ray_nodes
import yaml

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
_VAR = re.compile(r"\$\{(?P<name>[A-Z0-9_]+)(?::(?P<op>[-?])(?P<arg>[^}]*))?\}")


def _interpolate(text: str, values: dict) -> str:
    """Compose's `${NAME}`, `${NAME:-default}` and `${NAME:?error}`."""
    def one(m):
        value = values.get(m.group("name"))
        if value:
            return value
        if m.group("op") == "?":
            raise AssertionError(f"compose requires {m.group('name')}: {m.group('arg')}")
        return m.group("arg") or ""
    return _VAR.sub(one, text)


class Topology:
    """Each service's command, environment and healthcheck, as compose would run them, with the
    compose network's names and ports replaced by local ones (each replacement must be used, so
    a change to docker-compose.yml is never silently not tested)."""

    def __init__(self, values: dict, local: dict):
        self.values, self.local, self.used = values, local, set()

    def _localise(self, text: str) -> str:
        text = _interpolate(str(text), self.values)
        for old, new in self.local.items():
            if old in text:
                self.used.add(old)
                text = text.replace(old, new)
        return text

    def command(self, service: str) -> list[str]:
        return [self._localise(a) for a in COMPOSE["services"][service]["command"]]

    def env(self, service: str) -> dict:
        base = {k: v for k, v in os.environ.items()
                if not k.startswith(("RAY_", "STEPSTONE_")) and k != "DATABASE_URL"}
        base["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{base.get('PATH', '')}"
        base["STEPSTONE_POLL_S"] = "0.2"  # the test's only addition: a quicker runner
        spec = COMPOSE["services"][service].get("environment") or {}
        return {**base, **{k: self._localise(v) for k, v in spec.items()}}

    def healthcheck(self, service: str) -> list[str]:
        test = COMPOSE["services"][service]["healthcheck"]
        assert test.get("start_period"), f"{service}'s healthcheck has no start period"
        assert test["test"][0] == "CMD"
        return [self._localise(a) for a in test["test"][1:]]


def _spawn(args, env, log):
    out = open(log, "w")
    proc = subprocess.Popen(args, env=env, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    out.close()
    return proc


def _healthy(topology, service, env):
    check = subprocess.run(topology.healthcheck(service), env=env, cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
    assert check.returncode == 0, (service, check.stdout[-2000:] + check.stderr[-2000:])


def test_compose_as_written():
    services = COMPOSE["services"]
    assert set(services) == {"postgres", "ray-head", "ray-worker", "runner", "api"}
    head, worker = services["ray-head"]["command"], services["ray-worker"]["command"]
    assert "--num-cpus=0" in head and any(a.startswith("--num-cpus=") and a != "--num-cpus=0" for a in worker)
    assert services["runner"]["command"][:2] == ["sh", "scripts/ray-driver.sh"]
    assert all(p.startswith("${STEPSTONE_API_BIND:-127.0.0.1}:") for p in services["api"]["ports"])
    assert services["api"]["environment"]["STEPSTONE_API_TOKEN"].startswith("${STEPSTONE_API_TOKEN:?")
    for name, service in services.items():
        if name != "runner":
            assert service["healthcheck"]["start_period"], name
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "**/__pycache__" in ignored
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert dockerfile.index("pip install -r") < dockerfile.index("COPY workers"), "dependencies before sources"
    assert "character_names()" in dockerfile  # the numba warm-up covers every character


def test_serve_refuses_to_be_published_without_a_token(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("STEPSTONE_")}
    env["DATABASE_URL"] = f"sqlite:///{tmp_path / 'db.sqlite'}"
    done = subprocess.run([sys.executable, "-m", "stepstone", "serve", "--host", "0.0.0.0", "--port", "1"],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "STEPSTONE_API_TOKEN" in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.slow
def test_a_job_runs_on_a_worker_that_joined_after_the_runner(pg_database, tmp_path):
    ray_port, api_port = ray_nodes.free_port(), ray_nodes.free_port()
    token = secrets.token_hex(16)
    topology = Topology(
        values={"RAY_AUTH_TOKEN": secrets.token_hex(32), "STEPSTONE_API_TOKEN": token, "RAY_WORKER_CPUS": "1"},
        local={"ray-head:6379": f"127.0.0.1:{ray_port}", "--port=6379": f"--port={ray_port}",
               "127.0.0.1:6379": f"127.0.0.1:{ray_port}",
               "postgresql://stepstone:stepstone@postgres:5432/stepstone": pg_database,
               "127.0.0.1:8000": f"127.0.0.1:{api_port}"})
    api_cmd = topology.command("api")
    assert api_cmd[api_cmd.index("--port") + 1] == "8000"
    api_cmd[api_cmd.index("--port") + 1] = str(api_port)
    base = f"http://127.0.0.1:{api_port}"
    head = worker = runner = api = None
    try:
        head = ray_nodes.start(topology.command("ray-head"), topology.env("ray-head"), tmp_path / "head.log",
                               cwd=ROOT)
        _healthy(topology, "ray-head", topology.env("ray-head"))
        runner = _spawn(topology.command("runner"), topology.env("runner"), tmp_path / "runner.log")
        api = _spawn(api_cmd, topology.env("api"), tmp_path / "api.log")
        deadline = time.monotonic() + 120
        while True:
            assert api.poll() is None, (tmp_path / "api.log").read_text()[-3000:]
            try:
                if httpx.get(f"{base}/ready", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, (tmp_path / "api.log").read_text()[-3000:]
            time.sleep(0.5)
        _healthy(topology, "api", topology.env("api"))
        body = {"task": "HILL", "method": "STOC2", "budget": 40, "seed": 4,
                "options": {"batch_size": 8, "robustness_runs": 2}}
        assert httpx.post(f"{base}/api/jobs", json=body, timeout=10).status_code == 401  # published: a token
        job = httpx.post(f"{base}/api/jobs", json=body, timeout=10,
                         headers={"Authorization": f"Bearer {token}"}).json()

        def state():
            return httpx.get(f"{base}/api/jobs/{job['id']}", timeout=10).json()

        deadline = time.monotonic() + 180  # the runner starts its node, joins, and claims the job
        while state()["state"] != "running":
            assert runner.poll() is None, (tmp_path / "runner.log").read_text()[-3000:]
            assert time.monotonic() < deadline, (tmp_path / "runner.log").read_text()[-3000:]
            time.sleep(0.5)
        time.sleep(3)
        assert state()["evaluations"] == 0  # no CPU in the cluster yet: the job waits
        assert "no workers" in (tmp_path / "runner.log").read_text()

        worker = ray_nodes.start(topology.command("ray-worker"), topology.env("ray-worker"),
                                 tmp_path / "worker.log", cwd=ROOT)
        _healthy(topology, "ray-worker", topology.env("ray-worker"))
        deadline = time.monotonic() + 300
        while (now := state())["state"] not in ("finished", "failed", "cancelled"):
            assert runner.poll() is None, (tmp_path / "runner.log").read_text()[-3000:]
            assert time.monotonic() < deadline, (now, (tmp_path / "runner.log").read_text()[-3000:])
            time.sleep(1)
        path = httpx.get(f"{base}/api/jobs/{job['id']}/path", timeout=30).json()
        nodes = subprocess.run(  # the cluster as the runner sees it
            [sys.executable, "-c", "import json, ray\nray.init(logging_level='ERROR')\n"
             "print(json.dumps([n['Resources'].get('CPU', 0) for n in ray.nodes() if n['Alive']]))"],
            env={**topology.env("runner"), "RAY_ADDRESS": f"127.0.0.1:{ray_port}"}, cwd=tmp_path,
            capture_output=True, text=True, timeout=120)
    finally:
        for proc in (runner, api, worker, head):
            ray_nodes.stop(proc)
    assert topology.used == set(topology.local), f"not in docker-compose.yml: {set(topology.local) - topology.used}"
    assert now["state"] == "finished", (now, (tmp_path / "runner.log").read_text()[-3000:])
    assert now["gamma_reached"] > 0 and 0 < now["evaluations"] <= 40
    assert path["schema"] == "stepstone.path/2" and len(path["points"]) == now["points_count"]
    assert path["final"]["robustness"]["runs"] == 2
    assert nodes.returncode == 0, nodes.stderr[-2000:]
    assert sorted(json.loads(nodes.stdout.strip().splitlines()[-1])) == [0, 0, 1]  # head, runner's node, worker
    deadline = time.monotonic() + 20
    while ray_nodes.processes_mentioning(rf":{ray_port}\b") and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not ray_nodes.processes_mentioning(rf":{ray_port}\b"), "the topology left processes running"
