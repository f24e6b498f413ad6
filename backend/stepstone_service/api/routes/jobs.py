from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from stepstone.runspec import InvalidRun
from stepstone_service import motion, paths
from stepstone_service.api.convert import invalid, invalid_run, job_public, point_public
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


def checked(spec, settings):
    """The spec checked (names canonical, the comparison gamma resolved), or a 422 naming every
    field and reason."""
    try:
        return spec.check(max_budget=settings.max_budget)
    except InvalidRun as err:
        raise invalid_run(err) from None


@router.post("", status_code=201, dependencies=[Guard])
def create_job(body: JobCreate, storage: StorageDep, settings: SettingsDep) -> JobPublic:
    """Queue one continuation run."""
    return job_public(storage.create_job(checked(body, settings)))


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
def resume_job(job_id: JobId, storage: StorageDep, settings: SettingsDep,
               body: ResumeRequest | None = None) -> JobPublic:
    """Queue a cancelled or failed job again (or a finished one with a larger budget);
    it carries on from its last checkpoint."""
    budget = body.budget if body else None
    if budget is not None:  # capped as a new job's budget is
        checked(storage.get_job(job_id).spec.replace(budget=budget), settings)
    return job_public(storage.resume_job(job_id, budget=budget))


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
