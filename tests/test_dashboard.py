"""The dashboard in a real browser (Chromium or Chrome via Playwright) against a
real server this module starts: submit an experiment from the form, watch its
curves grow live, replay a job, download its path, cancel a running job, start a
robust-evaluation job from the form.

Screenshots go to tests/artifacts/; the live experiment page also to
docs/img/experiment.png (linked from the README)."""

from __future__ import annotations

import json
import re
import time
import urllib.request
from pathlib import Path

import pytest
from live_server import stepstone_server

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "tests" / "artifacts"
DOCS_SHOT = ROOT / "docs" / "img" / "experiment.png"
LAPTOP = {"width": 1280, "height": 900}
PHONE = {"width": 390, "height": 844}

pytestmark = pytest.mark.slow


def _get(url: str, timeout: float = 5.0):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return json.loads(r.read())


def _post(url: str, body: dict):
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """`stepstone serve` on a free port with the in-process evaluator and a fresh SQLite database
    (no examples: the empty state is part of what the test checks)."""
    with stepstone_server(tmp_path_factory.mktemp("dashboard"), STEPSTONE_POLL_S="0.25") as base:
        yield base


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport=LAPTOP, accept_downloads=True)
    pg = context.new_page()
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.set_default_timeout(20_000)
    yield pg
    context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


def shot(pg, name: str, *, full_page: bool = True) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=full_page)


def curve_points(pg, plot: str = "#gamma-plot") -> int:
    """Points the Plotly curves actually plot (not the markers)."""
    return pg.evaluate("""(sel) => {
        const gd = document.querySelector(sel);
        if (!gd || !gd.data) return 0;
        return gd.data.filter((t) => t.meta && t.meta.role === "curve").reduce((n, t) => n + t.x.length, 0);
    }""", plot)


def curves_with_points(pg) -> int:
    return pg.evaluate("""() => {
        const gd = document.querySelector('#gamma-plot');
        return gd && gd.data ? gd.data.filter((t) => t.meta && t.meta.role === "curve" && t.x.length).length : 0;
    }""")


def canvas_colours(pg) -> int:
    """Distinct colours on the replay canvas (a sample of its pixels): a blank canvas has one or two.
    The canvas is copied onto a 2D one first, so a WebGL canvas (the 3D replay) is read the same way."""
    return pg.evaluate("""() => {
        const src = document.querySelector('#replay-canvas');
        const c = Object.assign(document.createElement('canvas'), { width: src.width, height: src.height });
        c.getContext('2d').drawImage(src, 0, 0);
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        const seen = new Set();
        for (let i = 0; i < d.length; i += 4 * 97) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
        return seen.size;
    }""")


def wait_until(fn, timeout: float, what: str, interval: float = 0.25):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = fn()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def wait_job(base: str, job_id: int, timeout: float = 90) -> dict:
    return wait_until(lambda: (j := _get(f"{base}/api/jobs/{job_id}"))["state"] in ("finished", "failed", "cancelled")
                      and j, timeout, f"job {job_id} to end", interval=0.5)


# --- the tests, in the order they run (the first needs the empty database)

