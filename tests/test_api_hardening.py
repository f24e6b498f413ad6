"""The API's caps, guards, error shape and OpenAPI schema (docs/api.md): a body cap that holds for
chunked bodies, resume under create's budget rules, a cap on queued work, bounded motion
simulations, a cap on open streams, strict numbers, the token on every write, allowed hosts,
JSON-only writes, one error shape, and an OpenAPI schema that says what the API does."""

from __future__ import annotations

import asyncio
import json
import select
import socket
import threading
import time
from pathlib import Path

import httpx
import jsonschema
import pytest
import uvicorn
from fastapi.testclient import TestClient

from stepstone.runspec import RunSpec
from stepstone.tasks import get_task
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

ROOT = Path(__file__).resolve().parents[1]
JOB = {"task": "HILL", "method": "GRAD", "budget": 10}
TOKEN = {"Authorization": "Bearer s3cret"}


def _settings(url, **extra):
    return Settings(database_url=url, embedded_runner=False, examples=False, poll_s=0.05, max_budget=5000, **extra)


def _client(storage, **extra):
    return TestClient(create_app(_settings(storage.url, **extra), storage=storage))


@pytest.fixture
def sqlite_storage(tmp_path):
    s = Storage(f"sqlite:///{tmp_path / 'api.db'}")
    yield s
    s.close()


def _job_in(storage, state, *, budget=100, evaluations=0, stop_reason=None, points=0):
    """A job in the given state, having spent `evaluations` (and with `points` path points)."""
    job = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=budget, seed=0).check())
    if state == "queued":
        return job
    claimed, _ = storage.claim_job("t", lease_s=3600)
    assert claimed.id == job.id
    theta = get_task("HILL").named(get_task("HILL").theta0())
    storage.record_step(job.id, "t", lease_s=3600, checkpoint={}, progress={"evaluations": evaluations}, points=[
        {"seq": i, "gamma": float(i), "theta": theta, "f": 0.1, "terms": {}, "evaluations": i + 1,
         "simulations": i + 1, "wall_s": 0.0, "kind": "advance"} for i in range(points)])
    if state != "running":
        storage.finish_job(job.id, "t", state=state, stop_reason=stop_reason)
    return storage.get_job(job.id)


def _one_shape(resp, status, type_=None):
    assert resp.status_code == status, (resp.status_code, resp.text)
    body = resp.json()
    assert set(body) == {"detail"} and isinstance(body["detail"], list) and body["detail"], body
    for item in body["detail"]:
        assert set(item) == {"type", "loc", "msg"} and isinstance(item["loc"], list) and item["msg"], item
    if type_ is not None:
        assert body["detail"][0]["type"] == type_, body
    return body["detail"]


# --- a live server (uvicorn in a thread), for what only real sockets show


@pytest.fixture
def live(tmp_path):
    storage = Storage(f"sqlite:///{tmp_path / 'live.db'}")
    app = create_app(_settings(storage.url, max_streams=1, api_token="s3cret"), storage=storage)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "the server did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", port, app, storage
    server.should_exit = True
    thread.join(10)
    storage.close()


def test_a_chunked_body_is_cut_off_at_the_cap_before_the_token_check(live):
    """A body with no Content-Length (chunked) is counted as it arrives: a 413 once past the cap,
    ahead of the token check, and the server stops reading (it does not wait for the 50 MB)."""
    _, port, _, _ = live
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(b"POST /api/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Transfer-Encoding: chunked\r\nAuthorization: Bearer wrong\r\n\r\n")
        chunk, sent, answered = b"x" * 65_536, 0, False
        try:
            while sent < 50_000_000:
                sock.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
                sent += len(chunk)
                if select.select([sock], [], [], 0)[0]:
                    answered = True
                    break
        except (BrokenPipeError, ConnectionResetError):
            answered = True
        assert answered and sent < 50_000_000, sent
        data = b""
        while b"\r\n\r\n" not in data or len(data.split(b"\r\n\r\n", 1)[1]) < _length(data):
            more = sock.recv(65_536)
            assert more, data
            data += more
    head, body = data.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 413"), head
    assert json.loads(body)["detail"][0]["type"] == "too_large"


