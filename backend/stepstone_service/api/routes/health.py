from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

router = APIRouter(tags=["health"])


@router.get("/health")
def health() -> dict:
    """The process is up."""
    return {"status": "ok"}


@router.get("/ready")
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
