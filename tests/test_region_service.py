"""Region jobs in the service (POST /api/regions): a 2-D continuation run by the runner, read back
as a live map, a region document, the controller and its motion at (gamma, value); deterministic
(the service's family is the one `stepstone.region` makes directly) and resumed bit for bit after
its runner is killed; bad specs refused with their fields, nothing stored."""

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient
from media import decode_video
from test_api import _sse, _wait
from test_faults import _env, _kill, _spawn, _wait_for
from test_region import _facts

from stepstone import region, replay, tasks
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator
from stepstone.tasks import get_task
from stepstone_service import regions
from stepstone_service.api.app import create_app
from stepstone_service.runner import Runner
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

SMALL = dict(task="STEPUP", axis="edge", axis_range=[-0.02, 0.04], gamma_target=0.06, rib_spacing=0.03,
             spine_budget=60, rib_budget=25, seed=3)
VIDEO_SIZE = (160, 96)



@pytest.fixture(scope="module")
def reference():
    """The same region run directly (what the CLI's `stepstone region` does)."""
    r = region.Region(region.RegionSpec.build(**SMALL), BatchedEvaluator(character="planar"))
    r.run()
    return r.document()


@pytest.fixture
def parts(tmp_path):
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'api.db'}", embedded_runner=False, poll_s=0.05,
                        max_budget=5000, video_size=VIDEO_SIZE, video_dir=str(tmp_path / "videos"))
    storage = Storage(settings.database_url)
    with TestClient(create_app(settings, storage=storage)) as client:
        yield client, storage
    storage.close()


