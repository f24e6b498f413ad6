"""stepstone.client and `stepstone submit / watch / download` against a real server
(`stepstone serve` on a free port, a fresh SQLite database, the in-process evaluator):
tiny HILL jobs submitted, watched to their end, their path and a controller downloaded;
the API's refusals as clear errors naming the field."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest
from live_server import free_port, stepstone_server

from stepstone.client import ApiError, Client
from stepstone.runspec import ExperimentSpec, RunSpec

TOKEN = "test-token-7"
TINY = {"task": "HILL", "method": "STOC2", "budget": 12, "seed": 1,
        "options": {"robustness_runs": 0, "batch_size": 4}}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with stepstone_server(tmp_path_factory.mktemp("client"), STEPSTONE_API_TOKEN=TOKEN) as base:
        yield base


@pytest.fixture
def client(server):
    with Client(server, TOKEN, poll_s=0.2) as c:
        yield c


def cli(*args, server=None, timeout=180):
    extra = ["--server", server, "--token", TOKEN] if server else []
    return subprocess.run([sys.executable, "-m", "stepstone", *args, *extra], capture_output=True, text=True,
                          timeout=timeout)


def test_submit_watch_download_and_a_controller(client, tmp_path):
    job = client.submit(RunSpec(**TINY))
    assert job["state"] == "queued" and job["task"] == "HILL" and job["character"] == "planar"
    bar = io.StringIO()
    done = client.watch(job["id"], file=bar, timeout_s=150)
    assert done["state"] == "finished", done
    assert done["evaluations"] == 12 and done["gamma_reached"] > 0
    assert "12/12" in bar.getvalue() and "eval" in bar.getvalue()  # the progress bar reached the budget
    out = client.download_path(job["id"], tmp_path / "path.json")
    doc = json.loads(out.read_text())
    assert doc["schema"] == "stepstone.path/2" and doc["character"] == "planar"
    assert doc["job"]["id"] == job["id"] and len(doc["points"]) == done["points_count"]
    gamma = doc["points"][-1]["gamma"] / 2
    controller = client.controller(job["id"], gamma)
    assert controller["gamma"] == gamma
    assert list(controller["theta"]) == [p["name"] for p in doc["parameters"]]
    assert client.points(job["id"], after=0) == client.points(job["id"])[1:]
    # the event stream the bar followed: every point, then the end
    events = list(client.events(job_id=job["id"]))
    assert [e for e, _ in events].count("point") == done["points_count"] and events[-1][0] == "end"
    assert client.wait(job["id"])["state"] == "finished"


def test_watch_by_polling_and_an_experiment(client):
    exp = client.submit(ExperimentSpec(**{**{k: v for k, v in TINY.items() if k != "method"},
                                          "methods": ["stoc2", "stoc3"]}))
    assert [j["method"] for j in exp["jobs"]] == ["STOC2", "STOC3"]
    done = client.watch_experiment(exp["id"], progress=False, timeout_s=200)
    assert done["state"] == "finished" and {j["state"] for j in done["jobs"]} == {"finished"}
    # a finished job watched again, by polling: at once, as it is
    again = client.watch(done["jobs"][0]["id"], progress=False, sse=False)
    assert again["state"] == "finished" and again["evaluations"] == 12


def test_the_apis_refusals_name_the_field(client, server):
    with pytest.raises(ApiError) as err:
        client.submit({**TINY, "budget": 0, "task": "moonwalk"})
    assert err.value.status == 422
    fields = dict(err.value.problems)
    assert "budget" in fields and "greater than or equal to 1" in str(err.value)
    with pytest.raises(ApiError, match="unknown task") as err:
        client.submit({**TINY, "task": "moonwalk"})
    assert [f for f, _ in err.value.problems] == ["task"]
    with pytest.raises(ApiError, match="options.c0"):
        client.submit({**TINY, "options": {"c0": -1}})
    with pytest.raises(ApiError) as err:
        client.job(10**9)
    assert err.value.status == 404
    with Client(f"http://127.0.0.1:{free_port()}") as nobody, pytest.raises(ApiError, match="cannot reach") as err:
        nobody.health()
    assert err.value.status == 0


def test_a_wrong_token_is_refused_with_a_hint(server):
    with Client(server, "wrong") as intruder, pytest.raises(ApiError, match="STEPSTONE_API_TOKEN") as err:
        intruder.submit(TINY)
    assert err.value.status == 401


def test_the_cli_submits_watches_and_downloads(server, tmp_path):
    out = cli("submit", "--task", "hill", "--method", "stoc2", "--budget", "12", "--seed", "2",
              "--robustness-runs", "0", "--batch-size", "4", "-q", server=server)
    assert out.returncode == 0, out.stderr
    job = int(out.stdout.strip())
    watched = cli("watch", str(job), server=server)
    assert watched.returncode == 0, watched.stderr
    assert f"job {job} finished: HILL STOC2 (planar), 12 of 12 evaluations" in watched.stdout
    path = tmp_path / "job.json"
    got = cli("download", str(job), "--out", str(path), server=server)
    assert got.returncode == 0, got.stderr
    doc = json.loads(path.read_text())
    assert doc["job"]["id"] == job and doc["evaluations"] == 12
    controller = cli("download", str(job), "--gamma", "1", server=server)
    assert controller.returncode == 0, controller.stderr
    assert json.loads(controller.stdout)["gamma"] == 1.0
    # the downloaded path evaluates with the algorithm-level CLI
    evaluated = cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(path), "--json")
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads(evaluated.stdout)["character"] == "planar"


def test_the_cli_submits_an_experiment_and_watches_it(server):
    out = cli("submit", "--task", "HILL", "--method", "STOC2", "--method", "HYBRID", "--budget", "12",
              "--robustness-runs", "0", "--batch-size", "4", "--watch", "--json", server=server)
    assert out.returncode == 0, out.stderr
    exp = json.loads(out.stdout)
    assert exp["methods"] == ["STOC2", "HYBRID"] and exp["state"] == "finished"


@pytest.mark.parametrize("args,needle", [
    (["submit", "--task", "moonwalk", "--method", "STOC2"], "task: unknown task"),
    (["submit", "--task", "HILL", "--method", "STOC2", "--budget", "200000"], "budget: must be at most 100000"),
    (["watch", "999999"], "404"),
    (["download", "999999"], "404"),
    (["download", "1", "--out", "/"], "is a directory"),
])
def test_the_cli_reports_the_servers_refusals_in_one_line(server, args, needle):
    out = cli(*args, server=server, timeout=60)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr, out.stderr


def test_a_wrong_token_and_no_server_are_one_line_errors(server):
    out = subprocess.run([sys.executable, "-m", "stepstone", "submit", "--task", "HILL", "--method", "STOC2",
                          "--server", server, "--token", "wrong"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "401" in out.stderr and "--token" in out.stderr
    out = subprocess.run([sys.executable, "-m", "stepstone", "watch", "1"], capture_output=True, text=True,
                         timeout=60, env={"PATH": "/usr/bin:/bin", "STEPSTONE_SERVER": f"http://127.0.0.1:{free_port()}"})
    assert out.returncode == 2 and "cannot reach the Stepstone server" in out.stderr, out.stderr