def test_empty_state_unreachable_and_validation(page, server):
    page.goto(f"{server}/#/")
    page.get_by_text("No jobs yet.").wait_for()
    # the API unreachable: an explicit error, with a retry button
    page.route("**/api/jobs*", lambda route: route.abort())
    page.reload()
    page.get_by_text("The Stepstone server cannot be reached.").wait_for()
    assert page.get_by_role("button", name="Try again").is_visible()
    shot(page, "unreachable")
    page.unroute("**/api/jobs*")
    # a failed job shows its failure_reason (served by a stand-in: no real job fails on demand)
    failed = {"id": 999, "experiment_id": None, "task": "HILL", "method": "GRAD", "character": "planar",
              "budget": 50, "seed": 0, "options": {}, "state": "failed", "created_at": "2026-01-01T00:00:00Z",
              "started_at": None, "finished_at": None, "age_s": 5.0, "gamma0": 0.0, "gamma_target": 30.0,
              "gamma_unit": "deg", "gamma_reached": None, "evaluations": 0, "simulations": 0, "best_f": None,
              "stop_reason": None, "failure_reason": "RuntimeError: the simulator crashed", "wall_s": 0.0,
              "points_count": 0, "attempts": 1, "cancel_requested": False, "final": None}
    page.route("**/api/jobs/999", lambda route: route.fulfill(json=failed))
    page.route("**/api/jobs/999/points*", lambda route: route.fulfill(
        json={"job_id": 999, "data": [], "count": 0, "last_seq": -1}))
    page.goto(f"{server}/#/jobs/999")
    page.get_by_text("Failed: RuntimeError: the simulator crashed").wait_for()
    page.get_by_text("This job has no path points.").wait_for()
    assert page.locator("#resume-job").is_visible()
    shot(page, "job-failed")
    page.unroute("**/api/jobs/999*")
    # the API's validation message appears next to the field it names
    page.goto(f"{server}/#/new")
    page.fill("#f-budget", "0")
    page.click("button[type=submit]")
    error = page.locator("#err-budget")
    error.filter(has_text="greater than or equal to 1").wait_for()
    assert page.locator(".field[data-field=budget]").get_attribute("class").count("invalid") == 1
    page.select_option("#f-task", "HILL")
    page.locator("details.advanced summary").click()
    page.fill("#f-options\\.delta_gamma", "-3")
    page.fill("#f-budget", "50")
    page.click("button[type=submit]")
    page.locator("#err-options\\.delta_gamma").filter(has_text="sign").wait_for()
    assert page.locator("#err-budget").inner_text() == ""
    shot(page, "form-validation")


def test_experiment_from_the_form_grows_live(page, server):
    page.goto(f"{server}/#/new")
    page.select_option("#f-task", "PUSH")  # the advanced options follow the task
    assert page.input_value("#f-options\\.compare_gamma") == "21"
    page.select_option("#f-task", "HILL")
    assert page.input_value("#f-options\\.compare_gamma") == "18"
    assert page.input_value("#f-options\\.delta_gamma") == "3"
    for m in ("GRAD", "HYBRID", "STOC2", "STOC3"):
        page.check(f"#f-methods input[value={m}]")
    page.fill("#f-budget", "150")
    page.fill("#f-seed", "1")
    page.locator("details.advanced summary").click()
    page.fill("#f-options\\.compare_gamma", "6")  # a gamma HYBRID reaches within the budget
    page.fill("#f-options\\.batch_size", "4")
    page.fill("#f-options\\.robustness_runs", "4")
    assert "4 methods" in page.inner_text("button[type=submit]")
    page.click("button[type=submit]")
    page.wait_for_url("**/#/experiments/*")
    page.locator("#gamma-plot .main-svg").first.wait_for()
    page.evaluate("window.__stepstoneNoReload = true")

    seen = [curve_points(page)]
    zoomed = False
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        n = curve_points(page)
        if n > seen[-1]:
            seen.append(n)
        if len(seen) == 3 and not zoomed:  # zoom in: live updates must keep it
            page.evaluate("Plotly.relayout(document.querySelector('#gamma-plot'), {'xaxis.range': [0, 40]})")
            zoomed, zoomed_at = True, len(seen)
        ended = page.locator(".page-head .badge[data-state=finished]").count()
        if curves_with_points(page) >= 4 and n >= 55 or ended:
            break  # the last method well under way (or, on a fast machine, all done)
        time.sleep(0.3)
    assert len(seen) >= 4, f"the curves did not grow live: plotted points seen {seen}"
    assert page.evaluate("window.__stepstoneNoReload") is True, "the page reloaded"
    assert len(seen) > zoomed_at
    assert page.evaluate("document.querySelector('#gamma-plot').layout.xaxis.range") == [0, 40]
    page.evaluate("Plotly.relayout(document.querySelector('#gamma-plot'), {'xaxis.autorange': true})")
    page.mouse.move(0, 0)  # no hover labels or mode bar in the picture
    page.wait_for_timeout(300)
    DOCS_SHOT.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(DOCS_SHOT), full_page=True)
    shot(page, "experiment-live")

    page.locator(".page-head .badge[data-state=finished]").wait_for(timeout=120_000)
    assert page.evaluate("window.__stepstoneNoReload") is True
    compare = wait_until(lambda: page.evaluate("""() => {
        const gd = document.querySelector('#compare-plot');
        const t = gd && gd.data && gd.data[0];
        return t && t.text.every((s) => !s.startsWith('running') && !s.startsWith('queued')) ? t : null;
    }"""), 20, "the final comparison")
    assert compare["y"] == ["GRAD", "HYBRID", "STOC2", "STOC3"]
    assert all("evals" in label for label in compare["text"])
    title = page.evaluate("document.querySelector('#compare-plot').layout.title.text")
    hybrid = next(j for j in _get(f"{server}/api/jobs?method=HYBRID")["data"])
    if hybrid["final"]["f_compare"] is not None:  # it reaches gamma 6 within the budget: ratios to it
        assert compare["x"][compare["y"].index("HYBRID")] == pytest.approx(1.0)
        assert "relative to HYBRID" in title
    else:
        assert "no HYBRID value" in title
    # a red x where GRAD ended, if it stopped "failed" (with this budget it may run out first)
    roles = page.evaluate("document.querySelector('#gamma-plot').data.map((t) => t.meta.role)")
    grad = next(j for j in _get(f"{server}/api/jobs?method=GRAD")["data"])
    assert ("grad-end" in roles) == (grad["stop_reason"] == "failed")
    shot(page, "experiment-finished")
    page.set_viewport_size(PHONE)
    page.wait_for_timeout(500)
    assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"] + 1
    shot(page, "experiment-phone")


