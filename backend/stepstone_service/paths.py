"""A stored job as a solution path: the JSON download, the controller at any
gamma on it."""

from __future__ import annotations

from stepstone import continuation
from stepstone.methods import Path, PathPoint
from stepstone.tasks import get_task
from stepstone_service.records import JobRecord, PointRecord


def job_path(job: JobRecord, points: list[PointRecord]) -> Path:
    task = get_task(job.task, job.character)
    names = task.parameter_names
    return Path(task=job.task, method=job.method, parameter_names=names,
                theta0=tuple(float(v) for v in task.theta0()),
                points=[PathPoint(gamma=p.gamma, theta=tuple(p.theta[n] for n in names), f=p.f, terms=p.terms,
                                  evaluations=p.evaluations, simulations=p.simulations, wall_s=p.wall_s,
                                  kind=p.kind) for p in points],
                events=[], evaluations=job.evaluations, simulations=job.simulations, stop_reason=job.stop_reason,
                meta={"seed": job.seed, "budget": job.budget})


def job_path_json(job: JobRecord, points: list[PointRecord]) -> dict:
    task = get_task(job.task, job.character)
    path = job_path(job, points)
    path.meta.update({
        "parameters": [p.public() for p in task.parameters], "character": job.character,
        "gamma_unit": task.gamma_unit, "gamma0": task.gamma0,
        "delta_gamma": job.options.get("delta_gamma") or task.delta_gamma,
        "gamma_target": job.options.get("gamma_target") or task.gamma_target,
        "options": job.options, "job": {"id": job.id, "experiment_id": job.experiment_id, "state": job.state},
        "final": job.final, "versions": continuation.versions(),
    })
    return path.to_json()


def controller_at(job: JobRecord, points: list[PointRecord], gamma: float) -> dict:
    task = get_task(job.task, job.character)
    path = job_path(job, points)
    theta = path.theta_at(gamma)
    return {"job_id": job.id, "task": job.task, "gamma": gamma, "gamma_unit": task.gamma_unit,
            "theta": task.named(theta), "units": {p.name: p.unit for p in task.parameters}}
