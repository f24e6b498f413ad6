"""Server-Sent Events over the stored event log, resumable with Last-Event-ID.

The stream polls storage (so it works with a runner in another process),
sends every event after the client's last id, and ends with an `end` event
once every job it covers has reached a final state.
"""

from __future__ import annotations

import asyncio
import json

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from sse_starlette.sse import EventSourceResponse

from stepstone_service.records import ACTIVE_STATES


def _last_event_id(request: Request, after: int) -> int:
    header = request.headers.get("last-event-id")
    if header is not None and header.strip().isdigit():
        return max(after, int(header))
    return after


def _finished(storage, job_id, experiment_id) -> bool:
    if job_id is not None:
        return storage.get_job(job_id).state not in ACTIVE_STATES
    jobs, _ = storage.list_jobs(experiment_id=experiment_id, limit=100)
    return all(j.state not in ACTIVE_STATES for j in jobs)


def stream(request: Request, storage, settings, *, job_id=None, experiment_id=None, after: int = 0):
    last = _last_event_id(request, after)

    async def events():
        nonlocal last
        while True:
            done = await run_in_threadpool(_finished, storage, job_id, experiment_id)
            batch = await run_in_threadpool(storage.events, job_id=job_id, experiment_id=experiment_id,
                                            after=last)
            for e in batch:
                last = e.id
                yield {"id": str(e.id), "event": e.type, "data": json.dumps({**e.data, "event_id": e.id})}
            if done and not batch:
                yield {"event": "end", "data": json.dumps({"last_event_id": last})}
                return
            if await request.is_disconnected():
                return
            if not batch:
                await asyncio.sleep(settings.poll_s)

    return EventSourceResponse(events(), ping=15)
