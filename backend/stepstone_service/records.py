"""Plain, immutable records the storage returns; ORM rows never leave storage."""

from __future__ import annotations

import dataclasses
import datetime as dt
from typing import Any

JOB_STATES = ("queued", "running", "finished", "failed", "cancelled")
ACTIVE_STATES = ("queued", "running")


@dataclasses.dataclass(frozen=True)
class JobRecord:
    id: int
    experiment_id: int | None
    task: str
    method: str
    character: str
    budget: int
    seed: int
    options: dict[str, Any]
    state: str
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    gamma_reached: float | None
    evaluations: int
    simulations: int
    best_f: float | None
    stop_reason: str | None
    failure_reason: str | None
    wall_s: float
    points_count: int
    attempts: int
    cancel_requested: bool
    lease_owner: str | None
    lease_expires_at: dt.datetime | None
    final: dict[str, Any] | None


@dataclasses.dataclass(frozen=True)
class ExperimentRecord:
    id: int
    task: str
    methods: list[str]
    budget: int
    seed: int
    character: str
    options: dict[str, Any]
    compare_gamma: float | None
    created_at: dt.datetime
    job_ids: list[int]


@dataclasses.dataclass(frozen=True)
class PointRecord:
    job_id: int
    seq: int
    gamma: float
    theta: dict[str, float]
    f: float
    terms: dict[str, float]
    evaluations: int
    simulations: int
    wall_s: float
    kind: str


@dataclasses.dataclass(frozen=True)
class EventRecord:
    id: int
    job_id: int
    experiment_id: int | None
    type: str  # "state", "point"
    data: dict[str, Any]
    created_at: dt.datetime
