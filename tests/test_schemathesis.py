"""Property-based requests over the whole OpenAPI schema, on SQLite and on PostgreSQL: no request
makes a 5xx, every status is one the schema documents for that operation, in the documented
content type and shape."""

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from stepstone.runspec import RunSpec
from stepstone.tasks import get_task
from stepstone_service.api.app import create_app
from stepstone_service.settings import Settings

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


@pytest.fixture
def app(storage, database_url):
    # a job with points, so the job routes have something real to answer about
    job = storage.create_job(RunSpec(task="HILL", method="GRAD", budget=10, seed=0))
    theta = get_task("HILL").named(get_task("HILL").theta0())
    storage.claim_job("fuzz", lease_s=3600)
    storage.record_step(job.id, "fuzz", lease_s=3600, checkpoint={}, progress={"gamma_reached": 1.0}, points=[
        {"seq": i, "gamma": float(i), "theta": theta, "f": 0.1, "terms": {}, "evaluations": i, "simulations": i,
         "wall_s": 0.0, "kind": "advance"} for i in range(2)])
    # a small queue cap, so the fuzz meets the 429 too
    return create_app(Settings(database_url=database_url, embedded_runner=False, examples=False, max_budget=5000,
                               max_queued_evaluations=20_000), storage=storage)


def test_no_request_gives_a_server_error_or_an_undocumented_status(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    # SSE streams never end for running jobs, motion runs a simulation and video a render: all are
    # tested elsewhere (tests/test_api_hardening.py checks their statuses are documented, test_video.py
    # the video's)
    schema = schema.exclude(path_regex=r".*/(events|motion|video)$")
    seen = []
    for result in schema.get_all_operations():
        operation = result.ok()
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):  # valid requests, then invalid ones

            @given(case=operation.as_strategy(generation_mode=mode))
            @settings(max_examples=30, deadline=None, database=None, suppress_health_check=list(HealthCheck))
            def check(case):
                response = case.call_and_validate(checks=CHECKS)
                seen.append(response.status_code)

            try:
                check()
            except Unsatisfiable:  # an operation without parameters has no invalid request to make
                assert mode is GenerationMode.NEGATIVE, operation.label
    assert len(seen) > 400 and any(400 <= c < 500 for c in seen) and any(c < 300 for c in seen)
