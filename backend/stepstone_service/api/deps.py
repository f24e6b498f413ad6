"""Dependencies shared by the routers."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Path, Query, Request

from stepstone_service.settings import Settings
from stepstone_service.storage import Storage


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_storage(request: Request) -> Storage:
    return request.app.state.storage


def require_token(request: Request, authorization: Annotated[str | None, Header()] = None) -> None:
    """Guards state-changing requests when STEPSTONE_API_TOKEN is set."""
    token = request.app.state.settings.api_token
    if not token:
        return
    expected = f"Bearer {token}"
    if authorization is None or not hmac.compare_digest(authorization.encode(), expected.encode()):
        raise HTTPException(401, "a valid bearer token is required", headers={"WWW-Authenticate": "Bearer"})


SettingsDep = Annotated[Settings, Depends(get_settings)]
StorageDep = Annotated[Storage, Depends(get_storage)]
Guard = Depends(require_token)

MAX_ID = 2**63 - 1
JobId = Annotated[int, Path(ge=1, le=MAX_ID, description="a job's id")]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_ID, description="an experiment's id")]
ExperimentFilter = Annotated[int | None, Query(ge=1, le=MAX_ID)]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]
EventsAfter = Annotated[int, Query(ge=0, le=MAX_ID, description="the last event id seen")]
PointsAfter = Annotated[int, Query(ge=-1, le=MAX_ID, description="the last point seq seen")]