def _job_with_points(base: str) -> dict:
    jobs = [j for j in _get(f"{base}/api/jobs?state=finished")["data"] if j["points_count"] >= 3]
    if jobs:
        return max(jobs, key=lambda j: j["points_count"])
    made = _post(f"{base}/api/jobs", {"task": "HILL", "method": "STOC3", "budget": 60, "seed": 2,
                                      "options": {"batch_size": 4, "robustness_runs": 0}})
    return wait_job(base, made["id"])


def test_job_page_replay_and_path_download(page, server):
    job = _job_with_points(server)
    page.goto(f"{server}/#/jobs/{job['id']}")
    page.locator(f"#path-table tbody tr[data-seq='{job['points_count'] - 1}']").wait_for()
    assert page.locator("#path-table tbody tr").count() == job["points_count"]
    assert page.locator("#param-plot .main-svg").first.is_visible()
    canvas = page.locator("#replay-canvas")
    wait_until(lambda: int(canvas.get_attribute("data-drawn")) > 10 and canvas.get_attribute("data-gamma"),
               30, "the replay to draw frames")
    assert canvas_colours(page) > 5, "the replay canvas looks blank"
    frame1 = int(canvas.get_attribute("data-frame"))
    page.wait_for_timeout(300)
    assert int(canvas.get_attribute("data-frame")) != frame1, "the replay is not animating"
    shot(page, "job-replay")

    # the slider asks for the controller interpolated at another gamma
    lo, hi = (float(page.get_attribute("#replay-gamma", a)) for a in ("min", "max"))
    target = lo + (hi - lo) / 2
    with page.expect_response(lambda r: "/motion?gamma=" in r.url and r.ok) as resp:
        page.evaluate("""(g) => {
            const s = document.querySelector('#replay-gamma');
            s.value = String(g);
            s.dispatchEvent(new Event('input'));
            s.dispatchEvent(new Event('change'));
        }""", target)
    asked = float(resp.value.url.split("gamma=")[1])
    wait_until(lambda: abs(float(canvas.get_attribute("data-gamma")) - asked) < 1e-6, 20, "the new motion")
    shown = float(re.search(r"γ = ([-\d.e]+)", page.inner_text("#replay-gamma-label")).group(1))
    assert shown == pytest.approx(asked, rel=0.01, abs=1e-6)
    # the completion checks of the controller on the slider, as the API's motion reports them
    motion = resp.value.json()
    checks = page.locator("#replay-checks")
    wait_until(lambda: "task done" in checks.inner_text(), 10, "the completion checks")
    first = checks.locator("tr").first.inner_text()
    assert ("yes" in first) == motion["inspect"]["done"]
    assert "worst joint" in checks.inner_text() and "bodies touching the scene" in checks.inner_text()

    with page.expect_download() as dl:
        page.click("#download-path")
    doc = json.loads(Path(dl.value.path()).read_text())
    assert dl.value.suggested_filename.startswith(f"stepstone-job{job['id']}-")
    assert doc["schema"] == "stepstone.path/2"
    assert len(doc["points"]) == job["points_count"]
    assert {"gamma", "theta", "f", "evaluations", "kind"} <= set(doc["points"][0])
    page.set_viewport_size(PHONE)
    page.wait_for_timeout(500)
    assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"] + 1
    shot(page, "job-phone")


