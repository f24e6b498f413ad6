"""Motion at a gamma of a job's path: the interpolated controller, simulated and
recorded for replay. Results are cached per (task, character, gamma, theta).

A new motion costs a simulation (~0.3 s of CPU); `slots` bounds how many run at once
(STEPSTONE_MOTION_WORKERS, shared with the video renders of videos.py): with every slot
taken, a request for an uncached motion is refused with `Busy` at once (the API's 503 with
Retry-After) instead of queueing on the API's threads, so /health and the other reads stay
fast. Cached motions are always served.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from stepstone import replay
from stepstone_service import paths
from stepstone_service.records import JobRecord, PointRecord

CACHE_SIZE = 64
_cache: OrderedDict[tuple, dict] = OrderedDict()
_cache_lock = threading.Lock()


class Busy(RuntimeError):
    """Every motion slot is simulating; try again shortly."""


def _cached(key: tuple) -> dict | None:
    with _cache_lock:
        out = _cache.get(key)
        if out is not None:
            _cache.move_to_end(key)
        return out


def _store(key: tuple, value: dict) -> None:
    with _cache_lock:
        _cache[key] = value
        _cache.move_to_end(key)
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)


def motion_at(job: JobRecord, points: list[PointRecord], gamma: float, *,
              slots: threading.Semaphore | None = None) -> dict:
    theta = paths.job_path(job, points).theta_at(gamma)
    return simulated(job, gamma, theta, slots=slots)


def simulated(job: JobRecord, gamma: float, theta, *, fields: dict | None = None,
              slots: threading.Semaphore | None = None) -> dict:
    """The motion of controller theta at gamma (and, for a region's point, its axis's `fields`)."""
    fields = dict(fields or {})
    key = (job.task, job.character, float(gamma), tuple(float(t) for t in theta), tuple(sorted(fields.items())))
    motion = _cached(key)
    if motion is None:
        if slots is not None and not slots.acquire(blocking=False):
            raise Busy("every motion slot is simulating")
        try:
            motion = _cached(key)  # another request may have made it meanwhile
            if motion is None:
                motion = replay.record_motion(job.task, float(gamma), key[3], character=job.character,
                                              fields=fields)
                _store(key, motion)
        finally:
            if slots is not None:
                slots.release()
    out = dict(motion)
    out["job_id"] = job.id
    return out
