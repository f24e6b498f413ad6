"""The HTTP API against a real storage and a real runner (in-process evaluator)."""

import json
import time

import pytest
from fastapi.testclient import TestClient

from stepstone.evaluation import BatchedEvaluator
from stepstone_service.api.app import create_app
from stepstone_service.runner import Runner
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage


@pytest.fixture
def app_parts(tmp_path):
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'api.db'}", embedded_runner=False, poll_s=0.05,
                        max_budget=5000)
    storage = Storage(settings.database_url)
    yield settings, storage
    storage.close()


@pytest.fixture
def client(app_parts):
    settings, storage = app_parts
    with TestClient(create_app(settings, storage=storage)) as c:
        yield c


@pytest.fixture
def runner(app_parts):
    _, storage = app_parts
    r = Runner(storage, BatchedEvaluator(), max_jobs=2, lease_s=10, poll_s=0.05).start()
    yield r
    r.stop()


def _wait(client, job_id, states=("finished", "failed", "cancelled"), timeout=240):
    deadline = time.time() + timeout
    while time.time() < deadline:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["state"] in states:
            return job
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} still {job['state']}")


def _sse(client, url, headers=None):
    events = []
    with client.stream("GET", url, headers=headers or {}) as resp:
        assert resp.status_code == 200
        current = {}
        for line in resp.iter_lines():
            if not line:
                if current:
                    events.append(current)
                    if current.get("event") == "end":
                        break
                current = {}
                continue
            if line.startswith(":"):  # a comment (keep-alive ping)
                continue
            key, _, value = line.partition(":")
            current[key] = value.strip()
    return events


def test_catalogue(client):
    tasks = client.get("/api/tasks").json()
    assert [t["name"] for t in tasks] == ["STEPUP", "STEPOVER", "PUSH", "HILL", "ICE"]
    hill = client.get("/api/tasks/hill").json()
    assert hill["gamma_unit"] == "deg" and len(hill["parameters"]) == 12
    assert client.get("/api/tasks/moon").status_code == 404
    methods = {m["name"]: m for m in client.get("/api/methods").json()}
    assert set(methods) == {"GRAD", "HYBRID", "STOC1", "STOC2", "STOC3", "CMA"} and not methods["CMA"]["paper"]


def test_health_ready_and_docs(client):
    assert client.get("/health").json() == {"status": "ok"}
    assert client.get("/ready").json()["ready"] is True
    assert client.get("/openapi.json").json()["info"]["title"] == "Stepstone"
    assert client.get("/docs").status_code == 200


@pytest.mark.parametrize("body,loc", [
    ({"task": "HILL", "method": "STOC9"}, ["body", "method"]),
    ({"task": "MOON", "method": "GRAD"}, ["body", "task"]),
    ({"task": "HILL", "method": "GRAD", "budget": 0}, ["body", "budget"]),
    ({"task": "HILL", "method": "GRAD", "budget": 999999}, ["body", "budget"]),
    ({"task": "HILL", "method": "GRAD", "seed": -1}, ["body", "seed"]),
    ({"task": "HILL", "method": "GRAD", "options": {"gamma_target": 90}}, ["body", "options", "gamma_target"]),
    ({"task": "ICE", "method": "GRAD", "options": {"delta_gamma": 0.03}}, ["body", "options", "delta_gamma"]),
    ({"task": "HILL", "method": "GRAD", "options": {"window_scale": -1}}, ["body", "options", "window_scale"]),
    ({"task": "HILL", "method": "GRAD", "options": {"model_file": "/etc/passwd"}}, ["body", "options", "model_file"]),
    ({"task": "HILL", "method": "GRAD", "character": "robot"}, ["body", "character"]),
])
def test_bad_job_requests_name_the_field(client, body, loc):
    resp = client.post("/api/jobs", json=body)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert any(d["loc"] == loc and d["msg"] for d in detail), detail
    assert client.get("/api/jobs").json()["count"] == 0  # nothing was stored


def test_malformed_bodies_and_caps(client):
    assert client.post("/api/jobs", content=b"{not json", headers={"content-type": "application/json"}
                       ).status_code == 422
    big = {"task": "HILL", "method": "GRAD", "pad": "x" * 70_000}
    assert client.post("/api/jobs", json=big).status_code == 413
    assert client.post("/api/experiments", json={"task": "HILL", "methods": ["GRAD", "grad"]}).status_code == 422
    assert client.get("/api/jobs?limit=0").status_code == 422
    assert client.get("/api/jobs/12345").status_code == 404
    assert client.get("/api/jobs/abc").status_code == 422


