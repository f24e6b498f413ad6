"""Dependencies shared by the routers."""

from __future__ import annotations

import dataclasses
import hmac
from collections.abc import Sequence
from typing import Annotated, Any

from fastapi import Depends, Path, Query, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from stepstone_service import catalogue
from stepstone_service.api.convert import invalid
from stepstone_service.api.errors import ApiError
from stepstone_service.records import JOB_STATES
from stepstone_service.settings import Settings
from stepstone_service.storage import SORTS, Storage


# The dependencies do no I/O, so they are async: FastAPI runs a plain `def` dependency in a worker
# thread, a hop per request that showed in the API benchmark.
async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_storage(request: Request) -> Storage:
    return request.app.state.storage


# The OpenAPI bearer scheme; auto_error=False so that with no token set nothing is asked for.
bearer = HTTPBearer(auto_error=False, description="STEPSTONE_API_TOKEN, when the server sets one")


async def require_token(request: Request,
                  credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)] = None) -> None:
    """Guards every write, and the motion simulations, when STEPSTONE_API_TOKEN is set."""
    token = request.app.state.settings.api_token
    if not token:
        return
    given = credentials.credentials if credentials is not None else ""
    if not hmac.compare_digest(given.encode(), token.encode()):
        raise ApiError(401, "unauthorized", "a valid bearer token is required (Authorization: Bearer <token>)",
                       ("header", "authorization"), headers={"WWW-Authenticate": "Bearer"})


SettingsDep = Annotated[Settings, Depends(get_settings)]
StorageDep = Annotated[Storage, Depends(get_storage)]
Guard = Depends(require_token)

MAX_ID = 2**63 - 1
JobId = Annotated[int, Path(ge=1, le=MAX_ID, description="a job's id")]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_ID, description="an experiment's id")]
ExperimentFilter = Annotated[int | None, Query(ge=1, le=MAX_ID)]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]
EventsAfter = Annotated[int, Query(ge=0, le=MAX_ID, description="the last event id seen")]
MAX_SEQ = 2**31 - 1  # points.seq is a 32-bit INTEGER (a job has at most max_budget points)
PointsAfter = Annotated[int, Query(ge=-1, le=MAX_SEQ, description="the last point seq seen")]


# --- the job and experiment lists: filters by name (any case; an unknown one is a 422 naming the
# query parameter and the values it takes), a sort and a page


def one_of(param: str, value: str | None, known: Sequence[str]) -> str | None:
    """`value` matched case-insensitively to one of `known` (returned as written there); None when
    absent or empty (no filter); otherwise a 422 located at the query parameter. A NUL, which
    PostgreSQL cannot hold in text, is just another unknown value and never reaches the database."""
    if not value:
        return None
    match = {k.casefold(): k for k in known}.get(value.casefold())
    if match is None:
        shown = repr(value) if len(value) <= 40 else repr(value[:40]) + "…"
        raise invalid((("query", param), f"unknown {param} {shown}; known: {', '.join(known)}"))
    return match


@dataclasses.dataclass(frozen=True)
class Listing:
    state: str | None
    task: str | None
    method: str | None
    character: str | None
    sort: str
    limit: int
    offset: int


def _filter(what: str) -> Any:
    return Query(description=f"only {what} (any case; empty for all)")


StateFilter = Annotated[str | None, _filter(f"this state: {', '.join(JOB_STATES)}")]
TaskFilter = Annotated[str | None, _filter("this task (GET /api/tasks)")]
MethodFilter = Annotated[str | None, _filter("this method (GET /api/methods)")]
CharacterFilter = Annotated[str | None, _filter("this character (GET /api/characters)")]
Sort = Annotated[str, Query(description=f"one of {', '.join(SORTS)}; '-' is newest or largest first, ties by id")]
Limit = Annotated[int, Query(ge=1, le=200, description="a page's size (at most the server's STEPSTONE_MAX_PAGE)")]


async def listing(settings: SettingsDep, state: StateFilter = None, task: TaskFilter = None,
                  method: MethodFilter = None, character: CharacterFilter = None, sort: Sort = SORTS[0],
                  limit: Limit = 50, offset: Offset = 0) -> Listing:
    """The list filters, checked and canonical, the sort and the page (capped at STEPSTONE_MAX_PAGE)."""
    names = catalogue.names()
    return Listing(state=one_of("state", state, JOB_STATES), task=one_of("task", task, names["task"]),
                   method=one_of("method", method, names["method"]),
                   character=one_of("character", character, names["character"]),
                   sort=one_of("sort", sort, SORTS) or SORTS[0], limit=min(limit, settings.max_page), offset=offset)


ListingDep = Annotated[Listing, Depends(listing)]