def _length(data: bytes) -> int:
    for line in data.split(b"\r\n\r\n", 1)[0].split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return int(line.split(b":", 1)[1])
    return 0


def test_the_body_limit_reads_no_more_than_the_cap(sqlite_storage):
    """At the ASGI level: however the body comes (no Content-Length), the app pulls at most
    cap + one chunk of it before answering 413."""
    app = create_app(_settings(sqlite_storage.url, max_body_bytes=10_000), storage=sqlite_storage)
    pulled, sent = [], []

    async def receive():
        pulled.append(1)
        return {"type": "http.request", "body": b"x" * 1000, "more_body": len(pulled) < 5000}  # 5 MB

    async def send(message):
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST", "scheme": "http",
             "path": "/api/jobs", "raw_path": b"/api/jobs", "query_string": b"", "root_path": "",
             "headers": [(b"host", b"testserver"), (b"content-type", b"application/json"),
                         (b"transfer-encoding", b"chunked")], "client": ("127.0.0.1", 1), "server": ("t", 80)}
    asyncio.run(app(scope, receive, send))
    assert sent[0]["status"] == 413 and len(pulled) == 11
    # a declared Content-Length over the cap is refused without reading anything
    pulled.clear(), sent.clear()
    scope["headers"] = [(b"host", b"testserver"), (b"content-type", b"application/json"),
                        (b"content-length", b"10001")]
    asyncio.run(app(scope, receive, send))
    assert sent[0]["status"] == 413 and not pulled


def test_open_streams_are_capped(live):
    base, _, app, storage = live
    job = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=10).check())  # queued: never ends here
    url = f"{base}/api/jobs/{job.id}/events"
    with httpx.Client(timeout=10) as c:
        with c.stream("GET", url) as first:
            assert first.status_code == 200 and first.headers["content-type"].startswith("text/event-stream")
            with c.stream("GET", url) as second:  # (a stream, so that without a cap this cannot hang)
                assert second.status_code == 503
                second.read()
            _one_shape(second, 503, "busy")
            assert int(second.headers["retry-after"]) > 0
            assert c.get(f"{base}/health").status_code == 200  # other requests are not held up
        deadline = time.monotonic() + 10  # the first stream closed: its slot comes back
        while True:
            with c.stream("GET", url) as again:
                if again.status_code == 200:
                    break
            assert time.monotonic() < deadline, "the closed stream's slot never came back"
            time.sleep(0.1)


# --- resume: the budget rules a new job has, and no resume that can change nothing


@pytest.mark.parametrize("state,stop_reason,evaluations,budget,status", [
    ("cancelled", "cancelled", 40, None, 200),
    ("cancelled", "cancelled", 40, 41, 200),
    ("cancelled", "cancelled", 40, 60, 200),  # smaller than the old budget, larger than spent: fine
    ("cancelled", "cancelled", 40, 40, 409),  # not larger than spent
    ("cancelled", "cancelled", 40, 10, 409),
    ("failed", None, 40, None, 200),
    ("finished", "budget spent", 100, None, 409),  # would stop again at once
    ("finished", "budget spent", 100, 100, 409),
    ("finished", "budget spent", 100, 150, 200),
    ("finished", "reached target", 60, 500, 409),  # more budget changes nothing
    ("finished", "stalled", 60, None, 409),
    ("cancelled", "cancelled", 40, 5001, 422),  # over the server's cap (max_budget=5000)
    ("cancelled", "cancelled", 40, 2_000_000, 422),  # over MAX_BUDGET
    ("cancelled", "cancelled", 40, True, 422),  # strict: a boolean is not a budget
    ("cancelled", "cancelled", 40, "60", 422),
    ("cancelled", "cancelled", 40, 60.0, 422),
])
def test_resume_keeps_the_budget_rules(storage, state, stop_reason, evaluations, budget, status):
    job = _job_in(storage, state, evaluations=evaluations, stop_reason=stop_reason)
    with _client(storage) as c:
        resp = c.post(f"/api/jobs/{job.id}/resume", json={} if budget is None else {"budget": budget})
        if status == 200:
            assert resp.status_code == 200, resp.text
            assert resp.json()["state"] == "queued" and resp.json()["budget"] == (budget or job.budget)
        else:
            detail = _one_shape(resp, status)
            if budget is not None and status == 422:
                assert detail[0]["loc"] == ["body", "budget"]
            assert storage.get_job(job.id).state == state and storage.get_job(job.id).budget == job.budget


