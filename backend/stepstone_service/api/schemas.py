"""Request and response schemas (the JobCreate / JobPublic / JobsPublic ladder)."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

_STRICT = ConfigDict(extra="forbid")
MAX_SEED = 2**31 - 1


class JobOptions(BaseModel):
    """Options shared by the jobs of a run; unset ones keep the task's defaults."""

    model_config = _STRICT
    delta_gamma: float | None = Field(None, allow_inf_nan=False, description="continuation step (signed)")
    gamma_target: float | None = Field(None, allow_inf_nan=False, description="where to stop")
    c0: float | None = Field(None, ge=0, le=1e6, allow_inf_nan=False, description="STOC's base reward per unit gamma")
    window_scale: float = Field(1.0, gt=0, le=10, allow_inf_nan=False,
                                description="multiplies every parameter's window delta-theta")
    batch_size: int = Field(16, ge=1, le=256, description="STOC draws evaluated per batch")
    robustness_runs: int = Field(16, ge=0, le=64, description="perturbed runs scoring the final controller")
    compare_gamma: float | None = Field(None, allow_inf_nan=False,
                                        description="gamma where final quality is compared (default: the task's)")


class _RunRequest(BaseModel):
    model_config = _STRICT
    task: str = Field(..., min_length=1, max_length=32, examples=["STEPUP"])
    budget: int = Field(1000, ge=1, le=1_000_000, description="evaluations")
    seed: int = Field(0, ge=0, le=MAX_SEED)
    character: str = Field("planar", min_length=1, max_length=32)
    options: JobOptions = Field(default_factory=JobOptions)


class JobCreate(_RunRequest):
    method: str = Field(..., min_length=1, max_length=16, examples=["HYBRID"])


class ExperimentCreate(_RunRequest):
    methods: list[str] = Field(..., min_length=1, max_length=6, examples=[["GRAD", "HYBRID", "STOC2"]])

    @field_validator("methods")
    @classmethod
    def _distinct(cls, v: list[str]) -> list[str]:
        if len({m.upper() for m in v}) != len(v):
            raise ValueError("methods must be distinct")
        return v


class ResumeRequest(BaseModel):
    model_config = _STRICT
    budget: int | None = Field(None, ge=1, le=1_000_000, description="a new, larger budget")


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


class PointPublic(BaseModel):
    seq: int
    gamma: float
    theta: dict[str, float]
    f: float
    terms: dict[str, float]
    evaluations: int
    simulations: int
    wall_s: float
    kind: str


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
