"""Runner names of any length, bad input that must not reach the database, the validated job and
experiment lists and cancelling an experiment: the API over a real storage, on SQLite and PostgreSQL."""

import json

import pytest
from fastapi.testclient import TestClient

from stepstone.runspec import ExperimentSpec, RunSpec
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings

OWNER = ("runner-" + "h" * 300)[:286] + ":4242:0123abcd"  # 300 characters: hostname:pid:uuid on a long hostname


def _point(seq):
    return {"seq": seq, "gamma": float(seq), "theta": {"a": 1.0}, "f": 0.5, "terms": {}, "evaluations": seq,
            "simulations": seq, "wall_s": 0.1, "kind": "advance"}


def _job(storage, task="HILL", method="GRAD", character="planar"):
    return storage.create_job(RunSpec(task=task, method=method, character=character, budget=50, seed=0))


def _claim(storage, job_id, owner="r"):
    """Claim `job_id`, which must be the oldest claimable job."""
    got = storage.claim_job(owner, lease_s=60)
    assert got is not None and got[0].id == job_id
    return got[0]


def _finish(storage, job_id, state="finished", owner="r"):
    _claim(storage, job_id, owner)
    assert storage.finish_job(job_id, owner, state=state, stop_reason="reached target" if state == "finished" else None)


@pytest.fixture
def client(storage):
    settings = Settings(database_url=storage.url, embedded_runner=False, examples=False, poll_s=0.01)
    with TestClient(create_app(settings, storage=storage)) as c:
        yield c


def _sse(client, url, headers=None):
    with client.stream("GET", url, headers=headers or {}) as resp:
        if resp.status_code != 200:
            resp.read()
            return resp, []
        events, current = [], {}
        for line in resp.iter_lines():
            if not line:
                if current:
                    events.append(current)
                current = {}
            elif not line.startswith(":"):
                key, _, value = line.partition(":")
                current[key] = value.strip()
        return resp, events


def _loc(resp):
    return [d["loc"] for d in resp.json()["detail"]]


# --- 2. runner names of any length


def test_a_runner_with_a_300_character_name_claims_writes_and_finishes(storage):
    assert len(OWNER) == 300
    job = _job(storage)
    got = storage.claim_job(OWNER, lease_s=60)
    assert got is not None and got[0].id == job.id and storage.get_job(job.id).lease_owner == OWNER
    assert storage.renew_leases(OWNER, [job.id], lease_s=60) == {job.id}
    assert storage.record_step(job.id, OWNER, points=[_point(0)], progress={"gamma_reached": 1.0}, checkpoint={},
                               lease_s=60)
    assert not storage.record_step(job.id, OWNER[:-1], points=[_point(1)], progress={}, checkpoint={}, lease_s=60)
    assert storage.finish_job(job.id, OWNER, state="finished", stop_reason="reached target")
    assert storage.get_job(job.id).state == "finished"


# --- 3. bad input is a 4xx, never a 500


@pytest.mark.parametrize("param", ["task", "state", "method", "character", "sort"])
def test_a_nul_in_a_list_filter_is_a_422_naming_it(client, param):
    for url in ("/api/jobs", "/api/experiments"):
        resp = client.get(f"{url}?{param}=%00")
        assert resp.status_code == 422 and _loc(resp) == [["query", param]], resp.text
        assert "known:" in resp.json()["detail"][0]["msg"]


def test_points_after_is_bounded_by_the_seq_column(client, storage):
    job = _job(storage)
    _claim(storage, job.id)
    storage.record_step(job.id, "r", points=[_point(0), _point(1)], progress={}, checkpoint={}, lease_s=60)
    assert client.get(f"/api/jobs/{job.id}/points?after=2147483647").json()["data"] == []
    for after in (2**31, 2**63 - 1):
        resp = client.get(f"/api/jobs/{job.id}/points?after={after}")
        assert resp.status_code == 422 and _loc(resp) == [["query", "after"]]
    assert [p["seq"] for p in client.get(f"/api/jobs/{job.id}/points?after=0").json()["data"]] == [1]


@pytest.mark.parametrize("header", ["²", "١٢", str(10**25), "9223372036854775808", "-1", "1e3", "12a", "9" * 5000])
def test_a_last_event_id_that_is_no_event_id_is_a_422(client, storage, header):
    job = _job(storage)
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD"], budget=10, seed=0))
    raw = header.encode("latin-1") if max(map(ord, header)) < 256 else header.encode()  # "²" arrives as "²"
    for url in (f"/api/jobs/{job.id}/events", f"/api/experiments/{exp.id}/events"):
        resp, _ = _sse(client, url, headers={"Last-Event-ID": raw})
        assert resp.status_code == 422, resp.text
        assert _loc(resp) == [["header", "last-event-id"]]


