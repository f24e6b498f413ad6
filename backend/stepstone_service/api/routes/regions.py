"""Region jobs: POST /api/regions queues a 2-D continuation (stepstone.region); the job is an ordinary
job (listed, followed, cancelled like any: /api/jobs/{id}, /events, /cancel, /resume) whose solution
is read here: the live map, the region document, the controller, its motion and its video at
(gamma, value)."""

import json
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, Response

from stepstone.errors import InvalidInput
from stepstone.runspec import InvalidRun
from stepstone_service import motion, regions, videos
from stepstone_service.api.convert import invalid, invalid_run, job_public
from stepstone_service.api.deps import Guard, JobId, SettingsDep, StorageDep
from stepstone_service.api.errors import ApiError, responses
from stepstone_service.api.routes.jobs import QUEUED, VIDEO, Camera, queue_room, serve_video, slots_busy
from stepstone_service.api.schemas import JobPublic, RegionControllerPublic, RegionCreate, RegionPublic

router = APIRouter(tags=["regions"])
Gamma = Annotated[float, Query(allow_inf_nan=False, description="gamma, the region's first axis")]
Value = Annotated[float, Query(allow_inf_nan=False, description="the value on the region's further axis")]
FOUND = responses(404, 409, 422)


def _checked(body: RegionCreate, settings):
    """The spec checked (every field and reason in one 422), each sub-run's budget within the
    server's per-job cap."""
    try:
        return body.check(max_budget=settings.max_budget)
    except InvalidRun as err:
        raise invalid_run(err) from None


@router.post("/api/regions", status_code=201, dependencies=[Guard], responses=QUEUED)
def create_region(body: RegionCreate, storage: StorageDep, settings: SettingsDep) -> JobPublic:
    """Queue a region: the box [gamma0, gamma_target] x axis_range of a task covered by one method's
    1-D paths (ribs from a spine, or separate lines). Its budget is the most its family may spend;
    it counts against the server's queue like a job's."""
    spec = _checked(body, settings)
    budget = regions.budget_of(spec)
    with queue_room(storage, settings, budget):
        return job_public(storage.create_region_job(spec, budget=budget))


def _job(storage, job_id):
    job = storage.get_job(job_id)
    if job.region is None:
        raise ApiError(409, "conflict", f"job {job_id} runs one path, not a region: see /api/jobs/{job_id}/path",
                       ("path", "job_id"))
    return job, storage.get_checkpoint(job_id)


@router.get("/api/jobs/{job_id}/region", tags=["jobs"], responses=FOUND)
def region_map(job_id: JobId, storage: StorageDep) -> RegionPublic:
    """A region job's map so far: the box, every controller (gamma, value, f) of its spine, ribs or
    lines, each sub-run's progress and, once finished, the dense check at the cell centres. Live
    updates come as `region` events on /api/jobs/{id}/events."""
    return RegionPublic(**regions.region_map(*_job(storage, job_id)))


@router.get("/api/jobs/{job_id}/region/document", tags=["jobs"], responses=FOUND)
def region_document(job_id: JobId, storage: StorageDep) -> Response:
    """The region as a versioned document (schema stepstone.region/1, what `stepstone region` writes),
    as an attachment."""
    job, checkpoint = _job(storage, job_id)
    doc = regions.region_document(job, checkpoint)
    name = f"stepstone-region{job_id}-{job.task.lower()}-{job.method.lower()}.json"
    return Response(json.dumps(doc, ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode(),
                    media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})


def _outside(err: InvalidInput):
    return invalid((("query", "gamma"), str(err)), (("query", "value"), str(err)))


@router.get("/api/jobs/{job_id}/region/controller", tags=["jobs"], responses=FOUND)
def region_controller(job_id: JobId, gamma: Gamma, value: Value, storage: StorageDep) -> RegionControllerPublic:
    """theta(gamma, value): linear between the two lines around the point, each line's path
    interpolated along it (on a line, its stored controller). A 422 where the family does not reach."""
    job, checkpoint = _job(storage, job_id)
    try:
        return RegionControllerPublic(**regions.controller_at(job, checkpoint, gamma, value))
    except InvalidInput as err:
        raise _outside(err) from None


@router.get("/api/jobs/{job_id}/region/motion", tags=["jobs"], dependencies=[Guard],
            responses=responses(401, 404, 409, 422, 503))
async def region_motion(job_id: JobId, gamma: Gamma, value: Value, request: Request, storage: StorageDep,
                        settings: SettingsDep) -> dict:
    """A recorded simulation of theta(gamma, value) in the scene at that point, for replay, as
    /api/jobs/{id}/motion (cached; STEPSTONE_MOTION_WORKERS at once, a 503 past that)."""
    job, checkpoint = await run_in_threadpool(_job, storage, job_id)
    try:
        return await run_in_threadpool(regions.motion_at, job, checkpoint, gamma, value,
                                       slots=request.app.state.motion_slots)
    except InvalidInput as err:
        raise _outside(err) from None
    except motion.Busy:
        raise slots_busy(settings) from None


@router.get("/api/jobs/{job_id}/region/video", tags=["jobs"], dependencies=[Guard], response_class=FileResponse,
            responses={**VIDEO, **responses(401, 404, 409, 422, 500, 501, 503)})
async def region_video(job_id: JobId, gamma: Gamma, value: Value, request: Request, storage: StorageDep,
                       settings: SettingsDep, camera: Camera = "side",
                       download: Annotated[bool, Query(description="as an attachment, with a file name")] = False
                       ) -> Response:
    """A video of theta(gamma, value) in the scene at that point of the box, as /api/jobs/{id}/video
    (rendered by MuJoCo in a worker process, cached, the same slots, 503 / 501 / 500 alike)."""
    store: videos.VideoStore = request.app.state.videos

    def look_up():
        job, checkpoint = _job(storage, job_id)
        try:
            req = videos.request_for_region(job, checkpoint, gamma, value, camera, store.size)
        except InvalidInput as err:
            raise _outside(err) from None
        return req, store.cached(req)

    req, video = await run_in_threadpool(look_up)
    return await serve_video(request, settings, req, video, download=download)
