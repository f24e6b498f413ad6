"""The app factory: `create_app(settings)` builds the API, and the dashboard at /."""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from stepstone.errors import InvalidInput
from stepstone_service.api.routes import catalogue, experiments, health, jobs
from stepstone_service.settings import Settings
from stepstone_service.storage import Conflict, NotFound, Storage

log = logging.getLogger("stepstone.api")
FRONTEND = Path(__file__).resolve().parents[3] / "frontend"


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

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        length = request.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > settings.max_body_bytes):
            return JSONResponse({"detail": f"request body over {settings.max_body_bytes} bytes"}, status_code=413)
        return await call_next(request)

    @app.exception_handler(NotFound)
    async def _not_found(request, err):
        return JSONResponse({"detail": str(err)}, status_code=404)

    @app.exception_handler(Conflict)
    async def _conflict(request, err):
        return JSONResponse({"detail": str(err)}, status_code=409)

    @app.exception_handler(InvalidInput)
    async def _invalid(request, err):
        return JSONResponse({"detail": [{"type": "value_error", "loc": ["path"], "msg": str(err)}]},
                            status_code=422)

    @app.exception_handler(RequestValidationError)
    async def _validation(request, err):
        detail = [{k: v for k, v in e.items() if k in ("type", "loc", "msg")} for e in err.errors()]
        return JSONResponse({"detail": detail}, status_code=422)

    for module in (health, catalogue, jobs, experiments):
        app.include_router(module.router)

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js():
        return FileResponse(_plotly_js(), media_type="application/javascript")

    if FRONTEND.is_dir():
        app.mount("/", StaticFiles(directory=FRONTEND, html=True), name="dashboard")
    return app
