"""Server-Sent Events over the stored event log, resumable with Last-Event-ID.

The stream polls storage (so it works with a runner in another process),
sends every event after the client's last id, and ends with an `end` event
once every job it covers has reached a final state.

Exactly once, in order: storage makes a stream's event ids visible in id order
(storage.py, `_order_events`), so once a poll has returned id N no event of the
stream with a smaller id can appear later. Polling "after the last id sent" and
resuming "after Last-Event-ID" therefore neither skip nor repeat an event. The
end is decided from a read made before the last (empty) poll, and a job's final
state and its `state` event are committed together, so nothing follows `end`.

Where a stream starts: after `?after=` or the `Last-Event-ID` header, whichever
is later. The header, when present and not blank, must be an event id as this
server writes them: ASCII decimal digits, at most 2^63 - 1. Anything else
(`²`, `-1`, `1e3`, 10^25) is a 422 located at ["header", "last-event-id"],
answered before the stream opens, like an out-of-range `?after=`.
"""

from __future__ import annotations

import asyncio
import json

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from sse_starlette.sse import EventSourceResponse

from stepstone_service.api.convert import invalid
from stepstone_service.api.deps import MAX_ID
from stepstone_service.records import ACTIVE_STATES


def _last_event_id(request: Request, after: int) -> int:
    header = (request.headers.get("last-event-id") or "").strip()
    if not header:
        return after
    # isdecimal() alone admits other scripts' digits; the length check keeps int() off huge strings
    if not (header.isascii() and header.isdecimal() and len(header) <= len(str(MAX_ID))) or int(header) > MAX_ID:
        shown = repr(header) if len(header) <= 40 else repr(header[:40]) + "…"
        raise invalid((("header", "last-event-id"),
                       f"Last-Event-ID {shown} is not an event id (ASCII digits, at most {MAX_ID})"))
    return max(after, int(header))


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
