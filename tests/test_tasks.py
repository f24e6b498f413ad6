"""The paper's premise on every task: theta0 works at gamma0 and fails at gammaT."""

import json

import numpy as np
import pytest

from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.tasks import TASKS, get_task


@pytest.fixture(scope="module")
def premise():
    ev = BatchedEvaluator()
    return {name: ev.evaluate(task, [Candidate(task.gamma0, tuple(task.theta0())),
                                     Candidate(task.gamma_target, tuple(task.theta0()))])
            for name, task in TASKS.items()}


@pytest.mark.parametrize("name", list(TASKS))
def test_theta0_works_at_gamma0(premise, name):
    ok = premise[name][0]
    assert not ok.failed, ok.reason
    assert np.isfinite(ok.f) and ok.terms["delta_theta"] == 0.0
    assert ok.steps >= TASKS[name].n_task


@pytest.mark.parametrize("name", list(TASKS))
def test_theta0_fails_at_gamma_target(premise, name):
    bad = premise[name][1]
    assert bad.failed and np.isnan(bad.f)
    assert bad.reason


@pytest.mark.parametrize("name", list(TASKS))
def test_walk_cli_fails_at_target_with_a_reason(run_cli, name):
    task = TASKS[name]
    out = run_cli("walk", "--task", name.lower(), "--gamma", str(task.gamma_target), "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["failed"] is True and report["reason"]


def test_parameter_spaces_are_named_with_units_bounds_and_windows():
    sizes = {"STEPUP": 32, "STEPOVER": 32, "PUSH": 16, "HILL": 12, "ICE": 28}
    for name, task in TASKS.items():
        assert len(task.parameters) == sizes[name]
        assert len(set(task.parameter_names)) == len(task.parameters)
        for p in task.parameters:
            assert p.unit in ("rad", "rad/m", "s")
            assert p.lower <= p.nominal <= p.upper and p.window > 0


def test_names_are_accepted_in_any_case():
    assert get_task("stepup") is get_task("STEPUP") is get_task("StepUp")


def test_ice_is_a_friction_problem():
    """Nominal walking degrades with friction: it grips at gamma0, slips at the target."""
    task = TASKS["ICE"]
    res = BatchedEvaluator().evaluate(task, [Candidate(g, tuple(task.theta0())) for g in (0.18, 0.08)])
    assert not res[0].failed
    assert res[1].failed and "slip" in res[1].reason


def test_tasks_cli_lists_the_catalogue(run_cli):
    out = run_cli("tasks", "--json")
    assert out.returncode == 0, out.stderr
    rows = {r["name"]: r for r in json.loads(out.stdout)}
    assert set(rows) == set(TASKS)
    assert rows["STEPUP"]["gamma_target"] == 0.65 and rows["ICE"]["delta_gamma"] == -0.03
    for r in rows.values():
        assert {"gamma0", "delta_gamma", "gamma_target", "parameters"} <= set(r)