def test_a_good_last_event_id_resumes_after_it(client, storage):
    job = _job(storage)
    _finish(storage, job.id)
    ids = [e.id for e in storage.events(job_id=job.id)]
    assert len(ids) == 3  # created, claimed, finished
    for header, expect in (("", ids), ("  ", ids), (str(ids[0]), ids[1:]), (f" {ids[1]} ", ids[2:]),
                           (str(2**63 - 1), [])):
        resp, events = _sse(client, f"/api/jobs/{job.id}/events", headers={"Last-Event-ID": header})
        assert resp.status_code == 200
        assert [int(e["id"]) for e in events if e.get("event") != "end"] == expect
        assert events[-1]["event"] == "end"
    # the later of ?after= and the header wins
    _, events = _sse(client, f"/api/jobs/{job.id}/events?after={ids[1]}", headers={"Last-Event-ID": str(ids[0])})
    assert [int(e["id"]) for e in events if e.get("event") != "end"] == ids[2:]


# --- 4. the job list: validated filters, sort and paging


def test_the_job_list_filters_by_each_name_in_any_case(client, storage):
    a = _job(storage, "HILL", "GRAD")
    _claim(storage, a.id)  # running
    b = _job(storage, "STEPUP", "STOC2", "3d")
    _finish(storage, b.id)
    c = _job(storage, "HILL", "CMA", "3d")  # queued
    exp = storage.create_experiment(ExperimentSpec(task="ICE", methods=["GRAD", "CMA"], budget=10, seed=0))

    def ids(**params):
        resp = client.get("/api/jobs", params=params)
        assert resp.status_code == 200, resp.text
        return [j["id"] for j in resp.json()["data"]]

    assert ids() == [*reversed(exp.job_ids), c.id, b.id, a.id]
    assert ids(state="RUNNING") == [a.id] and ids(state="finished") == [b.id]
    assert ids(task="hill") == [c.id, a.id] and ids(method="cma") == [exp.job_ids[1], c.id]
    assert ids(character="3D") == [c.id, b.id] and ids(character="planar") == [*reversed(exp.job_ids), a.id]
    assert ids(character="3d", task="Hill", state="queued", method="Cma") == [c.id]
    assert ids(experiment_id=exp.id, method="grad") == [exp.job_ids[0]]
    assert ids(state="", task="") == ids()  # empty is no filter
    for param, value, known in (("state", "done", "queued, running, finished, failed, cancelled"),
                                ("task", "MOON", "STEPUP"), ("method", "STOC9", "CMA"),
                                ("character", "robot", "planar, 3d"), ("sort", "age", "-created_at")):
        resp = client.get("/api/jobs", params={param: value})
        assert resp.status_code == 422 and _loc(resp) == [["query", param]]
        msg = resp.json()["detail"][0]["msg"]
        assert repr(value) in msg and known in msg, msg


def test_the_job_list_sorts_and_pages_with_the_count(client, storage):
    made = [_job(storage).id for _ in range(7)]
    for sort, expect in (("-created_at", made[::-1]), ("created_at", made), ("id", made), ("-id", made[::-1]),
                         ("-CREATED_AT", made[::-1])):
        assert [j["id"] for j in client.get("/api/jobs", params={"sort": sort}).json()["data"]] == expect
    pages = [client.get("/api/jobs", params={"limit": 3, "offset": o, "sort": "id"}).json() for o in (0, 3, 6, 9)]
    assert [[j["id"] for j in p["data"]] for p in pages] == [made[:3], made[3:6], made[6:], []]
    assert {(p["count"], p["limit"]) for p in pages} == {(7, 3)} and [p["offset"] for p in pages] == [0, 3, 6, 9]


# --- the experiment list: the same filters, the state derived from the jobs'