def test_job_page_shows_robustness_per_kind(page, server):
    """A job run with the per-kind robustness report shows it as a table, the API's numbers."""
    made = _post(f"{server}/api/jobs", {"task": "HILL", "method": "STOC2", "budget": 12, "seed": 3,
                                        "options": {"batch_size": 4, "robustness_runs": 0,
                                                    "robustness_report_runs": 32}})
    job = wait_job(server, made["id"])
    report = _get(f"{server}/api/jobs/{job['id']}")["final"]["robustness_report"]
    assert report["runs"] == 32
    page.goto(f"{server}/#/jobs/{job['id']}")
    table = page.locator("#robustness-table")
    table.wait_for()
    kinds = list(report["by_kind"])
    assert kinds == ["placement", "speed", "push", "friction", "mass"]
    for kind in kinds:
        cells = table.locator(f"tbody tr[data-kind='{kind}'] td").all_inner_texts()
        want = [f"{report['by_kind'][kind][m]['survived']}/{report['by_kind'][kind][m]['runs']}"
                for m in ("small", "large", "both")]
        assert cells == want, kind
    total = table.locator("tbody tr[data-kind='every kind'] td").all_inner_texts()[2]
    assert total == f"{report['survived']}/32"
    shot(page, "job-robustness")


def test_cancel_a_running_job_from_the_ui(page, server):
    page.goto(f"{server}/#/new")
    page.locator("#f-methods input").first.wait_for()
    for box in page.locator("#f-methods input").all():
        box.uncheck()
    page.check("#f-methods input[value=STOC2]")
    assert page.inner_text("button[type=submit]") == "Start job"
    page.fill("#f-budget", "20000")
    page.click("button[type=submit]")
    page.wait_for_url("**/#/jobs/*")
    job_id = int(page.url.rsplit("/", 1)[1])
    page.locator(".page-head .badge[data-state=running]").wait_for(timeout=60_000)
    page.locator("#path-table tbody tr").first.wait_for(timeout=30_000)
    page.click("#cancel-job")
    page.locator(".page-head .badge[data-state=cancelled]").wait_for(timeout=60_000)
    assert _get(f"{server}/api/jobs/{job_id}")["state"] == "cancelled"
    assert page.locator("#resume-job").is_visible()
    assert page.locator("#cancel-job").is_disabled()
    shot(page, "job-cancelled")
    # the runs list shows it, and its filters work
    page.goto(f"{server}/#/?state=cancelled")
    page.locator(f"tr[data-job='{job_id}']").wait_for()
    assert page.locator("tr[data-job]").count() == 1
    page.select_option("select[name=state]", "finished")
    page.locator(f"tr[data-job='{job_id}']").wait_for(state="detached")
    shot(page, "runs")


