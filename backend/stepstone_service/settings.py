"""Settings from environment variables (prefix STEPSTONE_, plus DATABASE_URL and RAY_ADDRESS)."""

from __future__ import annotations

from pydantic import AliasChoices, Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="STEPSTONE_", extra="ignore")

    database_url: str = Field(default="sqlite:///stepstone.db",
                              validation_alias=AliasChoices("DATABASE_URL", "STEPSTONE_DATABASE_URL"))
    ray_address: str | None = Field(default=None,
                                    validation_alias=AliasChoices("RAY_ADDRESS", "STEPSTONE_RAY_ADDRESS"))
    evaluator: str = "ray"  # "ray" (local Ray unless RAY_ADDRESS) or "local" (in-process batches)
    ray_workers: int | None = None  # actors to start; default: the CPUs Ray reports
    api_token: str | None = None  # when set, every state-changing request needs "Bearer <token>"
    host: str = "127.0.0.1"
    port: int = 8000
    embedded_runner: bool = True  # `stepstone serve` runs a runner in the API process
    runner_jobs: int = 2  # jobs one runner runs at once
    lease_s: float = 30.0  # a running job's lease; renewed by heartbeats every lease_s / 3
    poll_s: float = 0.5  # how often the runner looks for work and SSE streams look for events
    max_budget: int = 100_000  # evaluations one job may ask for
    max_body_bytes: int = 65_536
    max_page: int = 200
    examples: bool = True  # load the reproduction's paths into an empty database as example experiments
