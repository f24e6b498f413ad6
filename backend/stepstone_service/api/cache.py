"""Ready-made JSON for the hot reads: the job list, a job, its path document.

Every change to a job or an experiment writes an event (storage.py), so the
event log's newest id is a version of everything these reads show. A cached
body is served while that version is unchanged and the body is younger than
`ttl_s` (a job's `age_s` moves with the clock); anything else builds it again.
The log is looked at most every VERSION_S (one grouped query: which jobs have
new events) and at once after any write this process made, so a client reads
its own writes at once and another process's (a runner's) within VERSION_S;
a job's body is dropped only when that job changed, a list's when any did,
and one build serves every request waiting for it. 50 clients polling while a
job runs then cost a build per change of what they read, not one per request
(docs/bench/api.md).
"""

from __future__ import annotations

import asyncio
import collections
import time
from collections.abc import Callable, Hashable

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

VERSION_S = 0.05  # how stale the version may be for writes made by other processes
LOOKBACK = 2000  # event ids looked back past the newest seen (commits in flight at once write fewer)


class ResponseCache:
    """Keys are ("job", id), ("path", id) — dropped when that job has a new event — or anything
    else (the lists), dropped when any job has one. Used from the event loop only (builds run in
    worker threads, their results are stored back in the loop), so it needs no lock."""

    def __init__(self, *, max_entries: int = 1024, ttl_s: float = 1.0):
        self.max_entries = max_entries
        self.ttl_s = ttl_s
        self._entries: collections.OrderedDict[Hashable, tuple[int, float, tuple]] = collections.OrderedDict()
        self._seen = -1  # the newest event id looked at
        self._read_at, self._writes = -1e9, -1  # when it was, and this process's writes then
        self._known: dict[int, int] = {}  # job id -> its newest event id seen
        self._epoch = 0  # counts the looks that found a change; entries carry the epoch they were built in
        self._job_changed: dict[int, int] = {}  # job id -> the epoch its last change was found in
        self._any_changed = 0
        self._building: dict[tuple[Hashable, int], asyncio.Future] = {}  # in the event loop only
        self.hits = self.misses = self.builds = 0

    def version(self, storage) -> int:
        """The epoch: the log is looked at again after VERSION_S or after a write of this process,
        and a job whose newest event is newer than the one seen before changed. The look goes
        LOOKBACK ids back, not just past the newest id seen: on PostgreSQL ids are visible in
        order within one experiment's (or lone job's) stream only, so another stream's event can
        commit later with a lower id; a job's own events are in order, so its newest id decides.
        Called in the event loop: one grouped, indexed range query, cheaper than a thread hop."""
        now, writes = time.monotonic(), storage.writes
        if now - self._read_at > VERSION_S or writes != self._writes:
            if self._seen < 0:  # the first look: what is in the log now is the start, not a change
                self._seen = storage.latest_event_id()
                self._known.update(storage.changes_since(max(0, self._seen - LOOKBACK)))
            else:
                rows = storage.changes_since(max(0, self._seen - LOOKBACK))
                changed = {j: last for j, last in rows.items() if last > self._known.get(j, -1)}
                if changed:
                    self._epoch += 1
                    self._known.update(changed)
                    for j in changed:
                        self._job_changed[j] = self._epoch
                    self._any_changed = self._epoch
                    self._seen = max(self._seen, *changed.values())
            self._read_at, self._writes = now, writes
        return self._epoch

    def _changed_at(self, key: Hashable) -> int:
        if isinstance(key, tuple) and len(key) == 2 and key[0] in ("job", "path"):
            return self._job_changed.get(key[1], 0)
        return self._any_changed

    def _get(self, key: Hashable) -> tuple | None:
        entry = self._entries.get(key)
        if (entry is None or entry[0] < self._changed_at(key)
                or time.monotonic() - entry[1] > self.ttl_s):
            self.misses += 1
            return None
        self._entries.move_to_end(key)
        self.hits += 1
        return entry[2]

    def _put(self, key: Hashable, version: int, body: tuple) -> None:
        self._entries[key] = (version, time.monotonic(), body)
        self._entries.move_to_end(key)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)

    async def respond(self, storage, key: Hashable, build: Callable[[], bytes | tuple[bytes, dict]]) -> Response:
        """The response for `key`, built in a worker thread when it is not cached or its job (any
        job, for a list) changed since. `build` gives the body, or the body and its headers."""
        version = self.version(storage)
        got = self._get(key)
        if got is None:
            got = await self._build_once(key, version, build)
        return Response(got[0], media_type="application/json", headers=got[1])

    async def _build_once(self, key: Hashable, version: int, build) -> tuple:
        """One build per (key, version) however many requests want it at once: when a change
        lands, 50 clients waiting on the same body would otherwise build it 50 times. The build is
        a task of its own, so a request that goes away does not take it from the others. The entry
        carries the epoch seen before the build, so a change found during it drops it."""
        task = self._building.get((key, version))
        if task is None:
            task = self._building[(key, version)] = asyncio.ensure_future(self._build(key, version, build))
            task.add_done_callback(lambda t: self._done(key, version, t))
        return await asyncio.shield(task)

    async def _build(self, key: Hashable, version: int, build) -> tuple:
        self.builds += 1
        got = _body_and_headers(await run_in_threadpool(build))
        self._put(key, version, got)
        return got

    def _done(self, key: Hashable, version: int, task: asyncio.Future) -> None:
        self._building.pop((key, version), None)
        if not task.cancelled():
            task.exception()  # retrieved: no "never retrieved" warning when every waiter went away


def _body_and_headers(built) -> tuple[bytes, dict | None]:
    return built if isinstance(built, tuple) else (built, None)


async def cached(request: Request, key: Hashable, build: Callable[[], bytes | tuple[bytes, dict]]) -> Response:
    """The app's cache (`STEPSTONE_RESPONSE_CACHE_S`; 0 turns it off and every read builds)."""
    cache: ResponseCache | None = request.app.state.response_cache
    if cache is None:
        body, headers = _body_and_headers(await run_in_threadpool(build))
        return Response(body, media_type="application/json", headers=headers)
    return await cache.respond(request.app.state.storage, key, build)
