"""The app factory: `create_app(settings)` builds the API, and the dashboard at /."""

from __future__ import annotations

import contextlib
import logging
import threading
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from stepstone.runspec import MAX_BUDGET
from stepstone_service import bundled, videos
from stepstone_service.api import errors
from stepstone_service.api.cache import ResponseCache
from stepstone_service.api.limits import AllowedHosts, BodyLimit, JsonOnly, StreamLimit
from stepstone_service.api.routes import catalogue, experiments, health, jobs, regions
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

log = logging.getLogger("stepstone.api")
FRONTEND = bundled.folder("frontend", "frontend")  # the wheel's copy, or the repository's frontend/


def _plotly_js() -> Path:
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def create_app(settings: Settings | None = None, *, storage: Storage | None = None, runner=None) -> FastAPI:
    """The API. With settings.embedded_runner (and no runner given), a runner is
    started with the app and stopped with it."""
    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        if app.state.runner is None and settings.embedded_runner:
            from stepstone_service.runner import Runner, make_evaluator

            app.state.runner = Runner(app.state.storage, make_evaluator(settings), max_jobs=settings.runner_jobs,
                                      lease_s=settings.lease_s, poll_s=settings.poll_s).start()
            app.state.owns_runner = True
        yield
        app.state.videos.close()  # the render workers, if any started
        if app.state.owns_runner:
            app.state.runner.stop()

    app = FastAPI(title="Stepstone", version="0.1.0", lifespan=lifespan,
                  description="Continuation methods for adapting simulated walking skills (Yin et al. 2008), "
                              "as a service: submit jobs, watch them live, download controller paths.")
    app.state.settings = settings
    app.state.storage = storage or Storage(settings.database_url)
    if settings.examples and storage is None:
        from stepstone_service.examples import load_examples

        try:
            load_examples(app.state.storage)
        except Exception:  # examples are a convenience: never a reason not to serve
            log.exception("loading the example experiments failed")
    app.state.runner = runner
    app.state.owns_runner = False
    app.state.motion_slots = threading.BoundedSemaphore(max(1, settings.motion_workers))
    # /video: renders in worker processes (started at the first one), sharing the motion slots
    app.state.videos = videos.VideoStore(settings.video_dir or videos.default_folder(settings.database_url),
                                         max_bytes=settings.video_cache_mb * 1e6, size=settings.video_size,
                                         slots=app.state.motion_slots, workers=settings.motion_workers)
    app.state.response_cache = ResponseCache(ttl_s=settings.response_cache_s) if settings.response_cache_s > 0 else None

    # The caps and guards, outermost first (each answers before anything inside it runs; limits.py)
    app.add_middleware(StreamLimit, max_streams=settings.max_streams, retry_after_s=settings.retry_after_s)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(JsonOnly)
    app.add_middleware(AllowedHosts, allowed_hosts=settings.allowed_hosts)
    errors.install(app)  # one error shape for every status

    for module in (health, catalogue, jobs, regions, experiments):
        app.include_router(module.router)
    _openapi_caps(app, settings)

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js():
        return FileResponse(_plotly_js(), media_type="application/javascript")

    if FRONTEND.is_dir():
        app.mount("/", StaticFiles(directory=FRONTEND, html=True), name="dashboard")
    return app


def _openapi_caps(app: FastAPI, settings: Settings) -> None:
    """The OpenAPI schema with this server's budget cap as every budget's maximum (the models
    carry MAX_BUDGET; `check(max_budget=)` enforces the lower STEPSTONE_MAX_BUDGET)."""
    plain = app.openapi
    cap = min(int(settings.max_budget), MAX_BUDGET)

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = plain()
            for name, component in schema.get("components", {}).get("schemas", {}).items():
                if name in ("RunSpec", "ExperimentSpec", "ResumeRequest"):
                    budget = component.get("properties", {}).get("budget", {})
                    for form in (budget, *budget.get("anyOf", [])):
                        if form.get("type") == "integer" or "maximum" in form:
                            form["maximum"] = cap
        return app.openapi_schema

    app.openapi = openapi