def test_the_experiment_list_filters_by_its_state_as_shown(client, storage):
    def exp(methods, task="HILL", character="planar"):
        return storage.create_experiment(ExperimentSpec(task=task, methods=methods, budget=10, seed=0,
                                                        character=character))

    finished = exp(["GRAD", "STOC2"])
    for j in finished.job_ids:
        _finish(storage, j)
    failed = exp(["GRAD", "STOC2"], task="ICE")
    _finish(storage, failed.job_ids[0], "failed")
    _finish(storage, failed.job_ids[1])
    cancelled = exp(["GRAD"], task="PUSH", character="3d")
    storage.cancel_experiment(cancelled.id)
    part_cancelled = exp(["GRAD", "STOC2"])  # one cancelled, one finished: finished
    storage.request_cancel(part_cancelled.job_ids[1])
    _finish(storage, part_cancelled.job_ids[0])
    running = exp(["CMA", "STOC3"], character="3d")
    _finish(storage, running.job_ids[0])
    _claim(storage, running.job_ids[1])
    queued = exp(["GRAD", "CMA"])  # one cancelled, one queued: queued
    storage.request_cancel(queued.job_ids[0])

    def ids(**params):
        resp = client.get("/api/experiments", params=params)
        assert resp.status_code == 200, resp.text
        return resp.json()["data"], resp.json()["count"]

    everything, total = ids(sort="id")
    assert total == 6
    shown = {e["id"]: e["state"] for e in everything}
    assert shown == {finished.id: "finished", failed.id: "failed", cancelled.id: "cancelled",
                     part_cancelled.id: "finished", running.id: "running", queued.id: "queued"}
    for state in ("queued", "running", "finished", "failed", "cancelled"):
        data, count = ids(state=state.upper(), sort="id")
        assert [e["id"] for e in data] == [i for i, s in shown.items() if s == state] and count == len(data)
    assert [e["id"] for e in ids(method="cma")[0]] == [queued.id, running.id]
    assert [e["id"] for e in ids(character="3d", sort="created_at")[0]] == [cancelled.id, running.id]
    assert [e["id"] for e in ids(task="hill", state="finished")[0]] == [part_cancelled.id, finished.id]
    page = client.get("/api/experiments", params={"limit": 2, "offset": 2, "sort": "id"}).json()
    assert [e["id"] for e in page["data"]] == [cancelled.id, part_cancelled.id] and page["count"] == 6
    resp = client.get("/api/experiments", params={"method": "STOC9"})
    assert resp.status_code == 422 and _loc(resp) == [["query", "method"]]


# --- cancelling an experiment


def test_an_experiment_is_cancelled_as_a_whole(client, storage):
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD", "STOC2", "CMA"], budget=10, seed=0))
    done, running, queued = exp.job_ids
    _finish(storage, done)
    _claim(storage, running, "runner-1")
    last = storage.events(experiment_id=exp.id)[-1].id

    resp = client.post(f"/api/experiments/{exp.id}/cancel", json={})
    assert resp.status_code == 200, resp.text
    jobs = {j["id"]: j for j in resp.json()["jobs"]}
    assert jobs[done]["state"] == "finished" and not jobs[done]["cancel_requested"]
    assert jobs[running]["state"] == "running" and jobs[running]["cancel_requested"]  # at its next step
    assert jobs[queued]["state"] == "cancelled" and jobs[queued]["stop_reason"] == "cancelled"
    # one event per job it changed: the running one flagged (so cached reads see it), the queued one cancelled
    assert [(e.job_id, e.type, e.data["job"]["state"]) for e in storage.events(experiment_id=exp.id, after=last)] \
        == [(running, "state", "running"), (queued, "state", "cancelled")]
    assert storage.is_cancel_requested(running)
    assert client.post(f"/api/experiments/{exp.id}/cancel", json={}).status_code == 200  # still running

    assert storage.finish_job(running, "runner-1", state="cancelled", stop_reason="cancelled")  # the runner stops
    resp = client.post(f"/api/experiments/{exp.id}/cancel", json={})
    assert resp.status_code == 409 and "no queued or running job" in json.dumps(resp.json())
    assert client.get(f"/api/experiments/{exp.id}").json()["state"] == "finished"  # one job did finish
    assert client.post("/api/experiments/999999/cancel", json={}).status_code == 404


def test_cancelling_an_experiment_needs_the_token(storage):
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD"], budget=10, seed=0))
    settings = Settings(database_url=storage.url, embedded_runner=False, examples=False, api_token="s3cret")
    with TestClient(create_app(settings, storage=storage)) as c:
        assert c.post(f"/api/experiments/{exp.id}/cancel", json={}).status_code == 401
        assert storage.get_job(exp.job_ids[0]).state == "queued"
        ok = c.post(f"/api/experiments/{exp.id}/cancel", json={}, headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200 and ok.json()["state"] == "cancelled"