def test_a_region_job_is_the_region_the_cli_makes_and_serves_its_map(parts, reference, rendering, tmp_path):
    client, storage = parts
    r = client.post("/api/regions", json=SMALL)
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["kind"] == "region" and job["region"]["axis"] == "edge" and job["state"] == "queued"
    # its budget is the most the family may spend, and it counts against the queue like a job's
    assert job["budget"] == regions.budget_of(region.RegionSpec.build(**SMALL).check())
    runner = Runner(storage, BatchedEvaluator(), max_jobs=1, lease_s=10, poll_s=0.05).start()
    try:
        done = _wait(client, job["id"])
    finally:
        runner.stop()
    assert done["state"] == "finished", done["failure_reason"]
    assert done["evaluations"] == reference["evaluations"] and done["gamma_reached"] == pytest.approx(0.06)

    doc = client.get(f"/api/jobs/{job['id']}/region/document")
    assert doc.status_code == 200 and "attachment" in doc.headers["content-disposition"]
    doc = doc.json()
    assert doc["schema"] == region.SCHEMA and _facts(doc) == _facts(reference)
    # it names the model and controller the job recorded, and is refused under another controller
    assert {k: doc[k] for k in ("physics", "controller")} == tasks.model_stamp("STEPUP") == done["model"]
    other = {**doc, "controller": {**doc["controller"], "revision": doc["controller"]["revision"] + 1}}
    with pytest.raises(InvalidInput, match="this STEPUP region of the planar character was adapted under another"):
        region.Family.from_document(other)

    view = client.get(f"/api/jobs/{job['id']}/region").json()
    fam = region.Family.from_document(doc)
    spine = [(p["gamma"], 0.0) for p in doc["spine"]["points"]]
    assert sorted((p["gamma"], p["value"]) for p in view["points"]) == sorted(spine + [(g, v) for g, v, _ in
                                                                                      fam.points()])
    assert {p["role"] for p in view["points"]} == {"spine", "rib"}
    # the dense check ran at the end: every cell centre of the box, each done or not with its reason
    check = view["check"]
    assert check["centres"] == len(check["cells"]) > 0 and 0 <= check["done"] <= check["reached"]
    assert [c for c in check["cells"] if not c["done"]] == [c for c in check["cells"] if c["reason"]]

    # the live stream carried every controller on the map, step by step, as region events
    events = _sse(client, f"/api/jobs/{job['id']}/events")
    streamed = {}
    for e in events:
        if e.get("event") == "region":
            for p in json.loads(e["data"])["points"]:
                streamed[(p["sub"], p["i"])] = p
    assert sorted(streamed.values(), key=lambda p: (p["sub"], p["i"])) == view["points"]

    # theta(gamma, value) on a line is its stored controller; between lines a blend; outside, a 422
    g, v, q = fam.points()[-1]
    c = client.get(f"/api/jobs/{job['id']}/region/controller", params={"gamma": g, "value": v}).json()
    names = [p["name"] for p in doc["parameters"]]
    assert list(c["theta"]) == names and np.array_equal(list(c["theta"].values()), q.vector(names))
    mid = 0.5 * (fam.lines[0].at + fam.lines[1].at)
    c = client.get(f"/api/jobs/{job['id']}/region/controller", params={"gamma": mid, "value": 0.01}).json()
    assert np.allclose(list(c["theta"].values()), fam.theta_at(mid, 0.01), rtol=0, atol=1e-12)
    out = client.get(f"/api/jobs/{job['id']}/region/controller", params={"gamma": 0.3, "value": 0.0})
    assert out.status_code == 422 and "outside the region" in out.text
    assert out.json()["detail"][0]["loc"] == ["query", "gamma"]

    # the motion at a stored point replays it in the scene at that point: the step moved by v
    m = client.get(f"/api/jobs/{job['id']}/region/motion", params={"gamma": g, "value": v}).json()
    assert m["value"] == v and m["frames"] and not m["result"]["failed"], m["result"]
    # and its video is that run, rendered in the scene at that point (the step moved by v)
    r = client.get(f"/api/jobs/{job['id']}/region/video", params={"gamma": g, "value": v, "download": 1})
    assert r.status_code == 200, r.text[:300]
    assert r.headers["content-type"] == "video/mp4" and r.headers["x-stepstone-video"] == "rendered"
    assert f"-edge{v:g}-side.mp4" in r.headers["content-disposition"]
    (tmp_path / "region.mp4").write_bytes(r.content)
    rec = replay.record("STEPUP", g, q.vector(names), fields=get_task("STEPUP").axis("edge").candidate_fields(v))
    assert decode_video(tmp_path / "region.mp4")[:2] == (len(rec.qpos), VIDEO_SIZE) and not rec.result.failed
    bare = client.get(f"/api/jobs/{job['id']}/region/video", params={"gamma": g, "value": 0.0})
    assert bare.status_code == 200 and bare.content != r.content  # another point, another scene and video
    far = client.get(f"/api/jobs/{job['id']}/region/video", params={"gamma": 0.3, "value": 0.0})
    assert far.status_code == 422 and far.json()["detail"][0]["loc"] == ["query", "gamma"]

    # a region is not one path: the path routes say so and where to look
    for url in ("path", "controller?gamma=0.03", "motion?gamma=0.03"):
        r = client.get(f"/api/jobs/{job['id']}/{url}")
        assert r.status_code == 409 and "/region" in r.text, url
    # and a path job has no region
    assert client.get("/api/jobs/999/region").status_code == 404


