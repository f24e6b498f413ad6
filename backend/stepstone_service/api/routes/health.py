from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict

from stepstone_service.api.errors import responses

router = APIRouter(tags=["health"])


class ReadyPublic(BaseModel):
    model_config = ConfigDict(extra="allow")
    ready: bool
    database: bool
    database_error: str | None = None
    runner: bool | None = None


@router.get("/health", responses=responses())
async def health() -> dict:
    """The process is up (answered on the event loop itself, needing no worker thread)."""
    return {"status": "ok"}


@router.get("/ready", responses={**responses(), 200: {"model": ReadyPublic},
                                 503: {"model": ReadyPublic, "description": "not ready: which check failed"}})
def ready(request: Request):
    """The database answers (and, with an embedded runner, the runner is running)."""
    checks = {}
    try:
        checks["database"] = request.app.state.storage.ping()
    except Exception as err:  # a down database is an answer here, not an error
        checks["database"] = False
        checks["database_error"] = str(err)
    runner = request.app.state.runner
    if runner is not None:
        checks["runner"] = runner.is_alive()
    ok = all(v for k, v in checks.items() if not k.endswith("_error"))
    return JSONResponse({"ready": ok, **checks}, status_code=200 if ok else 503)
