from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from stepstone_service import catalogue, motion, paths
from stepstone_service.api.convert import invalid, job_public, point_public
from stepstone_service.api.deps import (
    EventsAfter,
    ExperimentFilter,
    Guard,
    JobId,
    Offset,
    PointsAfter,
    SettingsDep,
    StorageDep,
)
from stepstone_service.api.events import stream
from stepstone_service.api.schemas import (
    ControllerPublic,
    JobCreate,
    JobPublic,
    JobsPublic,
    PointsPublic,
    ResumeRequest,
)

router = APIRouter(prefix="/api/jobs", tags=["jobs"])
Gamma = Annotated[float, Query(allow_inf_nan=False, description="a gamma on the job's path")]


def checked_run(body, settings, methods: list[str]) -> tuple[str, list[str], str, dict]:
    """Names normalised and options checked against the task, or a 422 naming the field."""
    errors = []
    try:
        task = catalogue.task_name(body.task)
    except ValueError as err:
        raise invalid((("body", "task"), str(err))) from None
    names = []
    field = "method" if isinstance(body, JobCreate) else "methods"
    for i, m in enumerate(methods):
        try:
            names.append(catalogue.method_name(m))
        except ValueError as err:
            errors.append((("body", field) if field == "method" else ("body", field, i), str(err)))
    try:
        character = catalogue.check_character(body.character)
    except ValueError as err:
        errors.append((("body", "character"), str(err)))
        character = None
    if body.budget > settings.max_budget:
        errors.append((("body", "budget"), f"must be at most {settings.max_budget} evaluations"))
    options = body.options.model_dump()
    if character is not None:
        errors += [(("body", "options", f), msg)
                   for f, msg in catalogue.check_options(task, options, character)]
        if options["compare_gamma"] is None:  # stored, so every job of an experiment compares at one gamma
            options["compare_gamma"] = catalogue.task_public(task, character)["compare_gamma"]
    if errors:
        raise invalid(*errors)
    return task, names, character, options


@router.post("", status_code=201, dependencies=[Guard])
def create_job(body: JobCreate, storage: StorageDep, settings: SettingsDep) -> JobPublic:
    """Queue one continuation run."""
    task, (method,), character, options = checked_run(body, settings, [body.method])
    job = storage.create_job(task=task, method=method, budget=body.budget, seed=body.seed, character=character,
                             options=options)
    return job_public(job)


@router.get("")
def list_jobs(storage: StorageDep, settings: SettingsDep, state: str | None = None, task: str | None = None,
              method: str | None = None, experiment_id: ExperimentFilter = None,
              limit: Annotated[int, Query(ge=1, le=200)] = 50, offset: Offset = 0) -> JobsPublic:
    """Newest first; filter by state, task, method or experiment."""
    jobs, total = storage.list_jobs(state=state, task=task.upper() if task else None,
                                    method=method.upper() if method else None, experiment_id=experiment_id,
                                    limit=min(limit, settings.max_page), offset=offset)
    return JobsPublic(data=[job_public(j) for j in jobs], count=total, limit=limit, offset=offset)


@router.get("/{job_id}")
def get_job(job_id: JobId, storage: StorageDep) -> JobPublic:
    return job_public(storage.get_job(job_id))


@router.post("/{job_id}/cancel", dependencies=[Guard])
def cancel_job(job_id: JobId, storage: StorageDep) -> JobPublic:
    """A queued job is cancelled at once; a running one at its next continuation step."""
    return job_public(storage.request_cancel(job_id))


@router.post("/{job_id}/resume", dependencies=[Guard])
def resume_job(job_id: JobId, storage: StorageDep, body: ResumeRequest | None = None) -> JobPublic:
    """Queue a cancelled or failed job again (or a finished one with a larger budget);
    it carries on from its last checkpoint."""
    return job_public(storage.resume_job(job_id, budget=body.budget if body else None))


@router.get("/{job_id}/points")
def job_points(job_id: JobId, storage: StorageDep, after: PointsAfter = -1,
               limit: Annotated[int, Query(ge=1, le=10_000)] = 10_000) -> PointsPublic:
    """Path points with seq > after, for incremental reads."""
    pts = storage.points(job_id, after=after, limit=limit)
    return PointsPublic(job_id=job_id, data=[point_public(p) for p in pts], count=len(pts),
                        last_seq=pts[-1].seq if pts else after)


@router.get("/{job_id}/path")
def job_path(job_id: JobId, storage: StorageDep):
    """The solution path as a versioned JSON document (schema stepstone.path/2)."""
    job = storage.get_job(job_id)
    doc = paths.job_path_json(job, storage.points(job_id))
    name = f"stepstone-job{job_id}-{job.task.lower()}-{job.method.lower()}.json"
    return JSONResponse(doc, headers={"Content-Disposition": f'attachment; filename="{name}"'})


def _path_points(storage, job_id):
    job = storage.get_job(job_id)
    pts = storage.points(job_id)
    if not pts:
        raise invalid((("path", "job_id"), f"job {job_id} has no path points yet"))
    return job, pts


@router.get("/{job_id}/controller")
def job_controller(job_id: JobId, gamma: Gamma, storage: StorageDep) -> ControllerPublic:
    """The controller at gamma, linearly interpolated between the neighbouring path points."""
    job, pts = _path_points(storage, job_id)
    try:
        return ControllerPublic(**paths.controller_at(job, pts, gamma))
    except ValueError as err:
        raise invalid((("query", "gamma"), str(err))) from None


@router.get("/{job_id}/motion")
async def job_motion(job_id: JobId, gamma: Gamma, storage: StorageDep) -> dict:
    """A recorded simulation of the controller at gamma, for replay (30 fps)."""
    job, pts = _path_points(storage, job_id)
    try:
        return await run_in_threadpool(motion.motion_at, job, pts, gamma)
    except ValueError as err:
        raise invalid((("query", "gamma"), str(err))) from None


@router.get("/{job_id}/events")
async def job_events(job_id: JobId, request: Request, storage: StorageDep, settings: SettingsDep,
                     after: EventsAfter = 0):
    """Server-sent events (state, point, progress), resumable with Last-Event-ID."""
    storage.get_job(job_id)
    return stream(request, storage, settings, job_id=job_id, after=after)