def test_a_3d_job_from_the_form_replays_in_3d(page, server):
    """Pick the 3D biped in the form, run one method, and turn the camera on its replay."""
    page.goto(f"{server}/#/new")
    page.locator("#f-character option[value='3d']").wait_for(state="attached")
    page.select_option("#f-character", "3d")
    page.select_option("#f-task", "HILL")
    for box in page.locator("#f-methods input").all():
        box.set_checked(box.get_attribute("value") == "STOC3")
    page.fill("#f-budget", "30")
    page.locator("details.advanced summary").click()
    page.fill("#f-options\\.robustness_runs", "0")
    page.click("button[type=submit]")
    page.wait_for_url(re.compile(r".*#/jobs/\d+$"))
    job_id = int(page.url.rsplit("/", 1)[1])
    job = wait_job(server, job_id, timeout=300)
    assert job["character"] == "3d" and job["state"] == "finished"
    page.reload()
    page.get_by_role("heading", name=re.compile(r"HILL · STOC3 · 3d")).wait_for()
    canvas = page.locator("#replay-canvas")
    wait_until(lambda: int(canvas.get_attribute("data-drawn")) > 10 and canvas.get_attribute("data-gamma"),
               60, "the 3D replay to draw frames")
    assert canvas.get_attribute("data-view") == "turned"  # a 3D character starts with a turned camera
    assert canvas.get_attribute("data-renderer") == "webgl"  # drawn in 3D (three.js), not the 2D fallback

    assert canvas_colours(page) > 5, "the 3D replay canvas looks blank"
    shot(page, "job-replay-3d")
    page.click("button.replay-view[data-view=front]")
    assert canvas.get_attribute("data-view") == "front"
    page.wait_for_timeout(200)
    shot(page, "job-replay-3d-front")
    box = canvas.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2 + 30, steps=5)
    page.mouse.up()
    assert canvas.get_attribute("data-view") == "turned"  # dragging orbits the camera
    page.wait_for_timeout(200)
    assert canvas_colours(page) > 5, "the turned replay canvas looks blank"


