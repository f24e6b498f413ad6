"""Property-based requests over the whole OpenAPI schema: no request makes a 5xx."""

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings

from stepstone.runspec import RunSpec
from stepstone.tasks import get_task
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('fuzz') / 'fuzz.db'}"
    storage = Storage(url)
    # a job with points, so the job routes have something real to answer about
    job = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=10, seed=0))
    theta = get_task("HILL").named(get_task("HILL").theta0())
    storage.claim_job("fuzz", lease_s=3600)
    storage.record_step(job.id, "fuzz", lease_s=3600, checkpoint={}, progress={"gamma_reached": 1.0}, points=[
        {"seq": i, "gamma": float(i), "theta": theta, "f": 0.1, "terms": {}, "evaluations": i, "simulations": i,
         "wall_s": 0.0, "kind": "advance"} for i in range(2)])
    return create_app(Settings(database_url=url, embedded_runner=False), storage=storage)


def test_no_request_gives_a_server_error(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    # SSE streams never end for running jobs, and motion runs a simulation: both are tested elsewhere
    schema = schema.exclude(path_regex=r".*/(events|motion)$")
    seen = []
    for result in schema.get_all_operations():
        operation = result.ok()

        @given(case=operation.as_strategy())
        @settings(max_examples=30, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        def check(case):
            response = case.call()
            seen.append(response.status_code)
            assert response.status_code < 500, (case.method, case.formatted_path, case.query, case.body,
                                                response.status_code, response.text[:300])

        check()
    assert len(seen) > 200 and any(400 <= c < 500 for c in seen) and any(c < 300 for c in seen)
