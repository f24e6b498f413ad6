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
import threading
import time
from collections.abc import Callable, Hashable

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

VERSION_S = 0.05  # how stale the version may be for writes made by other processes


class ResponseCache:
    """Keys are ("job", id), ("path", id) — dropped when that job has a new event — or anything
    else (the lists), dropped when any job has one."""

    def __init__(self, *, max_entries: int = 1024, ttl_s: float = 1.0):
        self.max_entries = max_entries
        self.ttl_s = ttl_s
        self._entries: collections.OrderedDict[Hashable, tuple[int, float, tuple]] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._seen = -1  # the newest event id looked at
        self._read_at, self._writes = -1e9, -1  # when it was, and this process's writes then
        self._job_changed: dict[int, int] = {}  # job id -> its newest event id
        self._any_changed = 0
        self._building: dict[tuple[Hashable, int], asyncio.Future] = {}  # in the event loop only
        self.hits = self.misses = self.builds = 0

    def version(self, storage) -> int:
        """The newest event id, looked at again after VERSION_S or after a write of this process;
        the jobs with new events are noted. Called in the event loop: one grouped, indexed query,
        cheaper than a thread hop."""
        now, writes = time.monotonic(), storage.writes
        if now - self._read_at > VERSION_S or writes != self._writes:
            changed = storage.changes_since(self._seen) if self._seen >= 0 else {}
            if self._seen < 0:
                self._seen = storage.latest_event_id()
            if changed:
                with self._lock:
                    self._job_changed.update(changed)
                    self._seen = self._any_changed = max(changed.values())
            self._read_at, self._writes = now, writes
        return self._seen

    def _changed_at(self, key: Hashable) -> int:
        if isinstance(key, tuple) and len(key) == 2 and key[0] in ("job", "path"):
            return self._job_changed.get(key[1], 0)
        return self._any_changed

    def _get(self, key: Hashable) -> tuple | None:
        with self._lock:
            entry = self._entries.get(key)
            if (entry is None or entry[0] < self._changed_at(key)
                    or time.monotonic() - entry[1] > self.ttl_s):
                self.misses += 1
                return None
            self._entries.move_to_end(key)
            self.hits += 1
            return entry[2]

    def _put(self, key: Hashable, version: int, body: tuple) -> None:
        with self._lock:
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
        lands, 50 clients waiting on the same body would otherwise build it 50 times. The entry
        carries the version seen before the build, so a change that lands during it drops it."""
        pending = self._building.get((key, version))
        if pending is not None:
            return await asyncio.shield(pending)
        pending = self._building[(key, version)] = asyncio.get_running_loop().create_future()
        try:
            self.builds += 1
            got = _body_and_headers(await run_in_threadpool(build))
            self._put(key, version, got)
            pending.set_result(got)
            return got
        except BaseException as err:  # the waiters get the same answer (a 404, say)
            pending.set_exception(err)
            pending.exception()  # retrieved: no "never retrieved" warning when nobody waited
            raise
        finally:
            del self._building[(key, version)]


def _body_and_headers(built) -> tuple[bytes, dict | None]:
    return built if isinstance(built, tuple) else (built, None)


async def cached(request: Request, key: Hashable, build: Callable[[], bytes | tuple[bytes, dict]]) -> Response:
    """The app's cache (`STEPSTONE_RESPONSE_CACHE_S`; 0 turns it off and every read builds)."""
    cache: ResponseCache | None = request.app.state.response_cache
    if cache is None:
        body, headers = _body_and_headers(await run_in_threadpool(build))
        return Response(body, media_type="application/json", headers=headers)
    return await cache.respond(request.app.state.storage, key, build)
