"""One error shape for every refusal, whatever its status: FastAPI's 422 shape,

    {"detail": [{"type": "...", "loc": ["body", "budget"], "msg": "..."}]}

`loc` names where the problem is ("body"/"query"/"path"/"header" and the field; empty when it
is the request as a whole), `type` is a stable machine-readable word and `msg` a sentence.
The handlers here turn every exception the API raises (domain errors, validation errors,
Starlette's own 404/405, `ApiError`) into it; the middlewares (limits.py) answer in it too.
`responses(...)` documents the statuses a route can answer in the OpenAPI schema.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from stepstone.errors import InvalidInput
from stepstone_service.api.schemas import ErrorPublic
from stepstone_service.storage import Conflict, NotFound


class ApiError(Exception):
    """A refusal with its status, type, location and message (and headers, e.g. Retry-After)."""

    def __init__(self, status: int, type_: str, msg: str, loc: Sequence[str | int] = (),
                 headers: dict[str, str] | None = None):
        super().__init__(msg)
        self.status, self.type, self.msg, self.loc, self.headers = status, type_, msg, tuple(loc), headers


def error_body(type_: str, msg: str, loc: Sequence[str | int] = ()) -> dict:
    return {"detail": [{"type": type_, "loc": list(loc), "msg": msg}]}


def error_response(status: int, type_: str, msg: str, loc: Sequence[str | int] = (),
                   headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(error_body(type_, msg, loc), status_code=status, headers=headers)


def busy(what: str, retry_after_s: int) -> ApiError:
    """A 503: the server has no room for this now; try again after Retry-After seconds."""
    return ApiError(503, "busy", f"{what}; try again in {retry_after_s} s", headers={"Retry-After": str(retry_after_s)})


# Starlette's own HTTPExceptions (an unknown route, a method a route lacks) by status
_HTTP_TYPES = {400: "bad_request", 401: "unauthorized", 404: "not_found", 405: "method_not_allowed",
               409: "conflict", 413: "too_large", 415: "unsupported_media_type", 429: "too_many", 503: "busy"}


def install(app: FastAPI) -> None:
    """Every exception the routes raise, in the one shape."""

    @app.exception_handler(ApiError)
    async def _api_error(request, err: ApiError):
        return error_response(err.status, err.type, err.msg, err.loc, err.headers)

    @app.exception_handler(NotFound)
    async def _not_found(request, err):
        return error_response(404, "not_found", str(err), ("path",))

    @app.exception_handler(Conflict)
    async def _conflict(request, err):
        return error_response(409, "conflict", str(err), getattr(err, "loc", None) or ("path",))

    @app.exception_handler(InvalidInput)
    async def _invalid(request, err):
        return error_response(422, "value_error", str(err), ("path",))

    @app.exception_handler(RequestValidationError)
    async def _validation(request, err):
        detail = [{"type": e.get("type", "value_error"), "loc": list(e.get("loc", ())), "msg": e.get("msg", "")}
                  for e in err.errors()]
        return JSONResponse({"detail": detail}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request, err: StarletteHTTPException):
        msg = err.detail if isinstance(err.detail, str) else str(err.detail)
        loc = ("path",) if err.status_code == 404 else ()
        return error_response(err.status_code, _HTTP_TYPES.get(err.status_code, "error"), msg, loc,
                              getattr(err, "headers", None))


# --- the OpenAPI side: which statuses a route answers, each in the one shape

_RETRY = {"Retry-After": {"description": "seconds to wait before trying again", "schema": {"type": "integer"}}}
_DESCRIPTIONS = {
    400: ("The Host header is not one this server answers (STEPSTONE_ALLOWED_HOSTS)", None),
    401: ("A bearer token is required (STEPSTONE_API_TOKEN is set) and was missing or wrong",
          {"WWW-Authenticate": {"description": "Bearer", "schema": {"type": "string"}}}),
    404: ("No such job, experiment or task", None),
    409: ("The request conflicts with the resource's state (e.g. cancelling a finished job)", None),
    413: ("The request body is over STEPSTONE_MAX_BODY_BYTES, however it was sent", None),
    415: ("A POST must be sent as application/json, even with an empty body", None),
    422: ("A field is invalid: every problem, each with its location", None),
    429: ("The server's queue is full (STEPSTONE_MAX_QUEUED_EVALUATIONS); try again later", _RETRY),
    500: ("A video's render failed (nothing was cached); the server's log says why", None),
    501: ("This server cannot render videos (no OpenGL for MuJoCo's renderer); the message says what to install",
          None),
    503: ("The server is busy (streams, simulations or renders at their cap); try again later", _RETRY),
}


def responses(*statuses: int) -> dict[int | str, dict]:
    """OpenAPI `responses=` for these statuses; 400 (a refused Host) and 413 (a body over the cap)
    can answer any request, so every route lists them."""
    out: dict[int | str, dict] = {}
    for status in sorted({400, 413, *statuses}):
        description, headers = _DESCRIPTIONS[status]
        out[status] = {"model": ErrorPublic, "description": description, **({"headers": headers} if headers else {})}
    return out


# an SSE stream's 200
EVENTS = {200: {"description": "a text/event-stream: `state`, `point` and `progress` events (each `id:` an event "
                               "id, `data:` JSON), then one `end` event once every job covered is final",
                "content": {"text/event-stream": {"schema": {"type": "string"}}}}}