def test_a_robust_job_from_the_form(page, server):
    """Robust evaluation from the form: off by default, its fields checked against the server's bounds
    (from /openapi.json) before sending, the server's 422 on the field too, and the job it starts
    stored with options.robust as filled in; the job page says it is robust."""
    sel = {k: f"#f-options\\.robust\\.{k}" for k in ("scenarios", "magnitude", "max_fail_share", "fail_penalty")}
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" and "/api/jobs" in r.url else None)
    # without the OpenAPI document the form has no bounds of its own: the server's 422 names the field
    page.route("**/openapi.json", lambda route: route.abort())
    page.goto(f"{server}/#/new")
    page.locator("#f-methods input").first.wait_for()
    assert page.locator("#robust-fields").is_hidden() and not page.is_checked("#f-options\\.robust")
    page.check("#f-options\\.robust")
    assert [page.input_value(s) for s in sel.values()] == ["8", "mixed", "0", "1"]
    page.select_option("#f-task", "HILL")
    for box in page.locator("#f-methods input").all():
        box.set_checked(box.get_attribute("value") == "STOC2")
    page.fill("#f-budget", "3")
    page.locator("details.advanced summary").click()
    page.fill("#f-options\\.robustness_runs", "0")
    page.fill(sel["scenarios"], "40")
    page.click("button[type=submit]")
    page.locator("#err-options\\.robust\\.scenarios").filter(has_text="less than or equal to 32").wait_for()
    assert "invalid" in page.locator(".field[data-field='options.robust.scenarios']").get_attribute("class")
    assert len(posts) == 1 and "#/new" in page.url
    page.unroute("**/openapi.json")

    # with the document: the same bound, checked in the page (nothing is sent)
    page.reload()
    page.locator("#f-methods input").first.wait_for()
    page.select_option("#f-task", "HILL")
    for box in page.locator("#f-methods input").all():
        box.set_checked(box.get_attribute("value") == "STOC2")
    page.fill("#f-budget", "3")
    page.locator("details.advanced summary").click()
    page.fill("#f-options\\.robustness_runs", "0")
    page.check("#f-options\\.robust")
    page.fill(sel["scenarios"], "40")
    page.fill(sel["max_fail_share"], "1")
    page.click("button[type=submit]")
    page.locator("#err-options\\.robust\\.scenarios").filter(has_text="less than or equal to 32").wait_for()
    assert page.inner_text("#err-options\\.robust\\.max_fail_share") == "Input should be less than 1"
    assert len(posts) == 1
    shot(page, "form-robust-validation")
    page.set_viewport_size(PHONE)
    page.wait_for_timeout(300)
    assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"] + 1
    page.set_viewport_size(LAPTOP)

    page.fill(sel["scenarios"], "2")
    page.select_option(sel["magnitude"], "small")
    page.fill(sel["max_fail_share"], "0.5")
    page.fill(sel["fail_penalty"], "2")
    page.click("button[type=submit]")
    page.wait_for_url(re.compile(r".*#/jobs/\d+$"))
    job_id = int(page.url.rsplit("/", 1)[1])
    stored = _get(f"{server}/api/jobs/{job_id}")
    assert (stored["task"], stored["method"], stored["budget"]) == ("HILL", "STOC2", 3)
    assert stored["options"]["robust"] == {"scenarios": 2, "magnitude": "small", "max_fail_share": 0.5,
                                           "fail_penalty": 2.0, "kinds": None}
    page.locator("#job-options").filter(has_text="robust: K 2, small, fails past 50 % failed, penalty 2").wait_for()
    job = wait_job(server, job_id)
    assert job["state"] == "finished", job.get("failure_reason")
    assert job["simulations"] >= 3 * job["evaluations"] > 0  # K + 1 simulations per evaluation
    shot(page, "job-robust")


