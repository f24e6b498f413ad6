"""GET /api/jobs/{id}/video: a job's controller at a gamma, rendered by MuJoCo in a worker process,
cached on disk, bounded by the motion slots; and the job page playing it in a real browser.

Renders are small (160x90) to keep each test to seconds; a whole run is still ~330 frames."""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from live_server import stepstone_server
from media import decode_video

from stepstone import replay
from stepstone.runspec import RunSpec
from stepstone.tasks import get_task
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

pytestmark = pytest.mark.slow
SIZE = (160, 90)
TOKEN = {"Authorization": "Bearer s3cret"}


def _one_shape(resp, status: int, type_: str | None = None, loc: list | None = None) -> dict:
    assert resp.status_code == status, (resp.status_code, resp.text)
    body = resp.json()
    assert set(body) == {"detail"} and len(body["detail"]) >= 1, body
    first = body["detail"][0]
    assert set(first) == {"type", "loc", "msg"} and first["msg"], first
    if type_ is not None:
        assert first["type"] == type_, body
    if loc is not None:
        assert first["loc"] == loc, body
    return first


def _stored_job(storage: Storage, points: int = 3) -> int:
    """A finished HILL job with `points` path points (the nominal controller at gamma 0, 1, 2...)."""
    job = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=100, seed=0).check())
    storage.claim_job("t", lease_s=3600)
    theta = get_task("HILL").named(get_task("HILL").theta0())
    storage.record_step(job.id, "t", lease_s=3600, checkpoint={}, progress={"evaluations": points}, points=[
        {"seq": i, "gamma": float(i), "theta": theta, "f": 0.1, "terms": {}, "evaluations": i + 1,
         "simulations": i + 1, "wall_s": 0.0, "kind": "advance"} for i in range(points)])
    storage.finish_job(job.id, "t", state="finished", stop_reason="reached target")
    return job.id


# --- the refusals, in process (nothing renders)


@pytest.fixture
def app(tmp_path):
    storage = Storage(f"sqlite:///{tmp_path / 'video.db'}")
    app = create_app(Settings(database_url=storage.url, embedded_runner=False, examples=False,
                              api_token="s3cret", video_size=SIZE), storage=storage)
    yield app
    storage.close()


def test_refusals_in_the_one_shape(app):
    storage = app.state.storage
    job = _stored_job(storage)
    queued = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=10, seed=0).check())
    url = f"/api/jobs/{job}/video"
    with TestClient(app) as c:
        _one_shape(c.get(url, params={"gamma": 1.5}), 401, "unauthorized")  # it renders: the token guards it
        _one_shape(c.get("/api/jobs/999/video", params={"gamma": 1}, headers=TOKEN), 404, "not_found", ["path"])
        _one_shape(c.get(f"/api/jobs/{queued.id}/video", params={"gamma": 0}, headers=TOKEN), 422,
                   loc=["path", "job_id"])  # no path points yet
        bad = _one_shape(c.get(url, params={"gamma": 1, "camera": "top"}, headers=TOKEN), 422, loc=["query", "camera"])
        assert "side" in bad["msg"] and "track" in bad["msg"]
        off = _one_shape(c.get(url, params={"gamma": 7.5}, headers=TOKEN), 422, loc=["query", "gamma"])
        assert "outside the path" in off["msg"]
        _one_shape(c.get(url, params={"gamma": "nan"}, headers=TOKEN), 422, loc=["query", "gamma"])
        _one_shape(c.get(url, headers=TOKEN), 422, loc=["query", "gamma"])
        # every slot busy (a /motion simulation or another render): an uncached video is a 503 at once
        slots = c.app.state.motion_slots
        assert slots.acquire(blocking=False)
        try:
            started = time.monotonic()
            busy = c.get(url, params={"gamma": 1.5, "camera": "front"}, headers=TOKEN)
            _one_shape(busy, 503, "busy")
            assert int(busy.headers["retry-after"]) > 0 and time.monotonic() - started < 1
            assert "STEPSTONE_MOTION_WORKERS" in busy.json()["detail"][0]["msg"]
        finally:
            slots.release()
        assert c.app.state.videos.renders == 0
        assert c.get("/health").json()["status"] == "ok"
        schema = c.get("/openapi.json").json()["paths"]["/api/jobs/{job_id}/video"]["get"]
        assert {"200", "304", "401", "404", "422", "500", "501", "503"} <= set(schema["responses"])
        assert "video/mp4" in schema["responses"]["200"]["content"]
        camera = next(p for p in schema["parameters"] if p["name"] == "camera")
        assert camera["schema"]["enum"] == ["side", "front", "track"]


# stand-ins for the worker's render function (the spawned worker imports them from this module)
def _render_raises(*args) -> dict:
    raise ValueError("a bug in the renderer")


def _render_dies(*args) -> dict:
    import os

    os._exit(3)


