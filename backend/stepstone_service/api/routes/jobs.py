import contextlib
import json
import threading
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, Response
from pydantic_core import to_json
from sse_starlette.sse import EventSourceResponse

from stepstone.runspec import InvalidRun
from stepstone_service import courses, motion, paths, videos
from stepstone_service.api.cache import cached
from stepstone_service.api.convert import invalid, invalid_run, job_public, point_public
from stepstone_service.api.deps import (
    EventsAfter,
    ExperimentFilter,
    Guard,
    JobId,
    ListingDep,
    PointsAfter,
    SettingsDep,
    StorageDep,
)
from stepstone_service.api.errors import EVENTS, ApiError, busy, responses
from stepstone_service.api.events import stream
from stepstone_service.api.schemas import (
    ControllerPublic,
    CourseRequest,
    CourseWalkPublic,
    JobCreate,
    JobPublic,
    JobsPublic,
    PathDocument,
    PointsPublic,
    ResumeRequest,
)
from stepstone_service.storage import resume_refusal

router = APIRouter(prefix="/api/jobs", tags=["jobs"])
Gamma = Annotated[float, Query(allow_inf_nan=False, description="a gamma on the job's path")]


def checked(spec, settings):
    """The spec checked (names canonical, the comparison gamma resolved), or a 422 naming every
    field and reason."""
    try:
        return spec.check(max_budget=settings.max_budget)
    except InvalidRun as err:
        raise invalid_run(err) from None


_queue_lock = threading.Lock()  # a room check and the write it admits, one at a time in this process


@contextlib.contextmanager
def queue_room(storage, settings, evaluations: int):
    """Hold the queue while a write adds `evaluations` to it: a 422 if they alone are over
    STEPSTONE_MAX_QUEUED_EVALUATIONS, a 429 with Retry-After if the queued and running jobs'
    remaining evaluations leave no room for them now."""
    cap = settings.max_queued_evaluations
    if evaluations > cap:
        raise ApiError(422, "value_error", f"{evaluations} evaluations are more than the server queues at once "
                       f"({cap})", ("body", "budget"))
    with _queue_lock:
        queued = storage.queued_evaluations()
        if queued + evaluations > cap:
            raise ApiError(429, "queue_full", f"the queue holds {queued} evaluations; {evaluations} more would "
                           f"pass the server's cap of {cap}; try again in {settings.retry_after_s} s",
                           ("body", "budget"), headers={"Retry-After": str(settings.retry_after_s)})
        yield


QUEUED = responses(401, 415, 422, 429)


@router.post("", status_code=201, dependencies=[Guard], responses=QUEUED)
def create_job(body: JobCreate, storage: StorageDep, settings: SettingsDep) -> JobPublic:
    """Queue one continuation run."""
    spec = checked(body, settings)
    with queue_room(storage, settings, spec.budget):
        return job_public(storage.create_job(spec))


@router.get("", responses=responses(422), response_model=JobsPublic)
async def list_jobs(request: Request, storage: StorageDep, page: ListingDep,
                    experiment_id: ExperimentFilter = None) -> Response:
    """A page of jobs (newest first unless `sort` says otherwise) and how many match (`count`); filter by
    state, task, method, character (names in any case; an unknown one is a 422 naming the parameter and
    the values it takes) or experiment."""
    def build() -> bytes:
        jobs, total = storage.list_jobs(state=page.state, task=page.task, method=page.method,
                                        character=page.character, experiment_id=experiment_id, sort=page.sort,
                                        limit=page.limit, offset=page.offset)
        return JobsPublic(data=[job_public(j) for j in jobs], count=total, limit=page.limit,
                          offset=page.offset).model_dump_json().encode()

    return await cached(request, ("jobs", page, experiment_id), build)


FOUND = responses(404, 422)


@router.get("/{job_id}", responses=FOUND, response_model=JobPublic)
async def get_job(job_id: JobId, request: Request, storage: StorageDep) -> Response:
    return await cached(request, ("job", job_id),
                        lambda: job_public(storage.get_job(job_id)).model_dump_json().encode())


# A POST without a body still says Content-Type: application/json (limits.JsonOnly); its body,
# if any, is ignored.
NO_BODY = {"requestBody": {"required": False, "description": "none, or an empty object; sent as application/json",
                           "content": {"application/json": {"schema": {"type": "object", "maxProperties": 0}}}}}


@router.post("/{job_id}/cancel", dependencies=[Guard], responses=responses(401, 404, 409, 415, 422),
             openapi_extra=NO_BODY)
def cancel_job(job_id: JobId, storage: StorageDep) -> JobPublic:
    """A queued job is cancelled at once; a running one at its next continuation step."""
    return job_public(storage.request_cancel(job_id))