def test_an_active_job_does_not_resume(sqlite_storage):
    queued = _job_in(sqlite_storage, "queued")
    with _client(sqlite_storage) as c:
        _one_shape(c.post(f"/api/jobs/{queued.id}/resume", json={"budget": 500}), 409, "conflict")


# --- the queue: a cap on the evaluations waiting to run, server-wide


def test_queued_evaluations_are_capped(storage):
    with _client(storage, max_queued_evaluations=1000) as c:
        assert c.post("/api/jobs", json={**JOB, "budget": 600}).status_code == 201
        full = c.post("/api/jobs", json={**JOB, "budget": 500})
        detail = _one_shape(full, 429, "queue_full")
        assert detail[0]["loc"] == ["body", "budget"] and int(full.headers["retry-after"]) > 0
        assert c.post("/api/jobs", json={**JOB, "budget": 400}).status_code == 201  # exactly full
        exp = {"task": "HILL", "methods": ["GRAD", "STOC2"], "budget": 1}  # 2 evaluations
        _one_shape(c.post("/api/experiments", json=exp), 429, "queue_full")
        _one_shape(c.post("/api/jobs", json={**JOB, "budget": 1001}), 422)  # alone over the cap: never fits
        assert storage.queued_evaluations() == 1000
        # running jobs count what they have left; a cancelled job frees its room
        first = c.get("/api/jobs").json()["data"][-1]
        assert c.post(f"/api/jobs/{first['id']}/cancel", json={}).status_code == 200
        assert storage.queued_evaluations() == 400
        assert c.post("/api/experiments", json={**exp, "budget": 300}).status_code == 201
        # a resume adds what it would spend
        _one_shape(c.post(f"/api/jobs/{first['id']}/resume", json={}), 429, "queue_full")


def test_a_running_job_counts_what_it_has_left(storage):
    job = _job_in(storage, "running", budget=100, evaluations=30)
    assert job.state == "running" and storage.queued_evaluations() == 70
    _job_in(storage, "finished", budget=100, evaluations=100, stop_reason="budget spent")
    assert storage.queued_evaluations() == 70


# --- motion: the token, and a bound on simulations at once


def test_motion_needs_the_token_and_is_bounded(sqlite_storage):
    job = _job_in(sqlite_storage, "finished", evaluations=3, stop_reason="reached target", points=3)
    with _client(sqlite_storage, api_token="s3cret") as c:
        url = f"/api/jobs/{job.id}/motion"
        _one_shape(c.get(url, params={"gamma": 0.5}), 401, "unauthorized")
        assert c.get(f"/api/jobs/{job.id}/controller", params={"gamma": 0.5}).status_code == 200  # reads: open
        slots = c.app.state.motion_slots
        assert slots.acquire(blocking=False)  # every slot busy (motion_workers=1)
        try:
            started = time.monotonic()
            busy = c.get(url, params={"gamma": 0.75}, headers=TOKEN)
            _one_shape(busy, 503, "busy")
            assert int(busy.headers["retry-after"]) > 0 and time.monotonic() - started < 1  # refused at once
        finally:
            slots.release()
        made = c.get(url, params={"gamma": 0.75}, headers=TOKEN)
        assert made.status_code == 200 and made.json()["fps"] == 30
        assert slots.acquire(blocking=False)
        try:  # a cached motion needs no slot
            assert c.get(url, params={"gamma": 0.75}, headers=TOKEN).json()["frames"] == made.json()["frames"]
        finally:
            slots.release()


