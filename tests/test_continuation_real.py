"""Short real continuation runs on the simulator, end to end through the CLI."""

import json

import pytest

from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.runspec import RunSpec
from stepstone.tasks import get_task


@pytest.fixture(scope="module")
def stepup_path(tmp_path_factory):
    return RunSpec(task="STEPUP", method="STOC2", budget=1000, seed=0).method_for().run()


def test_stoc2_climbs_a_15cm_step_within_1000_evaluations(stepup_path):
    assert stepup_path.evaluations <= 1000
    assert stepup_path.gamma_reached >= 0.15


def test_final_theta_of_a_path_does_not_fail_when_evaluated_again(stepup_path):
    task = get_task("STEPUP")
    last = stepup_path.points[-1]
    again = BatchedEvaluator().evaluate(task, [Candidate(last.gamma, tuple(last.vector(task.parameter_names)))])[0]
    assert not again.failed and again.f == last.f


def test_hill_passes_12_degrees_and_the_cli_path_evaluates(run_cli, tmp_path):
    out_file = tmp_path / "hill.json"
    out = run_cli("continue", "--task", "hill", "--method", "stoc2", "--budget", "300", "--seed", "1",
                  "--out", str(out_file), "--quiet", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out_file.read_text())
    assert doc["schema"] == "stepstone.path/2" and doc["task"] == "HILL" and doc["method"] == "STOC2"
    assert doc["gamma_reached"] > 12.0
    assert doc["evaluations"] <= 300 and doc["stop_reason"] in ("reached target", "budget spent")
    assert {p["name"]: p["unit"] for p in doc["parameters"]}["s0_swing_hip"] == "rad"
    assert set(doc["theta0"]) == {p["name"] for p in doc["parameters"]}
    assert doc["points"][0]["kind"] == "start" and doc["points"][-1]["gamma"] == doc["gamma_reached"]
    assert 0.0 <= doc["final"]["robustness"]["share"] <= 1.0
    # the final controller, evaluated again at its gamma, does not fail
    again = run_cli("evaluate", "--task", "HILL", "--gamma", str(doc["gamma_reached"]),
                    "--params", str(out_file), "--json")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["failed"] is False
    # an interpolated controller halfway along the path
    mid = doc["gamma_reached"] / 2
    inter = run_cli("evaluate", "--task", "HILL", "--gamma", str(mid), "--params", str(out_file),
                    "--at-gamma", str(mid), "--json")
    assert inter.returncode == 0, inter.stderr
    beyond = run_cli("evaluate", "--task", "HILL", "--gamma", "3", "--params", str(out_file),
                     "--at-gamma", str(doc["gamma_reached"] + 1))
    assert beyond.returncode == 2 and "outside the path" in beyond.stderr


def test_continue_rejects_bad_options(run_cli, tmp_path):
    for args, needle in ((["--method", "annealing"], "unknown method"),
                         (["--method", "grad", "--gamma-target", "99"], "gamma_target: must lie in STEPUP"),
                         (["--method", "grad", "--delta-gamma", "-1"], "sign")):
        out = run_cli("continue", "--task", "stepup", *args, "--budget", "10",
                      "--out", str(tmp_path / "x.json"), "--quiet")
        assert out.returncode == 2 and needle in out.stderr and "Traceback" not in out.stderr
