from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from sse_starlette.sse import EventSourceResponse

from stepstone_service.api.convert import experiment_public
from stepstone_service.api.deps import EventsAfter, ExperimentId, Guard, ListingDep, SettingsDep, StorageDep
from stepstone_service.api.errors import EVENTS, responses
from stepstone_service.api.events import stream
from stepstone_service.api.routes.jobs import NO_BODY, QUEUED, checked, queue_room
from stepstone_service.api.schemas import ExperimentCreate, ExperimentPublic, ExperimentsPublic

router = APIRouter(prefix="/api/experiments", tags=["experiments"])


def _public(storage, exp):
    jobs = [storage.get_job(i) for i in exp.job_ids]
    return experiment_public(exp, jobs)


@router.post("", status_code=201, dependencies=[Guard], responses=QUEUED)
def create_experiment(body: ExperimentCreate, storage: StorageDep, settings: SettingsDep) -> ExperimentPublic:
    """One task run by several methods with shared settings: one of the paper's figures."""
    spec = checked(body, settings)
    with queue_room(storage, settings, spec.budget * len(spec.methods)):
        return _public(storage, storage.create_experiment(spec))


@router.get("", responses=responses(422))
def list_experiments(storage: StorageDep, page: ListingDep) -> ExperimentsPublic:
    """A page of experiments (newest first unless `sort` says otherwise) and how many match (`count`);
    filter by the experiment's state (from its jobs', as each shows it), task, character, or a method
    it runs (names in any case; an unknown one is a 422 naming the parameter and the values it takes)."""
    exps, total = storage.list_experiments(state=page.state, task=page.task, method=page.method,
                                           character=page.character, sort=page.sort, limit=page.limit,
                                           offset=page.offset)
    return ExperimentsPublic(data=[_public(storage, e) for e in exps], count=total, limit=page.limit,
                             offset=page.offset)


@router.get("/{experiment_id}", responses=responses(404, 422))
def get_experiment(experiment_id: ExperimentId, storage: StorageDep) -> ExperimentPublic:
    return _public(storage, storage.get_experiment(experiment_id))


@router.post("/{experiment_id}/cancel", dependencies=[Guard], responses=responses(401, 404, 409, 415, 422),
             openapi_extra=NO_BODY)
def cancel_experiment(experiment_id: ExperimentId, storage: StorageDep) -> ExperimentPublic:
    """Cancel every queued or running job of the experiment, in one transaction: queued ones at once,
    running ones at their next continuation step. 409 if none is queued or running."""
    return _public(storage, storage.cancel_experiment(experiment_id))


@router.get("/{experiment_id}/events", response_class=EventSourceResponse,
            responses={**EVENTS, **responses(404, 422, 503)})
async def experiment_events(experiment_id: ExperimentId, request: Request, storage: StorageDep, settings: SettingsDep,
                            after: EventsAfter = 0):
    """Server-sent events of every job of the experiment, resumable with Last-Event-ID. At most
    STEPSTONE_MAX_STREAMS streams are open at once (a 503 with Retry-After past that)."""
    await run_in_threadpool(storage.get_experiment, experiment_id)
    return stream(request, storage, settings, experiment_id=experiment_id, after=after)