# --- strict numbers


@pytest.mark.parametrize("change", [
    {"budget": True}, {"budget": "60"}, {"budget": 60.0}, {"seed": "1"}, {"seed": False},
    {"options": {"batch_size": True}}, {"options": {"robustness_runs": "4"}}, {"options": {"c0": "1"}},
    {"options": {"delta_gamma": True}}, {"options": {"window_scale": "1.5"}},
])
def test_numbers_are_strict(sqlite_storage, change):
    with _client(sqlite_storage) as c:
        detail = _one_shape(c.post("/api/jobs", json={**JOB, **change}), 422)
        field = next(iter(change))
        loc = ["body", field] if field != "options" else ["body", "options", next(iter(change["options"]))]
        assert detail[0]["loc"] == loc, detail
        assert c.get("/api/jobs").json()["count"] == 0


def test_floats_take_integers_and_the_cli_builds_specs(sqlite_storage):
    with _client(sqlite_storage) as c:
        made = c.post("/api/jobs", json={**JOB, "options": {"c0": 1, "window_scale": 2, "delta_gamma": 3}})
        assert made.status_code == 201, made.text
        assert made.json()["options"]["c0"] == 1.0
    # as the CLI builds them, from its parsed flags (Python ints and floats)
    spec = RunSpec.build(task="hill", method="grad", character="planar", budget=20, seed=3,
                         options={"c0": 0.5, "window_scale": 1.0, "batch_size": 8}).check()
    assert spec.budget == 20 and spec.options.batch_size == 8


# --- the token, hosts, content types


def test_the_token_guards_every_write_and_the_simulations_only(sqlite_storage):
    job = _job_in(sqlite_storage, "cancelled", evaluations=3, stop_reason="cancelled", points=2)
    with _client(sqlite_storage, api_token="s3cret") as c:
        schema = c.get("/openapi.json").json()
        for path, ops in schema["paths"].items():
            for method, op in ops.items():
                guarded = method == "post" or path.endswith(("/motion", "/video"))  # they simulate, render
                assert (op.get("security") == [{"HTTPBearer": []}]) == guarded, (method, path)
                assert ("401" in op["responses"]) == guarded, (method, path)
        writes = [("/api/jobs", JOB), ("/api/experiments", {"task": "HILL", "methods": ["GRAD"], "budget": 5}),
                  (f"/api/jobs/{job.id}/cancel", {}), (f"/api/jobs/{job.id}/resume", {})]
        for url, body in writes:
            _one_shape(c.post(url, json=body), 401, "unauthorized")
            _one_shape(c.post(url, json=body, headers={"Authorization": "Bearer wrong"}), 401)
            assert c.post(url, json=body).headers["www-authenticate"] == "Bearer"
        assert c.post(f"/api/jobs/{job.id}/resume", json={}, headers=TOKEN).status_code == 200
        for url in ("/api/jobs", f"/api/jobs/{job.id}", f"/api/jobs/{job.id}/points", f"/api/jobs/{job.id}/path",
                    "/api/experiments", "/api/tasks", "/api/methods", "/api/characters", "/health", "/ready"):
            assert c.get(url).status_code == 200, url