def test_a_region_job_draws_its_map_live_and_replays_a_picked_point(page, server, rendering):
    """A 2-D continuation (POST /api/regions): its page draws the region as a map that grows while the
    job runs, the dense check once it has finished, and replays the controller at a picked point."""
    made = _post(f"{server}/api/regions", {"task": "STEPUP", "axis": "edge", "axis_range": [-0.02, 0.04],
                                           "gamma_target": 0.06, "rib_spacing": 0.03, "spine_budget": 60,
                                           "rib_budget": 25, "seed": 3})
    assert made["kind"] == "region"
    page.goto(f"{server}/#/jobs/{made['id']}")
    mapped = page.locator("#region-map")
    mapped.wait_for()
    drawn = lambda: int(mapped.get_attribute("data-points"))  # noqa: E731
    first = wait_until(lambda: drawn() > 0 and _get(f"{server}/api/jobs/{made['id']}")["state"] == "running"
                       and drawn(), 60, "the first controllers on the map of a running region")
    wait_until(lambda: drawn() > first, 60, "the map to grow live")
    shot(page, "region-live")
    job = wait_job(server, made["id"], timeout=180)
    assert job["state"] == "finished", job.get("failure_reason")
    view = _get(f"{server}/api/jobs/{made['id']}/region")
    wait_until(lambda: int(mapped.get_attribute("data-cells")) == view["check"]["centres"], 20,
               "the dense check on the map")
    assert drawn() == len(view["points"])
    # what Plotly plots is the API's map: every controller, and the check's cells done and not done
    plotted = page.evaluate("""() => {
        const gd = document.querySelector('#region-map');
        const pts = gd.data.find((t) => t.meta && t.meta.role === 'region-points');
        const cells = gd.data.filter((t) => t.meta && t.meta.role === 'region-check');
        return {n: pts.x.length, cells: cells.reduce((n, t) => n + t.x.length, 0)};
    }""")
    assert plotted == {"n": len(view["points"]), "cells": view["check"]["centres"]}
    c = view["check"]
    assert f"{c['done']} of {c['centres']} cell centres" in page.inner_text("#region-check")
    assert page.locator("#region-subruns tbody tr").count() == len(view["subruns"])

    # pick a stored rib controller: the server simulates theta(gamma, value) in that scene
    rib = next(p for p in reversed(view["points"]) if p["role"] == "rib")
    page.fill("#region-gamma", str(rib["gamma"]))
    page.fill("#region-value", str(rib["value"]))
    with page.expect_response(lambda r: "/region/motion?" in r.url and r.ok):
        page.click("#region-replay")
    canvas = page.locator("#replay-canvas")
    wait_until(lambda: canvas.get_attribute("data-value") and int(canvas.get_attribute("data-drawn")) > 10, 30,
               "the picked point's replay")
    assert float(canvas.get_attribute("data-value")) == pytest.approx(rib["value"])
    assert "task done" in page.inner_text("#replay-status")
    assert canvas_colours(page) > 5, "the replay canvas looks blank"
    assert page.evaluate("""() => document.querySelector('#region-map').data
        .some((t) => t.meta && t.meta.role === 'region-picked')""")
    # the picked point's video: MuJoCo's render of the same run, in the scene at that point
    page.click("#render-video")
    page.locator("#replay-video[data-loaded='1']").wait_for(timeout=120_000)
    assert float(page.get_attribute("#replay-video", "data-value")) == pytest.approx(rib["value"])
    assert "edge =" in page.inner_text("#video-status") and "camera" in page.inner_text("#video-status")
    with page.expect_download() as dl:
        page.click("#download-region")
    doc = json.loads(Path(dl.value.path()).read_text())
    assert doc["schema"] == "stepstone.region/1" and doc["check"] == view["check"]
    shot(page, "region-finished")
    # the runs list says which job is a region
    page.goto(f"{server}/#/")
    page.locator(f"tr[data-job='{made['id']}']").filter(has_text="region (edge)").wait_for()


def test_a_region_from_the_form(page, server):
    """The dashboard's "New region" form: its inputs follow the task and axis, a box that does not hold
    the axis's value0 is refused at that field with nothing queued, and a good one lands on its map."""
    before = _get(f"{server}/api/jobs?limit=200")["count"]
    page.goto(f"{server}/#/new-region")
    page.select_option("#f-task", "HILL")
    assert page.locator("#f-axis option").all_inner_texts()[0].startswith("friction")
    page.select_option("#f-task", "STEPUP")
    assert (page.input_value("#f-axis_range\\.low"), page.input_value("#f-axis_range\\.high")) == ("-0.1", "0.1")
    stepup = next(t for t in _get(f"{server}/api/tasks") if t["name"] == "STEPUP")
    assert float(page.input_value("#f-rib_spacing")) == pytest.approx(5 * stepup["delta_gamma"])  # the server's default
    page.fill("#f-axis_range\\.low", "0.02")
    page.fill("#f-axis_range\\.high", "0.04")
    page.click("button[type=submit]")
    page.locator("#err-axis_range").filter(has_text="value0").wait_for()
    assert "invalid" in page.locator(".field[data-field=axis_range]").get_attribute("class")
    assert _get(f"{server}/api/jobs?limit=200")["count"] == before and "#/new-region" in page.url
    shot(page, "region-form-validation")
    for name, value in {"axis_range\\.low": "-0.02", "gamma_target": "0.06", "rib_spacing": "0.03",
                        "spine_budget": "60", "rib_budget": "25", "refine": "1", "gamma_margin": "0.02",
                        "seed": "3"}.items():
        page.fill(f"#f-{name}", value)
    page.check("#f-extend_ribs")
    page.click("button[type=submit]")
    page.wait_for_url("**/#/jobs/*")
    job_id = int(page.url.rsplit("/", 1)[1])
    page.locator("#region-map").wait_for()
    spec = _get(f"{server}/api/jobs/{job_id}")["region"]
    assert (spec["task"], spec["axis"], spec["axis_range"], spec["refine"], spec["seed"], spec["gamma_margin"],
            spec["extend_ribs"]) == ("STEPUP", "edge", [-0.02, 0.04], 1, 3, 0.02, True)
    # the page says how its theta(gamma, value) is made: a margin family's is the rib before's
    page.locator("#region-summary").filter(has_text="Refinement").wait_for()
    assert "the controller of the rib before the point" in page.inner_text("#region-summary")
    _post(f"{server}/api/jobs/{job_id}/cancel", {})
    wait_job(server, job_id)


