"""Courses through the API and on the job page: GET /api/courses, POST /api/jobs/{id}/course against
the real app with jobs holding reproduced paths (a HILL path that walks "changing-slope", a STEPUP
path that fails the "staircase" at its 0.6 m step), and the job page's course panel in Chromium."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from live_server import stepstone_server

from stepstone.runspec import RunSpec
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

ROOT = Path(__file__).resolve().parents[1]
PATHS = ROOT / "docs" / "reproduction" / "paths"
TOKEN = {"Authorization": "Bearer s3cret"}


def _import(storage: Storage, name: str) -> int:
    """A finished job holding a reproduced path (as the example experiments are loaded)."""
    doc = json.loads((PATHS / f"{name}.json").read_text())
    exp = storage.import_experiment(
        task=doc["task"], seed=doc["seed"], budget=doc["budget"], character=doc.get("character", "planar"),
        options=doc.get("options", {}), compare_gamma=None,
        jobs=[{"method": doc["method"], "points": doc["points"], "evaluations": doc["evaluations"],
               "simulations": doc["simulations"], "stop_reason": doc["stop_reason"], "final": doc.get("final")}])
    return storage.list_jobs(experiment_id=exp.id)[0][0].id


@pytest.fixture
def parts(tmp_path):
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'courses.db'}", embedded_runner=False, examples=False,
                        motion_workers=1)
    storage = Storage(settings.database_url)
    jobs = {"hill": _import(storage, "hill-stoc2-seed0"), "stepup": _import(storage, "stepup-stoc2-seed1"),
            "empty": storage.create_job(RunSpec(task="HILL", method="GRAD", budget=10, seed=0)).id}
    yield settings, storage, jobs
    storage.close()


@pytest.fixture
def client(parts):
    settings, storage, _ = parts
    with TestClient(create_app(settings, storage=storage)) as c:
        yield c


def _problems(resp, status=422):
    assert resp.status_code == status, resp.text
    return resp.json()["detail"]


def test_the_built_in_courses_are_listed(client):
    listed = client.get("/api/courses")
    assert listed.status_code == 200
    by_name = {c["name"]: c for c in listed.json()}
    assert {n: c["task"] for n, c in by_name.items()} == {
        "staircase": "STEPUP", "low-staircase": "STEPUP", "changing-slope": "HILL", "ice-patches": "ICE",
        "boxes": "PUSH", "light-boxes": "PUSH", "ice-sheet": "ICE"}
    assert [s["gamma"] for s in by_name["boxes"]["segments"]] == [7.0, 14.0, 21.0, 28.0]
    hill = by_name["changing-slope"]
    assert hill["schema"] == "stepstone.course/1" and hill["footfalls"] == 44
    assert [s["gamma"] for s in hill["segments"]] == [5.0, 15.0, 25.0]


def test_a_course_is_walked_replayed_and_cached(client, parts):
    _, _, jobs = parts
    url = f"/api/jobs/{jobs['hill']}/course"
    started = time.monotonic()
    resp = client.post(url, json={"course": "changing-slope"})
    first_s = time.monotonic() - started
    assert resp.status_code == 200, resp.text
    out = resp.json()
    assert out["job_id"] == jobs["hill"] and out["course"]["name"] == "changing-slope"
    result = out["result"]
    assert result["done"] is True and result["reason"] is None and result["footfalls"] == 44
    assert [o["gamma"] for o in result["obstacles"]] == [5.0, 15.0, 25.0]
    assert all(o["passed"] for o in result["obstacles"])
    assert {c["gamma"] for c in result["controllers"]} >= {5.0, 15.0, 25.0}  # θ(γ) of what lay ahead
    motion = out["motion"]
    assert motion["task"] == "HILL" and motion["character"] == "planar" and motion["view"] == "side"
    assert motion["fps"] == 30 and len(motion["frames"]) > 300  # ~14 s of walking
    assert len(motion["frame_times_s"]) == len(motion["frames"])
    assert motion["frame_times_s"] == sorted(motion["frame_times_s"])
    assert all(len(f) == len(motion["moving"]) and all(len(p) == 3 for p in f) for f in motion["frames"][:5])
    assert {g["name"] for g in motion["geoms"] if g["static"]} >= {"slope0", "slope1", "slope2"}
    # the pelvis climbs: the last frame is well above the first
    pelvis = motion["moving"].index(next(i for i, g in enumerate(motion["geoms"]) if g["name"] == "pelvis"))
    assert motion["frames"][-1][pelvis][1] - motion["frames"][0][pelvis][1] > 1.5

    # cached: served at once, even with every motion slot taken
    slots = client.app.state.motion_slots
    assert slots.acquire(blocking=False)
    try:
        started = time.monotonic()
        again = client.post(url, json={"course": "changing-slope"})
        assert again.status_code == 200 and again.json() == out
        assert time.monotonic() - started < max(0.5, first_s / 2)
        # the same course as a document is the same course
        assert client.post(url, json={"course": out["course"]}).json()["result"] == result
        # a new course with every slot busy: a 503 at once, with Retry-After
        busy = client.post(url, json={"course": {**out["course"], "footfalls": 20}})
        assert busy.status_code == 503 and int(busy.headers["retry-after"]) > 0
        assert _problems(busy, 503)[0]["type"] == "busy"
    finally:
        slots.release()


def test_a_course_the_walker_fails_is_a_result(client, parts):
    _, _, jobs = parts
    resp = client.post(f"/api/jobs/{jobs['stepup']}/course", json={"course": "staircase"})
    assert resp.status_code == 200, resp.text
    result = resp.json()["result"]
    assert result["done"] is False and result["reason"]
    assert [o["gamma"] for o in result["obstacles"]] == [0.15, 0.3, 0.45, 0.6]
    failed = [o for o in result["obstacles"] if not o["passed"]]
    assert failed and failed[0]["gamma"] == 0.6 and failed[0]["reason"]
    motion = resp.json()["motion"]
    assert len(motion["frames"]) > 30
    steps = [g for g in motion["geoms"] if g["name"].startswith("step")]
    assert len(steps) == 4 and all(g["static"] and g["pose"][1] > -0.5 for g in steps[:3])  # placed, not parked


@pytest.mark.parametrize("course,locs", [
    ({"task": "HILL", "footfalls": 20, "segments": [{"gamma": "steep", "length_m": 2}]},
     [["body", "course", "segments", 0, "gamma"]]),
    ({"task": "HILL", "footfalls": 20, "segments": [{"gamma": 5, "length_m": 0.01}, {"gamma": 99, "length_m": 2}]},
     [["body", "course", "segments", 0, "length_m"], ["body", "course", "segments", 1, "gamma"]]),
    ({"task": "HILL", "footfalls": 2, "segments": [{"gamma": 5, "length_m": 2, "width": 1}], "colour": "red"},
     [["body", "course", "colour"], ["body", "course", "segments", 0, "width"], ["body", "course", "footfalls"]]),
    ({"task": "MOON", "segments": []}, [["body", "course", "task"]]),
    ("moon-walk", [["body", "course"]]),
    (5, [["body", "course"]]),
    (None, [["body", "course"]]),
])
def test_a_bad_course_is_a_422_naming_each_field(client, parts, course, locs):
    _, _, jobs = parts
    detail = _problems(client.post(f"/api/jobs/{jobs['hill']}/course", json={"course": course}))
    assert sorted(map(str, (d["loc"] for d in detail))) == sorted(map(str, locs)), detail
    assert all(d["type"] == "value_error" and d["msg"] and ":" not in d["msg"][:1] for d in detail)
    if course == "moon-walk":
        assert "changing-slope" in detail[0]["msg"]  # the names it takes


def test_course_refusals(client, parts):
    _, _, jobs = parts
    hill = f"/api/jobs/{jobs['hill']}/course"
    # another task's course
    detail = _problems(client.post(hill, json={"course": "staircase"}))
    assert detail[0]["loc"] == ["body", "course"] and "STEPUP" in detail[0]["msg"] and "HILL" in detail[0]["msg"]
    # a gamma beyond the path (it reached 30 degrees)
    beyond = {"task": "HILL", "footfalls": 20, "segments": [{"gamma": 35, "length_m": 5}]}
    detail = _problems(client.post(hill, json={"course": beyond}))
    assert detail[0]["loc"] == ["body", "course"] and "beyond what the path reached" in detail[0]["msg"]
    # the body itself
    assert _problems(client.post(hill, json={}))[0]["loc"] == ["body", "course"]
    assert ["body", "extra"] in [d["loc"] for d in _problems(client.post(hill, json={"course": "x", "extra": 1}))]
    # no such job; a job without points
    assert _problems(client.post("/api/jobs/9999/course", json={"course": "changing-slope"}), 404)[0]["type"] \
        == "not_found"
    detail = _problems(client.post(f"/api/jobs/{jobs['empty']}/course", json={"course": "changing-slope"}))
    assert detail[0]["loc"] == ["path", "job_id"]


def test_the_course_route_is_guarded_and_documented(parts):
    settings, storage, jobs = parts
    with TestClient(create_app(settings.model_copy(update={"api_token": "s3cret"}), storage=storage)) as c:
        url = f"/api/jobs/{jobs['hill']}/course"
        assert _problems(c.post(url, json={"course": "changing-slope"}), 401)[0]["type"] == "unauthorized"
        assert c.get("/api/courses").status_code == 200  # the list is open
        bad = c.post(url, json={"course": {"task": "HILL"}}, headers=TOKEN)
        assert bad.status_code == 422
        op = c.get("/openapi.json").json()["paths"]["/api/jobs/{job_id}/course"]["post"]
    assert {"200", "401", "404", "415", "422", "503"} <= set(op["responses"])
    assert op["security"] == [{"HTTPBearer": []}]
    body = op["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/CourseRequest"}


# --- the job page's course panel, in a real browser

def _canvas_colours(pg, selector: str) -> int:
    return pg.evaluate("""(sel) => {
        const c = document.querySelector(sel);
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        const seen = new Set();
        for (let i = 0; i < d.length; i += 4 * 97) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
        return seen.size;
    }""", selector)


@pytest.fixture(scope="module")
def course_server(tmp_path_factory):
    """`stepstone serve` on a database holding the reproduced HILL path as a finished job."""
    work = tmp_path_factory.mktemp("course-page")
    storage = Storage(f"sqlite:///{work / 'stepstone.db'}")
    job_id = _import(storage, "hill-stoc2-seed0")
    storage.close()
    with stepstone_server(work, STEPSTONE_POLL_S="0.25") as base:
        yield base, job_id


@pytest.mark.slow
def test_the_job_page_walks_a_course_and_replays_it(browser, course_server):
    base, job_id = course_server
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.set_default_timeout(20_000)
    try:
        page.goto(f"{base}/#/jobs/{job_id}")
        panel = page.locator("#course-panel")
        panel.wait_for()
        options = page.locator("#course-select option").all_inner_texts()
        assert any("changing-slope" in o for o in options) and not any("staircase" in o for o in options)
        page.select_option("#course-select", "changing-slope")
        with page.expect_response(lambda r: r.url.endswith(f"/api/jobs/{job_id}/course") and r.ok) as resp:
            page.click("#walk-course")
        out = resp.value.json()
        verdict = page.locator("#course-verdict")
        verdict.filter(has_text="Course done: 44 of 44 footfalls").wait_for()
        rows = page.locator("#course-obstacles tbody tr")
        assert rows.count() == len(out["result"]["obstacles"]) == 3
        assert "passed" in rows.first.inner_text()
        canvas = page.locator("#course-canvas")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and int(canvas.get_attribute("data-drawn") or 0) <= 10:
            time.sleep(0.2)
        assert int(canvas.get_attribute("data-drawn")) > 10, "the course's replay did not draw"
        assert canvas.get_attribute("data-course") == "changing-slope"
        assert _canvas_colours(page, "#course-canvas") > 5, "the course's replay canvas looks blank"
        frame = int(canvas.get_attribute("data-frame"))
        page.wait_for_timeout(300)
        assert int(canvas.get_attribute("data-frame")) != frame, "the course's replay is not animating"
        page.screenshot(path=str(_artifact("job-course.png")), full_page=True)
    finally:
        context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


def _artifact(name: str) -> Path:
    folder = ROOT / "tests" / "artifacts"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / name