@pytest.mark.parametrize("headers,content", [
    ({"Content-Type": "application/x-www-form-urlencoded"}, b"budget=5"),  # a cross-site <form>
    ({"Content-Type": "multipart/form-data; boundary=x"}, b"--x--"),
    ({"Content-Type": "text/plain"}, b'{"budget": 500}'),  # <form enctype=text/plain>
    ({}, b""),  # a no-cors fetch() with no body: no Content-Type at all
])
def test_writes_refuse_anything_but_json(sqlite_storage, headers, content):
    """With no token (the default), another site can still not cancel or resume a job: a browser
    sends these without a preflight, and the API refuses them all."""
    done = _job_in(sqlite_storage, "cancelled", evaluations=3, stop_reason="cancelled")
    job = _job_in(sqlite_storage, "queued")
    with _client(sqlite_storage) as c:
        for url in (f"/api/jobs/{job.id}/cancel", f"/api/jobs/{done.id}/resume", "/api/jobs"):
            _one_shape(c.post(url, content=content, headers=headers), 415, "unsupported_media_type")
        assert sqlite_storage.get_job(job.id).state == "queued"
        assert sqlite_storage.get_job(done.id).state == "cancelled"
        # what the dashboard sends (frontend/js/api.js): JSON, with or without a body
        json_only = {"Content-Type": "application/json"}
        assert c.post(f"/api/jobs/{done.id}/resume", headers=json_only).status_code == 200
        assert c.post(f"/api/jobs/{job.id}/cancel", headers={"Content-Type": "application/json; charset=utf-8"}
                      ).json()["state"] == "cancelled"


def test_only_allowed_hosts_are_answered(sqlite_storage):
    with _client(sqlite_storage) as c:
        for host in ("localhost:8000", "127.0.0.1", "[::1]:8000", "testserver"):
            assert c.get("/health", headers={"Host": host}).status_code == 200, host
        for host in ("evil.example", "localhost.evil.example:8000", "10.0.0.1"):
            detail = _one_shape(c.get("/api/jobs", headers={"Host": host}), 400, "invalid_host")
            assert detail[0]["loc"] == ["header", "host"]
            _one_shape(c.post("/api/jobs", json=JOB, headers={"Host": host}), 400, "invalid_host")
    with _client(sqlite_storage, allowed_hosts=["stepstone.example.org"]) as c:
        assert c.get("/health", headers={"Host": "stepstone.example.org"}).status_code == 200
        assert c.get("/health", headers={"Host": "localhost"}).status_code == 400
    with _client(sqlite_storage, allowed_hosts=["*"]) as c:
        assert c.get("/health", headers={"Host": "anything.example"}).status_code == 200


def test_allowed_hosts_from_the_environment(monkeypatch):
    monkeypatch.setenv("STEPSTONE_ALLOWED_HOSTS", "stepstone.example.org, localhost")
    assert Settings().allowed_hosts == ["stepstone.example.org", "localhost"]


# --- one error shape


def test_every_refusal_has_one_shape(sqlite_storage):
    done = _job_in(sqlite_storage, "finished", evaluations=10, stop_reason="reached target")
    with _client(sqlite_storage, api_token="s3cret") as c:
        _one_shape(c.get("/api/jobs", headers={"Host": "evil.example"}), 400, "invalid_host")
        _one_shape(c.post("/api/jobs", json=JOB), 401, "unauthorized")
        _one_shape(c.get("/api/jobs/999"), 404, "not_found")
        _one_shape(c.get("/api/tasks/moon"), 404, "not_found")
        _one_shape(c.get("/api/no-such-thing"), 404, "not_found")
        _one_shape(c.delete("/api/jobs"), 405, "method_not_allowed")
        _one_shape(c.post(f"/api/jobs/{done.id}/cancel", json={}, headers=TOKEN), 409, "conflict")
        _one_shape(c.post("/api/jobs", json={**JOB, "pad": "x" * 70_000}, headers=TOKEN), 413, "too_large")
        _one_shape(c.post("/api/jobs", data={"task": "HILL"}, headers=TOKEN), 415, "unsupported_media_type")
        _one_shape(c.post("/api/jobs", json={**JOB, "budget": 0}, headers=TOKEN), 422)
        _one_shape(c.post("/api/jobs", content=b"{not json", headers={**TOKEN, "Content-Type": "application/json"}),
                   422)
        _one_shape(c.get(f"/api/jobs/{done.id}/controller", params={"gamma": 1}), 422)  # no points yet