def test_a_failed_render_is_a_500_and_leaves_nothing_behind(app, monkeypatch):
    from stepstone_service import videos

    job = _stored_job(app.state.storage)
    url = f"/api/jobs/{job}/video"
    with TestClient(app) as c:
        store = c.app.state.videos
        for stand_in, says in ((_render_raises, "a bug in the renderer"), (_render_dies, "worker died"),
                               (_render_raises, "a bug in the renderer")):  # a dead pool is replaced
            monkeypatch.setattr(videos, "_render_in_worker", stand_in)
            failed = _one_shape(c.get(url, params={"gamma": 1.5}, headers=TOKEN), 500, "render_failed")
            assert says in failed["msg"], failed
            assert store.renders == 0 and store.bytes == 0
            assert [p.name for p in store.folder().iterdir()] == []  # no file, no temporary one
            assert c.get("/health").json()["status"] == "ok"
            assert c.app.state.motion_slots.acquire(blocking=False)  # the slot was given back
            c.app.state.motion_slots.release()
        assert store.failures == 3


# --- a real server, a real job, real renders


def _get(url: str, timeout: float = 120, headers: dict | None = None):
    """(status, headers, body) of a GET, errors included."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as err:
        return err.code, err.headers, err.read()


def _json(url: str):
    status, _, body = _get(url, timeout=10)
    assert status == 200, (status, body)
    return json.loads(body)


def _wait(fn, timeout: float, what: str, interval: float = 0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = fn()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """`stepstone serve` (in-process evaluator, embedded runner) rendering 160x90 videos into a folder
    of its own, and a finished job it ran."""
    work = tmp_path_factory.mktemp("video")
    videos = work / "videos"
    with stepstone_server(work, STEPSTONE_VIDEO_SIZE=f"{SIZE[0]}x{SIZE[1]}", STEPSTONE_VIDEO_DIR=str(videos),
                          STEPSTONE_POLL_S="0.2") as base:
        req = urllib.request.Request(f"{base}/api/jobs", method="POST", headers={"Content-Type": "application/json"},
                                     data=json.dumps({"task": "HILL", "method": "STOC3", "budget": 60, "seed": 2,
                                                      "options": {"batch_size": 4, "robustness_runs": 0}}).encode())
        with urllib.request.urlopen(req, timeout=10) as r:
            job_id = json.loads(r.read())["id"]
        job = _wait(lambda: (j := _json(f"{base}/api/jobs/{job_id}"))["state"] in ("finished", "failed") and j,
                    120, "the job to end", interval=0.5)
        assert job["points_count"] >= 3, job
        yield {"base": base, "videos": videos, "job": job, "work": work}


def _videos(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.mp4") if not p.name.startswith("."))


def test_the_video_is_the_recorded_run_rendered_once_and_cached(server, rendering, tmp_path):
    base, folder, job = server["base"], server["videos"], server["job"]
    points = _json(f"{base}/api/jobs/{job['id']}/points")["data"]
    gamma = points[-1]["gamma"]
    url = f"{base}/api/jobs/{job['id']}/video?gamma={gamma!r}&camera=side"
    answers = {}

    def fetch(name, u):
        answers[name] = _get(u)

    first = threading.Thread(target=fetch, args=("first", url + "&download=1"))
    started = time.monotonic()
    first.start()
    # the render is under way once its worker writes a temporary file
    _wait(lambda: folder.is_dir() and any(p.name.startswith(".") for p in folder.iterdir()), 60, "the render")
    # meanwhile: the same video joins that render (one render per key) ...
    second = threading.Thread(target=fetch, args=("second", url))
    second.start()
    # ... another one finds the only slot taken: a 503 with Retry-After, at once
    t = time.monotonic()
    status, headers, body = _get(f"{base}/api/jobs/{job['id']}/video?gamma={points[1]['gamma']!r}")
    assert status == 503 and int(headers["Retry-After"]) > 0, (status, body)
    assert json.loads(body)["detail"][0]["type"] == "busy" and time.monotonic() - t < 2
    # ... and the API answers on (the render is in another process)
    t = time.monotonic()
    assert _json(f"{base}/health")["status"] == "ok" and time.monotonic() - t < 1
    assert _json(f"{base}/api/jobs/{job['id']}")["id"] == job["id"]
    first.join(120)
    second.join(120)
    render_s = time.monotonic() - started

    status, headers, body = answers["first"]
    assert status == 200, body[:300]
    assert headers["Content-Type"] == "video/mp4" and headers["X-Stepstone-Video"] == "rendered"
    assert headers["Content-Disposition"] == (
        f'attachment; filename="stepstone-job{job["id"]}-hill-g{gamma:g}-side.mp4"')
    assert headers["ETag"] and "no-cache" in headers["Cache-Control"]
    s_status, s_headers, s_body = answers["second"]
    assert s_status == 200 and s_body == body and "Content-Disposition" not in s_headers
    assert len(_videos(folder)) == 1  # one render for both

    # the whole recorded run (and its walk-on footfalls), at 30 fps, at the server's size
    out = tmp_path / "video.mp4"
    out.write_bytes(body)
    ctrl = _json(f"{base}/api/jobs/{job['id']}/controller?gamma={gamma!r}")
    task = get_task("HILL")
    rec = replay.record("HILL", gamma, [ctrl["theta"][name] for name in task.parameter_names])
    n, size, fps = decode_video(out)
    assert (n, size, fps) == (len(rec.qpos), SIZE, 30)
    assert n > 200  # ~11 s

    # again: from the cache, fast, the same file, no new render
    t = time.monotonic()
    status, headers, again = _get(url)
    cached_s = time.monotonic() - t
    assert status == 200 and again == body and headers["X-Stepstone-Video"] == "cached"
    assert cached_s < 1 and cached_s < render_s / 5, (cached_s, render_s)
    assert len(_videos(folder)) == 1 and not any(p.name.startswith(".") for p in folder.iterdir())
    # revalidation by ETag: nothing sent again
    status, _, empty = _get(url, headers={"If-None-Match": headers["ETag"]})
    assert status == 304 and empty == b""
    # a cached video needs no slot, and a range of it is served (a <video> may ask for one)
    status, headers, part = _get(url, headers={"Range": "bytes=0-99"})
    assert status == 206 and part == body[:100]


def test_without_egl_the_video_is_a_clear_501_and_the_api_stays_healthy(tmp_path):
    """Mesa's EGL finds no driver: the workers cannot render; the API says so and serves on."""
    work = tmp_path / "no-egl"
    work.mkdir()
    storage = Storage(f"sqlite:///{work / 'stepstone.db'}")
    job = _stored_job(storage)
    storage.close()
    with stepstone_server(work, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent.json", MUJOCO_GL="egl",
                          STEPSTONE_VIDEO_SIZE="160x90") as base:
        for _ in range(2):  # the second is answered from what the first found out
            status, _, body = _get(f"{base}/api/jobs/{job}/video?gamma=1.5", timeout=60)
            assert status == 501, (status, body)
            detail = json.loads(body)["detail"]
            assert detail[0]["type"] == "render_unavailable" and detail[0]["loc"] == []
            assert "MuJoCo cannot render here" in detail[0]["msg"] and "apt-get install libegl1" in detail[0]["msg"]
        assert _json(f"{base}/health")["status"] == "ok"
        assert _json(f"{base}/api/jobs/{job}")["state"] == "finished"
        motion = _json(f"{base}/api/jobs/{job}/motion?gamma=1.5")  # simulations need no GL
        assert motion["fps"] == 30
        # the slot was given back: another video is refused the same way, not with a 503
        status, _, _ = _get(f"{base}/api/jobs/{job}/video?gamma=0.5&camera=track", timeout=60)
        assert status == 501


