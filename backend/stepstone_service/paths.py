"""A stored job as a solution path: the JSON download, the controller at any
gamma on it. The document itself is `continuation.path_document`, the one the
CLI writes too, with the model the job recorded. What simulates a job's
controllers again (a controller, a motion, a course, a video) takes its path
from `job_path`, which refuses a job adapted on another model or controller."""

from __future__ import annotations

from stepstone import continuation, tasks
from stepstone.methods import Path
from stepstone_service.records import JobRecord, PointRecord
from stepstone_service.storage import Conflict


def check_model(job: JobRecord) -> None:
    """Before a stored job's controllers are simulated again (a path's or a region's): a 409
    (`Conflict`) when the job recorded another model or controller (`tasks.model_mismatch`)."""
    changed = tasks.model_mismatch(job.model, job.task, job.character)
    if changed is not None:
        raise Conflict(f"job {job.id}: {changed}", ("path", "job_id"))


def job_path(job: JobRecord, points: list[PointRecord]) -> Path:
    """The job's path, to simulate its controllers on this version's model and controller
    (`check_model` first)."""
    check_model(job)
    return _path(job, points)


def _path(job: JobRecord, points: list[PointRecord]) -> Path:
    task = job.spec.task_for()
    return Path(task=job.task, method=job.method, parameter_names=task.parameter_names,
                theta0=tuple(float(v) for v in task.theta0()), points=list(points), events=[],
                evaluations=job.evaluations, simulations=job.simulations, stop_reason=job.stop_reason,
                meta={"seed": job.seed, "budget": job.budget})


def job_path_json(job: JobRecord, points: list[PointRecord]) -> dict:
    """The job's path document, naming the model the job recorded (none, for a job stored before
    jobs recorded it); a job on another model downloads too, and readers refuse to replay it."""
    return continuation.path_document(_path(job, points), job.spec, final=job.final,
                                      model=job.model or {}, job={
                                          "id": job.id, "experiment_id": job.experiment_id, "state": job.state})


def controller_at(job: JobRecord, points: list[PointRecord], gamma: float) -> dict:
    task = job.spec.task_for()
    theta = job_path(job, points).theta_at(gamma)
    return {"job_id": job.id, "task": job.task, "gamma": gamma, "gamma_unit": task.gamma_unit,
            "theta": task.named(theta), "units": {p.name: p.unit for p in task.parameters}}
