"""Settings from environment variables (prefix STEPSTONE_, plus DATABASE_URL and RAY_ADDRESS)."""

from __future__ import annotations

from typing import Annotated

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="STEPSTONE_", extra="ignore")

    database_url: str = Field(default="sqlite:///stepstone.db",
                              validation_alias=AliasChoices("DATABASE_URL", "STEPSTONE_DATABASE_URL"))
    ray_address: str | None = Field(default=None,
                                    validation_alias=AliasChoices("RAY_ADDRESS", "STEPSTONE_RAY_ADDRESS"))
    evaluator: str = "ray"  # "ray" (local Ray unless RAY_ADDRESS) or "local" (in-process batches)
    ray_workers: int | None = None  # actors to start; default: the CPUs Ray reports
    # unset ray_workers: the actor pool follows the cluster (a worker per free CPU as nodes join, none
    # for a node that left), at most ray_max_workers (give each runner its share of a shared cluster)
    ray_max_workers: int | None = None
    ray_no_workers_timeout_s: float = 600.0  # a call waiting this long on a pool with no worker fails its job
    api_token: str | None = None  # when set, every state-changing request needs "Bearer <token>"
    host: str = "127.0.0.1"
    port: int = 8000
    embedded_runner: bool = True  # `stepstone serve` runs a runner in the API process
    runner_jobs: int = 2  # jobs one runner runs at once
    lease_s: float = 30.0  # a running job's lease; renewed by heartbeats every lease_s / 3
    poll_s: float = 0.5  # how often the runner looks for work and SSE streams look for events
    max_budget: int = 100_000  # evaluations one job may ask for
    max_body_bytes: int = 65_536  # a request body past this is a 413, however it is sent (chunked too)
    max_page: int = 200
    examples: bool = True  # load the reproduction's paths into an empty database as example experiments
    # --- the API's limits and its guard against other sites (docs/api.md lists them all)
    # Host headers the API answers (against DNS rebinding); "*" for any. From the environment a
    # comma-separated list: STEPSTONE_ALLOWED_HOSTS=localhost,stepstone.example.org
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: ["localhost", "127.0.0.1", "::1", "testserver"])
    max_queued_evaluations: int = 1_000_000  # evaluations queued and running jobs may still spend, server-wide;
    #                                         a job, experiment or resume past it is a 429 (a 422 if it alone is)
    max_streams: int = 200  # SSE streams open at once; the next is a 503 with Retry-After
    motion_workers: int = 1  # /motion simulations and /video renders at once (both cached); past it a 503
    # --- /video: renders in worker processes (videos.py), cached on disk
    video_dir: str | None = None  # the cache's folder; unset: beside a SQLite file, else a temporary one
    video_cache_mb: float = 500.0  # the cache's size; past it the least recently used videos go
    # a video's width and height in pixels; from the environment "WxH": STEPSTONE_VIDEO_SIZE=1280x720
    video_size: Annotated[tuple[int, int], NoDecode] = (640, 360)
    response_cache_s: float = 5.0  # list, job and path bodies reused while nothing changed, this long at most; 0: off
    retry_after_s: int = 5  # the Retry-After of a 429 or 503

    @field_validator("video_size", mode="before")
    @classmethod
    def _size(cls, value):
        if isinstance(value, str):
            width, sep, height = value.lower().partition("x")
            if not sep or not width.strip().isdigit() or not height.strip().isdigit():
                raise ValueError(f"{value!r} is not a size like 640x360")
            value = (int(width), int(height))
        return value

    @field_validator("video_size")
    @classmethod
    def _size_bounds(cls, value):
        width, height = value
        if not (64 <= width <= 1920 and 64 <= height <= 1080):  # stepstone.render's bounds
            raise ValueError(f"{width}x{height} is outside 64x64 to 1920x1080")
        return value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _hosts(cls, value):
        if isinstance(value, str):
            return [h.strip() for h in value.split(",") if h.strip()]
        return value