# --- the job page plays it (Chromium via Playwright, as tests/test_dashboard.py drives it)


def test_the_job_page_renders_and_plays_the_video(server, rendering, browser):
    base, job = server["base"], server["job"]
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.set_default_timeout(20_000)
    try:
        # this Chromium plays H.264 MP4 (Debian's build has the codec)
        assert page.evaluate("document.createElement('video').canPlayType('video/mp4; codecs=\"avc1.42E01E\"')") \
            == "probably"
        page.goto(f"{base}/#/jobs/{job['id']}")
        page.locator("#render-video").wait_for()
        page.locator("#replay-canvas[data-gamma]").wait_for(timeout=30_000)  # the replay is up beside it
        page.select_option("#video-camera", "track")
        page.click("#render-video")
        page.locator("#video-status.loading").wait_for(timeout=5_000)  # it says it is rendering
        assert page.locator("#render-video").is_disabled()
        page.locator("#replay-video[data-loaded='1']").wait_for(timeout=120_000)
        video = page.evaluate("""() => { const v = document.querySelector('#replay-video');
            return {duration: v.duration, width: v.videoWidth, height: v.videoHeight, ready: v.readyState,
                    error: v.error && v.error.code, src: v.src, camera: v.dataset.camera}; }""")
        assert video["duration"] > 5 and video["error"] is None and video["ready"] >= 1, video
        assert (video["width"], video["height"]) == SIZE and video["src"].startswith("blob:")
        assert video["camera"] == "track"
        assert "track camera" in page.inner_text("#video-status")
        assert page.locator("#replay-video").is_visible() and page.locator("#render-video").is_enabled()
        # it plays: its clock moves
        page.evaluate("document.querySelector('#replay-video').play()")
        page.wait_for_function("document.querySelector('#replay-video').currentTime > 0.3", timeout=10_000)
        with page.expect_download() as dl:
            page.click("#download-video")
        gamma = float(page.get_attribute("#replay-video", "data-gamma"))
        assert dl.value.suggested_filename == f"stepstone-job{job['id']}-hill-g{gamma:g}-track.mp4"
        assert Path(dl.value.path()).read_bytes()[4:8] == b"ftyp"  # an MP4
        artifacts = Path(__file__).parent / "artifacts"
        artifacts.mkdir(exist_ok=True)
        page.screenshot(path=str(artifacts / "job-video.png"), full_page=True)
    finally:
        context.close()
    assert not errors, f"JavaScript errors on the page: {errors}"
