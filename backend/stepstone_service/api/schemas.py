"""Request and response schemas (the JobCreate / JobPublic / JobsPublic ladder); requests are run specs."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, create_model

from stepstone.methods.path import point_fields
from stepstone.runspec import ExperimentSpec, RunOptions, RunSpec

_STRICT = ConfigDict(extra="forbid")

# A request body is the run spec itself: the API, the CLI and the runner build and check runs
# through stepstone.runspec (RunSpec.check is the one validation, with the server's budget cap).
JobOptions = RunOptions
JobCreate = RunSpec
ExperimentCreate = ExperimentSpec


class ResumeRequest(BaseModel):
    model_config = _STRICT
    budget: int | None = Field(None, ge=1, description="a new, larger budget (capped as a new job's)")


class JobPublic(BaseModel):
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
    age_s: float
    gamma0: float
    gamma_target: float
    gamma_unit: str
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
    final: dict[str, Any] | None


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int
    limit: int
    offset: int


class ExperimentPublic(BaseModel):
    id: int
    task: str
    methods: list[str]
    budget: int
    seed: int
    character: str
    options: dict[str, Any]
    compare_gamma: float | None
    created_at: dt.datetime
    state: str
    jobs: list[JobPublic]


class ExperimentsPublic(BaseModel):
    data: list[ExperimentPublic]
    count: int
    limit: int
    offset: int


# A point as the API shows it: its seq and PathPoint's fields (stepstone.methods.path), whatever they are.
PointPublic = create_model("PointPublic", seq=(int, ...), **{name: (tp, ...) for name, tp in point_fields().items()})


class PointsPublic(BaseModel):
    job_id: int
    data: list[PointPublic]
    count: int
    last_seq: int


class ControllerPublic(BaseModel):
    job_id: int
    task: str
    gamma: float
    gamma_unit: str
    theta: dict[str, float]
    units: dict[str, str]
