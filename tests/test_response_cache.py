"""The hot reads (job list, job, path) come from a cache keyed on the event log, and a reader
still sees every change at once: each change writes an event."""

import time

from fastapi.testclient import TestClient

from stepstone.runspec import RunSpec
from stepstone_service.api.app import create_app
from stepstone_service.api.cache import VERSION_S
from stepstone_service.settings import Settings


def _client(storage, **kw):
    settings = Settings(database_url=storage.url, embedded_runner=False, examples=False, **kw)
    return TestClient(create_app(settings, storage=storage))


def test_reads_are_served_from_the_cache_until_something_changes(storage):
    job = storage.create_job(RunSpec(task="HILL", method="STOC2", budget=50).check())
    with _client(storage) as c:
        cache = c.app.state.response_cache
        first = c.get(f"/api/jobs/{job.id}").json()
        hits = cache.hits
        time.sleep(2 * VERSION_S)  # the log is looked at again: the job's creation is the start, not a change
        assert c.get(f"/api/jobs/{job.id}").json()["state"] == first["state"] == "queued"
        assert cache.hits == hits + 1  # the second read was not built again
        storage.claim_job("runner-1", lease_s=60)  # a runner in another process: only the database changed
        assert c.get(f"/api/jobs/{job.id}").json()["state"] == "running"
        assert c.post(f"/api/jobs/{job.id}/cancel", json={}).status_code == 200
        assert c.get(f"/api/jobs/{job.id}").json()["cancel_requested"] is True  # a flag alone is a change too
        listed = c.get("/api/jobs").json()["data"]
        assert [j["cancel_requested"] for j in listed] == [True]
        storage.record_step(job.id, "runner-1", lease_s=60, checkpoint={}, progress={"evaluations": 7}, points=[
            {"seq": 0, "gamma": 0.0, "theta": {"a": 1.0}, "f": 0.1, "terms": {}, "evaluations": 7,
             "simulations": 7, "wall_s": 0.1, "kind": "start"}])
        assert c.get(f"/api/jobs/{job.id}").json()["evaluations"] == 7
        assert len(c.get(f"/api/jobs/{job.id}/path").json()["points"]) == 1
        assert c.get("/api/jobs").json()["data"][0]["points_count"] == 1


def test_the_cache_can_be_turned_off(storage):
    storage.create_job(RunSpec(task="HILL", method="GRAD", budget=5).check())
    with _client(storage, response_cache_s=0) as c:
        assert c.app.state.response_cache is None
        assert c.get("/api/jobs").json()["count"] == 1


def test_requests_that_arrive_together_share_one_build():
    import asyncio

    from stepstone_service.api.cache import ResponseCache

    class Store:  # the things the cache asks of storage
        writes = 0

        def latest_event_id(self):
            return 1

        def changes_since(self, after):
            return {}

    cache, built = ResponseCache(ttl_s=10), []

    def build():
        import time

        time.sleep(0.05)
        built.append(1)
        return b"{}"

    async def many():
        return await asyncio.gather(*(cache.respond(Store(), "k", build) for _ in range(20)))

    responses = asyncio.run(many())
    assert len(built) == 1 and {r.body for r in responses} == {b"{}"}


def test_an_event_that_commits_late_with_a_lower_id_still_drops_its_jobs_body():
    """On PostgreSQL ids are in commit order only within a stream: job 2's event 7 may become
    visible after job 1's event 10 was seen."""
    import asyncio

    from stepstone_service.api import cache as cache_mod

    class Store:
        writes = 0
        log = {1: 10}  # job -> its newest visible event id

        def latest_event_id(self):
            return max(self.log.values())

        def changes_since(self, after):
            return {j: last for j, last in self.log.items() if last > after}

    store, bodies = Store(), iter([b"old", b"new"])
    cache = cache_mod.ResponseCache(ttl_s=60)
    cache_mod.VERSION_S, saved = 0.0, cache_mod.VERSION_S
    try:
        async def read():
            return (await cache.respond(store, ("job", 2), lambda: next(bodies))).body

        assert asyncio.run(read()) == b"old"
        assert asyncio.run(read()) == b"old"  # nothing changed: served from the cache
        store.log[2] = 7  # committed late, below the newest id seen
        assert asyncio.run(read()) == b"new"
    finally:
        cache_mod.VERSION_S = saved