@pytest.mark.parametrize("change, field, needle", [
    ({"axis": "depth"}, "axis", "depth"),
    ({"axis_range": [0.02, 0.04]}, "axis_range", "value0"),
    ({"axis_range": [-0.5, 0.04]}, "axis_range", "value0"),
    ({"gamma_target": -0.1}, "gamma_target", "STEPUP's range"),
    ({"gamma_target": 0.0}, "gamma_target", "beyond gamma0"),
    ({"task": "MOON"}, "task", "MOON"),
    ({"method": "SGD"}, "method", "SGD"),
    ({"rib_spacing": 0.0001}, "rib_spacing", "at most"),
    ({"spine_budget": 6000}, "spine_budget", "at most 5000"),
    ({"strategy": "grid"}, "strategy", "ribs"),
    ({"gamma_margin": 0.76}, "gamma_margin", "past STEPUP's range"),
    ({"gamma_margin": "wide"}, "gamma_margin", "valid number"),
    ({"extend_ribs": True}, "extend_ribs", "refine of 1 or more"),
    ({"extend_ribs": "yes"}, "extend_ribs", "valid boolean"),
])
def test_a_bad_region_spec_is_a_422_naming_the_field_and_stores_nothing(parts, change, field, needle):
    client, storage = parts
    before = client.get("/api/jobs").json()["count"]
    r = client.post("/api/regions", json={**SMALL, **change})
    assert r.status_code == 422, r.text
    locs = {tuple(d["loc"]) for d in r.json()["detail"]}
    assert ("body", field) in locs, r.json()
    assert needle in r.text
    assert client.get("/api/jobs").json()["count"] == before


def test_a_region_whose_runner_is_killed_resumes_to_the_same_family(database_url, tmp_path, reference):
    """On SQLite and on PostgreSQL: the runner's checkpoint (spine, planned ribs, finished ribs) is
    what a second runner resumes from, to the family the direct run makes."""
    url = database_url
    storage = Storage(url)
    spec = region.RegionSpec.build(**SMALL).check()
    job = storage.create_region_job(spec, budget=regions.budget_of(spec))
    first = _spawn(["runner"], _env(url), tmp_path)
    try:  # killed while its ribs run, the spine done
        _wait_for(lambda: (storage.get_checkpoint(job.id) or {}).get("planned"), 120, "the ribs to be planned")
    finally:
        _kill(first)
    killed = storage.get_job(job.id)
    assert killed.state == "running" and killed.evaluations < reference["evaluations"]
    second = _spawn(["runner"], _env(url), tmp_path)
    try:
        done = _wait_for(lambda: (j := storage.get_job(job.id)).state in ("finished", "failed") and j, 240,
                         "the region to finish")
    finally:
        _kill(second)
    assert done.state == "finished", done.failure_reason
    assert done.attempts == 2
    doc = regions.region_document(done, storage.get_checkpoint(job.id))
    assert _facts(doc) == _facts(reference) and doc["evaluations"] == reference["evaluations"]
    storage.close()


def test_the_cli_queues_a_region_on_a_server_follows_it_and_downloads_it(run_cli, tmp_path, reference):
    from live_server import stepstone_server

    with stepstone_server(tmp_path / "server") as base:
        out = tmp_path / "region.json"
        args = ["region", "--task", "stepup", "--axis", "edge", "--range", "-0.02", "0.04", "--gamma-target", "0.06",
                "--rib-spacing", "0.03", "--spine-budget", "60", "--rib-budget", "25", "--seed", "3"]
        done = run_cli(*args, "--submit", "--watch", "--quiet", "--out", str(out), "--server", base)
        assert done.returncode == 0, done.stderr
        job_id = int(done.stdout.strip())
        doc = json.loads(out.read_text())
        assert doc["job"]["id"] == job_id and _facts(doc) == _facts(reference)
        g, v = reference["lines"][1]["at"], 0.04
        got = run_cli("download", str(job_id), "--gamma", str(g), "--value", str(v), "--server", base)
        assert got.returncode == 0, got.stderr
        theta = json.loads(got.stdout)["theta"]
        assert list(theta.values()) == list(region.theta_document(reference, g, v)["theta"].values())
        # a bad spec is refused by the server with its field, in one line, nothing queued
        bad = run_cli(*args[:6], "0.05", "0.04", *args[8:], "--submit", "--server", base)
        assert bad.returncode != 0 and "axis_range" in bad.stderr and "Traceback" not in bad.stderr
        assert len(bad.stderr.strip().splitlines()) <= 3
        # a path job's download refuses --value without --gamma
        usage = run_cli("download", str(job_id), "--value", "0.01", "--server", base)
        assert usage.returncode != 0 and "--value goes with --gamma" in usage.stderr