def test_token_guards_every_state_change(app_parts):
    settings, storage = app_parts
    guarded = settings.model_copy(update={"api_token": "s3cret"})
    with TestClient(create_app(guarded, storage=storage)) as c:
        body = {"task": "HILL", "method": "GRAD", "budget": 10}
        assert c.post("/api/jobs", json=body).status_code == 401
        assert c.post("/api/jobs", json=body, headers={"Authorization": "Bearer wrong"}).status_code == 401
        ok = c.post("/api/jobs", json=body, headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 201
        assert c.post(f"/api/jobs/{ok.json()['id']}/cancel", json={}).status_code == 401
        assert c.get("/api/jobs").status_code == 200  # reads stay open


def test_a_job_runs_streams_and_downloads(client, runner):
    resp = client.post("/api/jobs", json={"task": "hill", "method": "stoc2", "budget": 120, "seed": 1,
                                          "options": {"batch_size": 8, "robustness_runs": 4}})
    assert resp.status_code == 201
    job = resp.json()
    assert job["state"] == "queued" and job["task"] == "HILL" and job["gamma_target"] == 30.0
    done = _wait(client, job["id"])
    assert done["state"] == "finished" and done["stop_reason"] in ("reached target", "budget spent")
    assert done["evaluations"] <= 120 and done["gamma_reached"] > 3
    assert 0 <= done["final"]["robustness"]["share"] <= 1

    events = _sse(client, f"/api/jobs/{job['id']}/events")
    kinds = [e.get("event") for e in events]
    assert kinds[0] == "state" and kinds[-1] == "end" and "point" in kinds
    points = [json.loads(e["data"])["point"] for e in events if e["event"] == "point"]
    assert [p["seq"] for p in points] == list(range(done["points_count"]))
    # resume the stream from the middle with Last-Event-ID
    middle = events[len(events) // 2]["id"]
    rest = _sse(client, f"/api/jobs/{job['id']}/events", headers={"Last-Event-ID": middle})
    assert [e.get("id") for e in rest[:-1]] == [e.get("id") for e in events if e.get("id") and
                                                int(e["id"]) > int(middle)]

    inc = client.get(f"/api/jobs/{job['id']}/points?after=2").json()
    assert inc["data"][0]["seq"] == 3 and inc["last_seq"] == done["points_count"] - 1

    path = client.get(f"/api/jobs/{job['id']}/path")
    assert "attachment" in path.headers["content-disposition"]
    doc = path.json()
    assert doc["schema"] == "stepstone.path/2" and doc["task"] == "HILL" and doc["method"] == "STOC2"
    assert len(doc["points"]) == done["points_count"] and doc["stop_reason"] == done["stop_reason"]
    assert {p["name"] for p in doc["parameters"]} == set(doc["theta0"]) and doc["versions"]["mujoco"]

    g = doc["points"][1]["gamma"] / 2
    ctrl = client.get(f"/api/jobs/{job['id']}/controller", params={"gamma": g}).json()
    t0, t1 = doc["points"][0]["theta"], doc["points"][1]["theta"]
    w = g / doc["points"][1]["gamma"]
    assert ctrl["theta"]["s0_swing_hip"] == pytest.approx((1 - w) * t0["s0_swing_hip"] + w * t1["s0_swing_hip"])
    bad = client.get(f"/api/jobs/{job['id']}/controller", params={"gamma": 99})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "gamma"]

    motion = client.get(f"/api/jobs/{job['id']}/motion", params={"gamma": g}).json()
    assert motion["fps"] == 30 and len(motion["frames"]) > 30
    assert len(motion["frames"][0]) == len(motion["moving"]) and motion["result"]["failed"] is False


def test_cancel_stops_a_running_job_and_resume_finishes_it(client, runner):
    job = client.post("/api/jobs", json={"task": "STEPUP", "method": "STOC1", "budget": 400, "seed": 2,
                                         "options": {"batch_size": 4, "robustness_runs": 0}}).json()
    _wait(client, job["id"], states=("running",), timeout=60)
    while client.get(f"/api/jobs/{job['id']}").json()["points_count"] < 2:
        time.sleep(0.1)
    assert client.post(f"/api/jobs/{job['id']}/cancel", json={}).json()["cancel_requested"] is True
    cancelled = _wait(client, job["id"], timeout=120)
    assert cancelled["state"] == "cancelled" and cancelled["evaluations"] < 400
    assert client.post(f"/api/jobs/{job['id']}/cancel", json={}).status_code == 409
    resumed = client.post(f"/api/jobs/{job['id']}/resume", json={})
    assert resumed.status_code == 200 and resumed.json()["state"] == "queued"
    finished = _wait(client, job["id"], timeout=300)
    assert finished["state"] == "finished" and finished["evaluations"] >= cancelled["evaluations"]


def test_an_experiment_is_one_object(client, runner):
    resp = client.post("/api/experiments", json={"task": "HILL", "methods": ["stoc2", "STOC3"], "budget": 40,
                                                 "seed": 0, "options": {"robustness_runs": 0}})
    assert resp.status_code == 201
    exp = resp.json()
    assert [j["method"] for j in exp["jobs"]] == ["STOC2", "STOC3"] and exp["state"] == "queued"
    events = _sse(client, f"/api/experiments/{exp['id']}/events")
    assert {json.loads(e["data"])["job"]["method"] for e in events if e["event"] == "point"} == {"STOC2", "STOC3"}
    done = client.get(f"/api/experiments/{exp['id']}").json()
    assert done["state"] == "finished" and all(j["state"] == "finished" for j in done["jobs"])
    listed = client.get("/api/jobs", params={"experiment_id": exp["id"]}).json()
    assert listed["count"] == 2


def test_a_3d_job_runs_through_the_api(client, runner):
    """The 3D character through the same API: catalogue, a short job, its path and its 3D replay."""
    chars = {c["name"] for c in client.get("/api/characters").json()}
    assert chars == {"planar", "3d"}
    hill3d = client.get("/api/tasks/hill?character=3d").json()
    assert hill3d["character"] == "3d" and len(hill3d["parameters"]) == 12
    # the 3D HILL runs the lighter 2 ms model with held feet (#15) and legs that collide, the planar
    # one its character's own
    assert hill3d["physics"] == {"timestep_s": 0.002, "foot_condim": None, "torsion_scale": 1.5,
                                 "leg_contacts": True}
    assert client.get("/api/tasks/hill").json()["physics"] == {"timestep_s": None, "foot_condim": None}
    assert len(client.get("/api/tasks/stepup?character=3d").json()["parameters"]) == 40
    bad = client.get("/api/tasks?character=robot")
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "character"]
    made = client.post("/api/jobs", json={"task": "HILL", "method": "STOC2", "budget": 24, "seed": 0,
                                          "character": "3d", "options": {"robustness_runs": 2}})
    assert made.status_code == 201, made.text
    job = _wait(client, made.json()["id"], timeout=600)
    assert job["state"] == "finished" and job["character"] == "3d" and job["evaluations"] <= 24
    path = client.get(f"/api/jobs/{job['id']}/path").json()
    assert path["character"] == "3d" and len(path["parameters"]) == 12
    assert [p["name"] for p in path["parameters"]] == [p["name"] for p in hill3d["parameters"]]
    motion = client.get(f"/api/jobs/{job['id']}/motion", params={"gamma": path["points"][-1]["gamma"]}).json()
    assert motion["view"] == "3d" and motion["character"] == "3d"
    assert all(len(pose) == 7 for pose in motion["frames"][0])  # x, y, z and a quaternion per geom
    assert motion["result"]["failed"] is False


