"""A stored job as a solution path: the JSON download, the controller at any
gamma on it. The document itself is `continuation.path_document`, the one the
CLI writes too."""

from __future__ import annotations

from stepstone import continuation
from stepstone.methods import Path
from stepstone_service.records import JobRecord, PointRecord


def job_path(job: JobRecord, points: list[PointRecord]) -> Path:
    task = job.spec.task_for()
    return Path(task=job.task, method=job.method, parameter_names=task.parameter_names,
                theta0=tuple(float(v) for v in task.theta0()), points=list(points), events=[],
                evaluations=job.evaluations, simulations=job.simulations, stop_reason=job.stop_reason,
                meta={"seed": job.seed, "budget": job.budget})


def job_path_json(job: JobRecord, points: list[PointRecord]) -> dict:
    return continuation.path_document(job_path(job, points), job.spec, final=job.final, job={
        "id": job.id, "experiment_id": job.experiment_id, "state": job.state})


def controller_at(job: JobRecord, points: list[PointRecord], gamma: float) -> dict:
    task = job.spec.task_for()
    theta = job_path(job, points).theta_at(gamma)
    return {"job_id": job.id, "task": job.task, "gamma": gamma, "gamma_unit": task.gamma_unit,
            "theta": task.named(theta), "units": {p.name: p.unit for p in task.parameters}}
