from typing import Annotated

from fastapi import APIRouter, Query, Request

from stepstone_service.api.convert import experiment_public
from stepstone_service.api.deps import EventsAfter, ExperimentId, Guard, Offset, SettingsDep, StorageDep
from stepstone_service.api.events import stream
from stepstone_service.api.routes.jobs import checked
from stepstone_service.api.schemas import ExperimentCreate, ExperimentPublic, ExperimentsPublic

router = APIRouter(prefix="/api/experiments", tags=["experiments"])


def _public(storage, exp):
    jobs = [storage.get_job(i) for i in exp.job_ids]
    return experiment_public(exp, jobs)


@router.post("", status_code=201, dependencies=[Guard])
def create_experiment(body: ExperimentCreate, storage: StorageDep, settings: SettingsDep) -> ExperimentPublic:
    """One task run by several methods with shared settings: one of the paper's figures."""
    return _public(storage, storage.create_experiment(checked(body, settings)))


@router.get("")
def list_experiments(storage: StorageDep, limit: Annotated[int, Query(ge=1, le=200)] = 50,
                     offset: Offset = 0) -> ExperimentsPublic:
    exps, total = storage.list_experiments(limit=limit, offset=offset)
    return ExperimentsPublic(data=[_public(storage, e) for e in exps], count=total, limit=limit, offset=offset)


@router.get("/{experiment_id}")
def get_experiment(experiment_id: ExperimentId, storage: StorageDep) -> ExperimentPublic:
    return _public(storage, storage.get_experiment(experiment_id))


@router.get("/{experiment_id}/events")
async def experiment_events(experiment_id: ExperimentId, request: Request, storage: StorageDep, settings: SettingsDep,
                            after: EventsAfter = 0):
    """Server-sent events of every job of the experiment, resumable with Last-Event-ID."""
    storage.get_experiment(experiment_id)
    return stream(request, storage, settings, experiment_id=experiment_id, after=after)
