"""Records to response schemas, and validation errors in FastAPI's 422 shape."""

from __future__ import annotations

from fastapi.exceptions import RequestValidationError

from stepstone.runspec import InvalidRun
from stepstone_service import catalogue
from stepstone_service.api.schemas import ExperimentPublic, JobPublic, PointPublic
from stepstone_service.records import ExperimentRecord, JobRecord, PointRecord
from stepstone_service.storage import utcnow


def invalid_run(err: InvalidRun) -> RequestValidationError:
    """A run spec's problems as a 422, each located in the request body."""
    return invalid(*((("body", *loc), msg) for loc, msg in err.problems))


def invalid(*errors: tuple[tuple, str]) -> RequestValidationError:
    """A 422 naming the field and the reason, like pydantic's own."""
    return RequestValidationError([{"type": "value_error", "loc": loc, "msg": msg, "input": None}
                                   for loc, msg in errors])


def job_public(job: JobRecord) -> JobPublic:
    spec = job.spec
    task = catalogue.task_public(job.task, job.character)
    return JobPublic(
        **{k: getattr(job, k) for k in (
            "id", "experiment_id", "task", "method", "character", "budget", "seed", "options", "state",
            "created_at", "started_at", "finished_at", "gamma_reached", "evaluations", "simulations", "best_f",
            "stop_reason", "failure_reason", "wall_s", "points_count", "attempts", "cancel_requested", "final")},
        age_s=(utcnow() - job.created_at).total_seconds(), gamma0=task["gamma0"],
        gamma_target=spec.gamma_target if job.region is None else job.region["gamma_target"],
        gamma_unit=task["gamma_unit"], kind=job.kind, region=job.region, model=job.model)


def experiment_state(jobs: list[JobRecord]) -> str:
    states = {j.state for j in jobs}
    for state in ("running", "queued"):
        if state in states:
            return state
    if "failed" in states:
        return "failed"
    return "cancelled" if states == {"cancelled"} else "finished"


def experiment_public(exp: ExperimentRecord, jobs: list[JobRecord]) -> ExperimentPublic:
    return ExperimentPublic(id=exp.id, task=exp.task, methods=exp.methods, budget=exp.budget, seed=exp.seed,
                            character=exp.character, options=exp.options, compare_gamma=exp.compare_gamma,
                            created_at=exp.created_at, state=experiment_state(jobs),
                            jobs=[job_public(j) for j in jobs])


def point_public(p: PointRecord) -> PointPublic:
    return PointPublic(**p.public())
