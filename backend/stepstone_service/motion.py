"""Motion at a gamma of a job's path: the interpolated controller, simulated and
recorded for replay. Results are cached per (job, path length, gamma)."""

from __future__ import annotations

import functools

from stepstone import replay
from stepstone_service import paths
from stepstone_service.records import JobRecord, PointRecord


@functools.lru_cache(maxsize=64)
def _motion(task: str, character: str, gamma: float, theta: tuple[float, ...]) -> dict:
    return replay.record_motion(task, gamma, theta, character=character)


def motion_at(job: JobRecord, points: list[PointRecord], gamma: float) -> dict:
    theta = paths.job_path(job, points).theta_at(gamma)
    out = dict(_motion(job.task, job.character, float(gamma), tuple(float(t) for t in theta)))
    out["job_id"] = job.id
    return out