@router.post("/{job_id}/resume", dependencies=[Guard], responses=responses(401, 404, 409, 415, 422, 429))
def resume_job(job_id: JobId, storage: StorageDep, settings: SettingsDep,
               body: ResumeRequest | None = None) -> JobPublic:
    """Queue a cancelled or failed job again (or a finished one that spent its budget, with a larger
    one); it carries on from its last checkpoint. A new budget is capped as a new job's is (422) and
    must be larger than the evaluations spent; a resume that could change nothing is a 409; the
    evaluations it adds count against the server's queue (429)."""
    budget = body.budget if body else None
    job = storage.get_job(job_id)
    if budget is not None:  # capped as a new job's budget is
        checked(job.spec.model_copy(update={"budget": budget}), settings)
    refusal = resume_refusal(job, budget)  # storage checks again, under its lock
    if refusal is not None:
        raise refusal
    with queue_room(storage, settings, max((budget or job.budget) - job.evaluations, 0)):
        return job_public(storage.resume_job(job_id, budget=budget))


@router.get("/{job_id}/points", responses=FOUND)
def job_points(job_id: JobId, storage: StorageDep, after: PointsAfter = -1,
               limit: Annotated[int, Query(ge=1, le=10_000)] = 10_000) -> PointsPublic:
    """Path points with seq > after, for incremental reads."""
    pts = storage.points(job_id, after=after, limit=limit)
    return PointsPublic(job_id=job_id, data=[point_public(p) for p in pts], count=len(pts),
                        last_seq=pts[-1].seq if pts else after)


ON_PATH = responses(404, 409, 422)  # a region job's solution is not one path (409)
PATH_DOCUMENT = {200: {"model": PathDocument, "description": "the path document (schema stepstone.path/2; "
                                                           "docs/path-schema.json), as an attachment"}}


@router.get("/{job_id}/path", responses={**ON_PATH, **PATH_DOCUMENT})
async def job_path(job_id: JobId, request: Request, storage: StorageDep) -> Response:
    """The solution path as a versioned JSON document (schema stepstone.path/2)."""
    def build() -> tuple[bytes, dict]:
        job = path_job(storage, job_id)
        doc = paths.job_path_json(job, storage.points(job_id))
        name = f"stepstone-job{job_id}-{job.task.lower()}-{job.method.lower()}.json"
        return (json.dumps(doc, ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode(),
                {"Content-Disposition": f'attachment; filename="{name}"'})

    return await cached(request, ("path", job_id), build)


def path_job(storage, job_id):
    """A job that runs one path; a region job is a 409 pointing at its own routes."""
    job = storage.get_job(job_id)
    if job.region is not None:
        raise ApiError(409, "conflict", f"job {job_id} is a region, not one path: see /api/jobs/{job_id}/region",
                       ("path", "job_id"))
    return job


def _path_points(storage, job_id):
    job = path_job(storage, job_id)
    pts = storage.points(job_id)
    if not pts:
        raise invalid((("path", "job_id"), f"job {job_id} has no path points yet"))
    return job, pts


@router.get("/{job_id}/controller", responses=ON_PATH)
def job_controller(job_id: JobId, gamma: Gamma, storage: StorageDep) -> ControllerPublic:
    """The controller at gamma, linearly interpolated between the neighbouring path points."""
    job, pts = _path_points(storage, job_id)
    try:
        return ControllerPublic(**paths.controller_at(job, pts, gamma))
    except ValueError as err:
        raise invalid((("query", "gamma"), str(err))) from None


@router.get("/{job_id}/motion", dependencies=[Guard], responses=responses(401, 404, 409, 422, 503))
async def job_motion(job_id: JobId, gamma: Gamma, request: Request, storage: StorageDep,
                     settings: SettingsDep) -> dict:
    """A recorded simulation of the controller at gamma, for replay (30 fps). Cached; a new one is
    simulated on demand, at most STEPSTONE_MOTION_WORKERS at once (a 503 with Retry-After past
    that). Needs the token when the server has one."""
    job, pts = await run_in_threadpool(_path_points, storage, job_id)
    try:
        return await run_in_threadpool(motion.motion_at, job, pts, gamma, slots=request.app.state.motion_slots)
    except ValueError as err:
        raise invalid((("query", "gamma"), str(err))) from None
    except motion.Busy:
        raise slots_busy(settings) from None


def slots_busy(settings) -> ApiError:
    """Every motion / video slot is taken: a 503 with Retry-After."""
    return busy(f"{settings.motion_workers} motion simulation(s) or video render(s) are running, the server's "
                "cap (STEPSTONE_MOTION_WORKERS)", settings.retry_after_s)


@router.post("/{job_id}/course", dependencies=[Guard], response_model=CourseWalkPublic,
             responses=responses(401, 404, 409, 415, 422, 503))
async def job_course(job_id: JobId, body: CourseRequest, request: Request, storage: StorageDep,
                     settings: SettingsDep) -> Response:
    """Walk a course (a built-in one by name, GET /api/courses, or a course document) with the job's
    path: one simulation over several obstacles, the controller at each footfall θ(γ) of what lies
    ahead, interpolated on the path. Answers the verdict (done, or the first broken rule), each
    obstacle's and the run as a replay. A course the walker fails is a 200 with `result.done` false.
    A bad document is a 422 naming each field; another task's course, or one asking for a γ beyond the
    path, a 422 with the reason. Cached; a new one takes one of the STEPSTONE_MOTION_WORKERS slots (a
    503 with Retry-After when all are busy). Needs the token when the server has one."""
    job, pts = await run_in_threadpool(_path_points, storage, job_id)

    def walk() -> bytes:  # the simulation and the encoding (a thousand frames) off the event loop
        return to_json(courses.course_walk(job, pts, body.course, slots=request.app.state.motion_slots))

    try:
        content = await run_in_threadpool(walk)
    except courses.CourseRefused as err:
        raise invalid(*((("body", "course", *loc), msg) for loc, msg in err.items)) from None
    except courses.NoPoints as err:
        raise invalid((("path", "job_id"), str(err))) from None
    except courses.Busy:
        raise slots_busy(settings) from None
    return Response(content, media_type="application/json")


Camera = Annotated[Literal[videos.CAMERAS], Query(description="the camera: side-on, from the front, or "
                                                                "tracking from behind and above")]
VIDEO = {200: {"description": "an H.264 MP4 at 30 fps (the run and its walk-on footfalls, in real time); "
                              "`X-Stepstone-Video` says whether it was `rendered` for this request or `cached`",
               "content": {videos.MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}}}},
         304: {"description": "the video has not changed since the ETag sent in If-None-Match"}}