def test_a_robust_region_from_the_form_is_coloured_by_robustness(page, server):
    """The New region form's robust group: a bad K is refused at its field before anything is sent; on,
    the region's sub-runs are robust and its map can colour the controllers by the share of their
    scenarios they survived."""
    before = _get(f"{server}/api/jobs?limit=200")["count"]
    page.goto(f"{server}/#/new-region")
    page.select_option("#f-task", "STEPUP")
    assert page.locator("#robust-fields").is_hidden()
    page.check("#f-robust")
    for name, value in {"axis_range\\.low": "-0.02", "axis_range\\.high": "0.04", "gamma_target": "0.06",
                        "rib_spacing": "0.03", "spine_budget": "40", "rib_budget": "15", "seed": "3",
                        "robust\\.scenarios": "40"}.items():
        page.fill(f"#f-{name}", value)
    page.click("button[type=submit]")
    page.locator("#err-robust\\.scenarios").filter(has_text="32").wait_for()
    assert _get(f"{server}/api/jobs?limit=200")["count"] == before and "#/new-region" in page.url
    page.fill("#f-robust\\.scenarios", "2")
    page.select_option("#f-robust\\.magnitude", "small")
    page.fill("#f-robust\\.max_fail_share", "0.5")  # one of the two may fail: survived 50 % or 100 %
    page.click("button[type=submit]")
    page.wait_for_url("**/#/jobs/*")
    job_id = int(page.url.rsplit("/", 1)[1])
    spec = _get(f"{server}/api/jobs/{job_id}")["region"]
    assert spec["robust"] == {"scenarios": 2, "magnitude": "small", "max_fail_share": 0.5, "fail_penalty": 1.0,
                              "kinds": None}
    mapped = page.locator("#region-map")
    mapped.wait_for()
    page.locator("#region-colour").wait_for()
    page.select_option("#region-colour", "survived")

    def coloured():
        return page.evaluate("""() => {
            const gd = document.querySelector('#region-map');
            const pts = gd.data.find((t) => t.meta && t.meta.role === 'region-points');
            if (!pts) return null;
            return {title: pts.marker.colorbar.title.text, known: pts.marker.color.filter((c) => c !== null)};
        }""")

    # the map redraws on the next animation frame: until then it still shows the f colouring
    got = wait_until(lambda: (c := coloured()) and c["title"] == "survived" and c["known"] and c, 90,
                     "controllers coloured by robustness")
    assert all(0 <= c <= 1 for c in got["known"])
    view = _get(f"{server}/api/jobs/{job_id}/region")
    assert view["robust"]["scenarios"] == 2
    assert {p["survived"] for p in view["points"] if p["survived"] is not None} <= {0.0, 0.5, 1.0}
    shot(page, "region-robust")
    _post(f"{server}/api/jobs/{job_id}/cancel", {})
    wait_job(server, job_id)
