"""Plain, immutable records the storage returns; ORM rows never leave storage."""

from __future__ import annotations

import dataclasses
import datetime as dt
from typing import Any

from stepstone.methods.path import PathPoint
from stepstone.region import RegionSpec
from stepstone.runspec import RunSpec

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
    region: dict[str, Any] | None = None  # a region job's RegionSpec fields; None for a 1-D job
    model: dict[str, Any] | None = None  # `tasks.model_stamp` as its first runner had it; None: not recorded

    @property
    def kind(self) -> str:
        """"path" (one continuation path, the paper's job) or "region" (stepstone.region)."""
        return "path" if self.region is None else "region"

    @property
    def region_spec(self) -> RegionSpec:
        """A region job's spec (checked when it was stored)."""
        if self.region is None:
            raise ValueError(f"job {self.id} is not a region job")
        return RegionSpec.model_validate(self.region)

    @property
    def spec(self) -> RunSpec:
        """What the job runs, as a spec (options stored before a newer option existed get its default)."""
        return RunSpec.from_stored(task=self.task, method=self.method, character=self.character,
                                   budget=self.budget, seed=self.seed, options=self.options)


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


@dataclasses.dataclass(frozen=True, kw_only=True)
class PointRecord(PathPoint):
    """A stored path point: the point itself (`PathPoint`'s fields) and where it is stored."""

    job_id: int
    seq: int

    def public(self) -> dict:
        return {"seq": self.seq, **self.to_json()}


@dataclasses.dataclass(frozen=True)
class EventRecord:
    id: int
    job_id: int
    experiment_id: int | None
    type: str  # "state", "point"
    data: dict[str, Any]
    created_at: dt.datetime