@router.get("/{job_id}/video", dependencies=[Guard], response_class=FileResponse,
            responses={**VIDEO, **responses(401, 404, 409, 422, 500, 501, 503)})
async def job_video(job_id: JobId, gamma: Gamma, request: Request, storage: StorageDep, settings: SettingsDep,
                    camera: Camera = "side",
                    download: Annotated[bool, Query(description="as an attachment, with a file name")] = False
                    ) -> Response:
    """A video of the controller at gamma, rendered by MuJoCo (the size is STEPSTONE_VIDEO_SIZE). Cached
    by job, gamma, camera and controller; a new one is rendered in a worker process (tens of seconds),
    sharing the STEPSTONE_MOTION_WORKERS slots with /motion (a 503 with Retry-After when all are busy);
    a request for a video being rendered waits for that render. A 501 when the server cannot render.
    Needs the token when the server has one."""
    store: videos.VideoStore = request.app.state.videos

    def look_up():
        job, pts = _path_points(storage, job_id)
        try:
            req = videos.request_for(job, pts, gamma, camera, store.size)
        except ValueError as err:
            raise invalid((("query", "gamma"), str(err))) from None
        return req, store.cached(req)

    req, video = await run_in_threadpool(look_up)
    return await serve_video(request, settings, req, video, download=download)


async def serve_video(request: Request, settings, req: videos.VideoRequest, video: videos.Video | None, *,
                      download: bool) -> Response:
    """A video request answered: 304 for the ETag it already has, the cached file, or a render (503
    when every slot is busy, 501 when the server cannot render, 500 when the render failed)."""
    store: videos.VideoStore = request.app.state.videos
    headers = {"ETag": f'"{req.key}"', "Cache-Control": "private, no-cache"}
    if request.headers.get("if-none-match") in (headers["ETag"], f"W/{headers['ETag']}"):
        return Response(status_code=304, headers=headers)  # the key is the content: no render needed
    if video is None:
        try:
            video = await store.render(req)
        except videos.Busy:
            raise slots_busy(settings) from None
        except videos.RenderUnavailable as err:
            raise ApiError(501, "render_unavailable", str(err)) from None
        except videos.RenderFailed as err:
            raise ApiError(500, "render_failed", f"the video could not be rendered: {err}") from None
    headers["X-Stepstone-Video"] = "cached" if video.cached else "rendered"
    return FileResponse(video.path, media_type=videos.MEDIA_TYPE, stat_result=video.stat, headers=headers,
                        filename=req.filename if download else None)


@router.get("/{job_id}/events", response_class=EventSourceResponse, responses={**EVENTS, **responses(404, 422, 503)})
async def job_events(job_id: JobId, request: Request, storage: StorageDep, settings: SettingsDep,
                     after: EventsAfter = 0):
    """Server-sent events (state, point, progress), resumable with Last-Event-ID. At most
    STEPSTONE_MAX_STREAMS streams are open at once (a 503 with Retry-After past that)."""
    await run_in_threadpool(storage.get_job, job_id)
    return stream(request, storage, settings, job_id=job_id, after=after)