def test_a_job_records_its_model_and_is_not_replayed_or_resumed_under_another(client, runner, app_parts):
    """A job's controllers were tuned on its task's model and this version's controller: the runner
    records both, the path document names them, and a job recorded under another controller (a
    runner of another version) is neither replayed (409) nor resumed (it fails, saying why),
    while its download still says what it was adapted under."""
    from sqlalchemy import update

    from stepstone import tasks
    from stepstone_service.models import Job

    _, storage = app_parts
    made = client.post("/api/jobs", json={"task": "HILL", "method": "STOC2", "budget": 24, "seed": 0,
                                          "options": {"robustness_runs": 0}}).json()
    job = _wait(client, made["id"])
    assert job["state"] == "finished" and job["stop_reason"] == "budget spent"
    now = tasks.model_stamp("HILL", "planar")
    assert job["model"] == now and now["controller"]["constants"]["kp_torso"] > 0
    doc = client.get(f"/api/jobs/{job['id']}/path").json()
    assert (doc["physics"], doc["controller"]) == (now["physics"], now["controller"])
    assert client.get(f"/api/jobs/{job['id']}/controller", params={"gamma": 0.5}).status_code == 200

    other = {**now["controller"], "revision": now["controller"]["revision"] + 1,
             "constants": {**now["controller"]["constants"], "kp_torso": 900.0}}
    def store_model(model):  # as a runner of another version would have (with its event: the API caches on them)
        with storage._writing() as s:
            s.execute(update(Job).where(Job.id == job["id"]).values(model=model))
            storage._event(s, s.get(Job, job["id"]), "state")

    store_model({**now, "controller": other})
    refused = client.get(f"/api/jobs/{job['id']}/controller", params={"gamma": 0.5})
    assert refused.status_code == 409
    msg = refused.json()["detail"][0]["msg"]
    assert "another controller" in msg and "kp_torso 900.0 -> 1000.0" in msg and "run the job again" in msg
    assert client.get(f"/api/jobs/{job['id']}/motion", params={"gamma": 0.5}).status_code == 409
    assert client.get(f"/api/jobs/{job['id']}/path").json()["controller"] == other  # says what it was tuned under

    resumed = client.post(f"/api/jobs/{job['id']}/resume", json={"budget": 48})
    assert resumed.status_code == 409 and "does not resume here" in resumed.json()["detail"][0]["msg"]
    with storage._writing() as s:  # queued again by another version's server: this runner does not resume it
        s.execute(update(Job).where(Job.id == job["id"]).values(state="queued", budget=48))
        storage._event(s, s.get(Job, job["id"]), "state")
    failed = _wait(client, job["id"], states=("failed",), timeout=60)
    assert "not resumed by a runner of another model" in failed["failure_reason"]
    assert failed["evaluations"] == job["evaluations"] and failed["points_count"] == job["points_count"]

    store_model(None)  # a job stored before jobs recorded their model
    old = client.get(f"/api/jobs/{job['id']}/path").json()
    assert "physics" not in old and "controller" not in old  # claims no model it cannot vouch for
    assert client.get(f"/api/jobs/{job['id']}/controller", params={"gamma": 0.5}).status_code == 200