# --- the OpenAPI schema says what the API does


def test_the_openapi_schema_is_true(sqlite_storage):
    with _client(sqlite_storage) as c:
        schema = c.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["HTTPBearer"] == {
        "type": "http", "scheme": "bearer", "description": "STEPSTONE_API_TOKEN, when the server sets one"}
    error = {"$ref": "#/components/schemas/ErrorPublic"}
    for path, ops in schema["paths"].items():
        for method, op in ops.items():
            codes = set(op["responses"])
            assert {"400", "413"} <= codes, (method, path)
            for code, resp in op["responses"].items():
                if int(code) >= 400 and path != "/ready":
                    assert resp["content"] == {"application/json": {"schema": error}}, (method, path, code)
            if method == "post":
                assert {"401", "415", "422"} <= codes and op["requestBody"]["content"].keys() == {"application/json"}
    for path in ("/api/jobs/{job_id}/events", "/api/experiments/{experiment_id}/events"):
        ok = schema["paths"][path]["get"]["responses"]["200"]
        assert ok["content"] == {"text/event-stream": {"schema": {"type": "string"}}}, ok
        assert "503" in schema["paths"][path]["get"]["responses"]
    assert {"429"} <= set(schema["paths"]["/api/jobs"]["post"]["responses"])
    assert {"409", "429"} <= set(schema["paths"]["/api/jobs/{job_id}/resume"]["post"]["responses"])
    assert "503" in schema["paths"]["/api/jobs/{job_id}/motion"]["get"]["responses"]
    assert {"501", "503"} <= set(schema["paths"]["/api/jobs/{job_id}/video"]["get"]["responses"])
    assert "409" in schema["paths"]["/api/jobs/{job_id}/cancel"]["post"]["responses"]
    path_doc = schema["paths"]["/api/jobs/{job_id}/path"]["get"]["responses"]["200"]["content"]["application/json"]
    assert path_doc["schema"] == {"$ref": "#/components/schemas/PathDocument"}
    # the budget's maximum is the one enforced (this server's max_budget=5000)
    comps = schema["components"]["schemas"]
    assert comps["RunSpec"]["properties"]["budget"]["maximum"] == 5000
    assert comps["ExperimentSpec"]["properties"]["budget"]["maximum"] == 5000
    assert {"type": "integer", "maximum": 5000, "minimum": 1} in [
        {k: form.get(k) for k in ("type", "maximum", "minimum")}
        for form in comps["ResumeRequest"]["properties"]["budget"]["anyOf"]]


def test_the_path_schema_is_published_and_holds_for_real_documents(sqlite_storage):
    from stepstone_service.api.schemas import path_json_schema

    published = json.loads((ROOT / "docs" / "path-schema.json").read_text())
    assert published == path_json_schema(), (
        "docs/path-schema.json is stale: python -c 'import json; from stepstone_service.api.schemas import "
        "path_json_schema as s; print(json.dumps(s(), indent=2))' > docs/path-schema.json")
    validator = jsonschema.Draft202012Validator(published)
    documents = sorted((ROOT / "docs" / "reproduction").rglob("paths/*.json"))
    assert len(documents) >= 35
    for doc in documents:
        errors = list(validator.iter_errors(json.loads(doc.read_text())))
        assert not errors, (doc.name, errors[0].message)
    job = _job_in(sqlite_storage, "finished", evaluations=3, stop_reason="reached target", points=3)
    with _client(sqlite_storage) as c:
        fresh = c.get(f"/api/jobs/{job.id}/path").json()
    assert fresh["job"]["id"] == job.id and fresh["spec"]["task"] == "HILL"
    validator.validate(fresh)
    bad = {**fresh, "points": [{**fresh["points"][0], "gamma": "0"}]}
    assert not validator.is_valid(bad) and not validator.is_valid({**fresh, "schema": "stepstone.path/1"})
