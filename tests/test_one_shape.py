"""One shape per idea: a run spec checked once, a path point defined once, a typed
method state whose checkpoints (old and new) restore, statuses as enums."""

import dataclasses
import json

import pytest
import sqlalchemy as sa
from analytic import problem, valley
from fastapi.testclient import TestClient

from stepstone.errors import InvalidInput
from stepstone.methods import METHODS, PathPoint, StopReason, get_method, methods_public
from stepstone.methods.path import point_fields
from stepstone.runspec import MAX_BUDGET, ExperimentSpec, InvalidRun, RunSpec
from stepstone_service.api.app import create_app
from stepstone_service.api.schemas import PointPublic
from stepstone_service.models import Point
from stepstone_service.records import PointRecord
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

# --- the run spec


def test_a_spec_reports_every_problem_with_its_field_at_once():
    spec = RunSpec(task="HILL", method="NOPE", character="robot", budget=MAX_BUDGET + 1,
                   options={"delta_gamma": -3.0, "gamma_target": 99.0})
    with pytest.raises(InvalidRun) as err:
        spec.check()
    fields = {loc for loc, _ in err.value.problems}
    assert fields == {("method",), ("character",), ("budget",), ("options", "delta_gamma"), ("options", "gamma_target")}
    spec = RunSpec(task="HILL", method="hybrid", budget=10, options={"delta_gamma": -3.0, "gamma_target": 99.0})
    with pytest.raises(InvalidRun) as err:
        spec.check()
    assert {loc for loc, _ in err.value.problems} == {("options", "delta_gamma"), ("options", "gamma_target")}
    assert "sign of HILL's" in str(err.value) and "range [0, 40] deg" in str(err.value)


def test_a_checked_spec_is_canonical_and_resolves_the_comparison_gamma_once():
    spec = RunSpec(task="ice", method="stoc2", character="3D", budget=50).check()
    assert (spec.task, spec.method, spec.character) == ("ICE", "STOC2", "3d")
    assert spec.options.compare_gamma == spec.task_for().compare_gamma == 0.11
    assert spec.check() == spec  # checking a checked spec changes nothing


def test_the_budget_cap_is_the_servers_when_it_is_lower():
    spec = RunSpec(task="HILL", method="GRAD", budget=5000)
    assert spec.check().budget == 5000
    with pytest.raises(InvalidRun, match="budget: must be at most 1000 evaluations"):
        spec.check(max_budget=1000)


def test_an_experiment_is_one_spec_per_method_and_methods_are_distinct():
    exp = ExperimentSpec(task="HILL", methods=["grad", "HYBRID"], budget=30, seed=4).check()
    runs = exp.runs()
    assert [r.method for r in runs] == ["GRAD", "HYBRID"] and {r.seed for r in runs} == {4}
    with pytest.raises(InvalidRun, match="HYBRID is listed twice"):
        ExperimentSpec(task="HILL", methods=["hybrid", "HYBRID"]).check()
    with pytest.raises(InvalidRun):  # the schema allows at most one of each registered method
        ExperimentSpec.build(task="HILL", methods=list(METHODS) + ["GRAD"])


def test_the_api_and_the_cli_refuse_a_run_with_the_same_words(tmp_path, run_cli):
    body = {"task": "HILL", "method": "GRAD", "budget": 10, "options": {"delta_gamma": -1}}
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'a.db'}", embedded_runner=False,
                              examples=False, max_budget=1000))
    with TestClient(app) as client:
        r = client.post("/api/jobs", json=body)
        assert r.status_code == 422
        (problem_,) = r.json()["detail"]
        assert problem_["loc"] == ["body", "options", "delta_gamma"]
        r = client.post("/api/jobs", json={**body, "budget": 5000, "options": {}})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "budget"]
        assert client.get("/api/jobs").json()["count"] == 0  # nothing stored
    res = run_cli("continue", "--task", "hill", "--method", "grad", "--budget", "10", "--delta-gamma", "-1",
                  "--out", str(tmp_path / "p.json"))
    assert res.returncode == 2 and problem_["msg"] in res.stderr and "Traceback" not in res.stderr


# --- one point


def test_every_form_of_a_point_follows_pathpoint():
    fields = set(point_fields())
    assert fields == {f.name for f in dataclasses.fields(PathPoint)}
    assert {c.name for c in Point.__table__.columns} == fields | {"job_id", "seq"}  # the ORM row
    assert set(PointPublic.model_fields) == fields | {"seq"}  # the API
    assert {f.name for f in dataclasses.fields(PointRecord)} == fields | {"job_id", "seq"}  # the record
    p = PathPoint(gamma=0.5, theta={"a": 1.0}, f=0.1, terms={"g": 0.1}, evaluations=3, simulations=4, wall_s=0.2,
                  kind="advance")
    assert set(p.to_json()) == fields and PathPoint.from_json(p.to_json()) == p  # the path document


def test_the_migrated_points_table_has_the_pathpoint_columns(tmp_path):
    storage = Storage(f"sqlite:///{tmp_path / 'm.db'}")  # migrated by Alembic, not created from the ORM
    try:
        columns = {c["name"] for c in sa.inspect(storage._read_engine).get_columns("points")}
    finally:
        storage.close()
    assert columns == set(point_fields()) | {"job_id", "seq"}


# --- the method state


def _old_format(checkpoint: dict, names) -> dict:
    """A checkpoint as stored before the state was typed: theta lists in the points, a method's
    own fields in "extra"."""
    old = json.loads(json.dumps(checkpoint))
    for p in old["state"]["points"]:
        p["theta"] = [p["theta"][n] for n in names]
    return old


@pytest.mark.parametrize("name", ["STOC2", "HYBRID", "CMA"])
def test_old_and_new_checkpoints_resume_to_the_same_path(name):
    prob = problem(valley([0.3, -0.2], [1.0, -0.5]), gamma_target=0.6)
    full = get_method(name)(prob, seed=2, budget=600)
    checkpoints = []
    full.run(on_step=lambda m: checkpoints.append(json.loads(json.dumps(m.checkpoint()))))
    k = len(checkpoints) // 2
    assert "extra" in checkpoints[k]["state"]
    for cp in (checkpoints[k], _old_format(checkpoints[k], prob.parameter_names)):
        resumed = get_method(name).restore(problem(valley([0.3, -0.2], [1.0, -0.5]), gamma_target=0.6), cp)
        path = resumed.run()
        assert all(p.same_as(q) for p, q in zip(path.points, full.path().points, strict=True))
        assert (path.stop_reason, path.evaluations) == (full.stop_reason, full.evaluations)


def test_extending_the_budget_is_public_and_reopens_only_a_spent_run():
    prob = problem(valley([0.3, -0.2], [1.0, -0.5]), gamma_target=0.6)
    m = get_method("STOC2")(prob, seed=1, budget=20)
    m.run()
    assert m.stop_reason is StopReason.BUDGET and m.stop_reason == "budget spent"
    with pytest.raises(InvalidInput, match="below the 20 evaluations"):
        m.extend_budget(10)
    m.extend_budget(400)
    assert not m.done
    m.run()
    assert m.evaluations > 20


def test_the_method_registry_carries_what_the_catalogue_and_dashboard_show():
    rows = methods_public()
    assert [r["name"] for r in rows] == list(METHODS)
    assert all(r["description"] and r["colour"].startswith("#") for r in rows)
    assert {r["name"] for r in rows if r["paper"]} == {"GRAD", "HYBRID", "STOC1", "STOC2", "STOC3"}
