"""Robust evaluation (RunOptions.robust, stepstone.robust): every candidate on K scenarios of
the perturbation family, common within a continuation step, redrawn per step from (seed,
step); deterministic, resumable, independent of how the evaluator batches."""

import dataclasses
import json
import math

import pytest

from stepstone import perturb, robust
from stepstone.evaluation import BatchedEvaluator
from stepstone.runspec import PERTURBATION_KINDS, InvalidRun, RobustOptions, RunSpec

ROBUST = {"scenarios": 4}


def _spec(method="STOC2", budget=20, seed=3, **robust_options):
    return RunSpec(task="HILL", method=method, budget=budget, seed=seed,
                   options={"robust": {**ROBUST, **robust_options}}).check()


def _same_path(a, b):
    return (len(a.points) == len(b.points) and all(p.same_as(q) for p, q in zip(a.points, b.points, strict=True))
            and a.stop_reason == b.stop_reason and a.evaluations == b.evaluations
            and a.simulations == b.simulations and a.events == b.events)


def _same_points(a, b):  # as _same_path, the speculative simulations aside
    return _same_path(dataclasses.replace(a, simulations=0), dataclasses.replace(b, simulations=0))


@dataclasses.dataclass
class _R:  # what robust.combine reads of an evaluation.Result
    f: float
    failed: bool
    terms: dict
    reason: str | None = None


class _Fake:
    """An evaluator without MuJoCo: f depends on the candidate and its scenario; it records
    every call's candidates."""

    def __init__(self):
        self.calls = []

    def evaluate(self, task, cands):
        self.calls.append(list(cands))
        out = []
        for c in cands:
            p = c.perturbation  # None: the unperturbed scene
            shift = 0.0 if p is None else p.obstacle_shift_m + (p.speed_scale - 1) + p.push_force_n / 1e3
            f = sum(t * t for t in c.theta) * 1e-3 + abs(shift)
            out.append(_R(f=f, failed=False, terms={"g": f}))
        return out


def test_the_kinds_are_the_families():
    assert PERTURBATION_KINDS == perturb.KINDS


def test_scenarios_are_keyed_by_seed_and_step_and_rotate_through_the_cells():
    task = _spec().task_for()
    o = RobustOptions(scenarios=4)
    s0 = robust.scenarios(task, o, seed=3, step=0)
    assert s0 == robust.scenarios(task, o, seed=3, step=0)  # the same key, the same scenarios
    assert s0 != robust.scenarios(task, o, seed=3, step=1) and s0 != robust.scenarios(task, o, seed=4, step=0)
    assert [p.kind for p in s0] == ["placement", "speed", "push", "friction"]
    assert [p.kind for p in robust.scenarios(task, o, seed=3, step=1)] == ["mass", "placement", "speed", "push"]
    assert {p.magnitude for p in s0} == {"small"}
    mixed = robust.scenarios(task, RobustOptions(scenarios=10, magnitude="mixed"), seed=0, step=0)
    assert [(p.kind, p.magnitude) for p in mixed] == list(perturb.CELLS)
    only = robust.scenarios(task, RobustOptions(scenarios=3, kinds=("push",)), seed=0, step=2)
    assert {p.kind for p in only} == {"push"} and len(set(only)) == 3
    # never one of the final report's scenarios (stream 0 of the same seed)
    report = perturb.scenarios(task, 40, seed=3)
    assert not set(s0) & set(report)


def test_combination_mean_plus_penalty_and_failure_past_the_share():
    o = RobustOptions(scenarios=4, max_fail_share=0.25, fail_penalty=2.0)
    scen = robust.scenarios(_spec().task_for(), o, seed=0, step=0)
    ok = [_R(0.1, False, {"g": 0.1}), _R(0.3, False, {"g": 0.3}), _R(0.2, False, {"g": 0.2})]
    one_fails = robust.combine([*ok, _R(math.nan, True, {}, "fell")], scen, o)
    assert not one_fails.failed
    assert one_fails.f == pytest.approx(0.2 + 2.0 * 0.25)
    assert one_fails.terms == pytest.approx({"g": 0.2, robust.FAILURES_TERM: 0.5})
    assert one_fails.f == pytest.approx(sum(one_fails.terms.values()))
    two_fail = robust.combine([*ok[:2], _R(math.nan, True, {}, "fell"), _R(math.nan, True, {}, "fell")], scen, o)
    assert two_fail.failed and math.isnan(two_fail.f)
    assert two_fail.reason.startswith("2 of 4 scenarios failed") and "fell" in two_fail.reason
    strict = RobustOptions(scenarios=4, max_fail_share=0.0)
    assert robust.combine([*ok, _R(math.nan, True, {}, "fell")], scen, strict).failed
    clean = robust.combine([*ok, _R(0.2, False, {"g": 0.2})], scen, strict)
    assert not clean.failed and clean.f == pytest.approx(0.2) and clean.terms[robust.FAILURES_TERM] == 0.0


@pytest.mark.parametrize("method", ["STOC2", "HYBRID", "CMA"])
def test_one_call_per_batch_common_scenarios_within_a_step_new_ones_per_step(method):
    spec = _spec(method=method, budget=1000)
    fake = _Fake()
    m = spec.method_for(fake)
    seen = []  # (step, the call's scenarios)
    inner = m.problem.batch_fn

    def recording(points, step):
        before = len(fake.calls)
        out = inner(points, step)
        assert len(fake.calls) == before + 1, "a batch must go out as one call"
        cands = fake.calls[-1]
        assert len(cands) == 5 * len(points)  # K = 4 scenarios and the unperturbed scene
        per_point = {tuple(c.perturbation for c in cands[i * 5:(i + 1) * 5]) for i in range(len(points))}
        assert all(p[-1] is None and None not in p[:-1] for p in per_point)
        assert len(per_point) == 1, "every point of a batch runs on the same scenarios"
        seen.append((step, per_point.pop()))
        return out

    m.problem.batch_fn = recording
    path = m.run()
    by_step = {}
    for step, scen in seen:
        assert by_step.setdefault(step, scen) == scen, "a step's batches share its scenarios"
    assert len(by_step) >= 3 and len(set(by_step.values())) == len(by_step), "each step draws its own"
    # honest counts: every scenario run is a simulation; evaluations are the method's candidates
    assert path.simulations == sum(len(c) for c in fake.calls) == m.problem.simulations
    assert path.evaluations <= spec.budget and path.simulations >= 5 * path.evaluations


def test_robust_off_is_one_simulation_per_point():
    spec = RunSpec(task="HILL", method="STOC2", budget=10).check()
    assert spec.options.robust is None
    assert spec.problem(_Fake()).scenarios == 1


def test_a_robust_path_is_deterministic_batch_independent_and_resumes_bit_for_bit():
    spec = _spec(budget=20)
    checkpoints = []
    full = spec.method_for(BatchedEvaluator()).run(
        on_step=lambda m: checkpoints.append(json.loads(json.dumps(m.checkpoint()))))
    assert len(full.points) >= 3 and full.simulations > full.evaluations
    assert all(robust.FAILURES_TERM in p.terms for p in full.points)
    # another evaluator batching (smaller chunks, two threads): the same path, simulations too
    again = spec.method_for(BatchedEvaluator(max_batch=5, nthread=2)).run()
    assert _same_path(full, again)
    # another STOC batch size: the same points (only the speculative simulations differ)
    other = spec.replace(options={**spec.options.model_dump(), "batch_size": 3})
    small = other.method_for(BatchedEvaluator()).run()
    assert _same_points(full, small)
    k = len(checkpoints) // 2
    resumed = spec.method_for(BatchedEvaluator(), checkpoint=checkpoints[k]).run()
    assert _same_path(full, resumed)
    # robust evaluation changes what the path is
    plain = RunSpec(task="HILL", method="STOC2", budget=20, seed=3).check().method_for(BatchedEvaluator()).run()
    assert not _same_path(full, plain)


@pytest.mark.parametrize(("robust_options", "field"), [
    ({"scenarios": 0}, "scenarios"), ({"scenarios": 33}, "scenarios"), ({"scenarios": "4"}, "scenarios"),
    ({"max_fail_share": 1.0}, "max_fail_share"), ({"max_fail_share": -0.1}, "max_fail_share"),
    ({"magnitude": "huge"}, "magnitude"), ({"kinds": ["wind"]}, "kinds"), ({"kinds": []}, "kinds"),
    ({"fail_penalty": float("nan")}, "fail_penalty"), ({"shots": 3}, "shots"),
])
def test_bad_robust_options_name_their_field(robust_options, field):
    with pytest.raises(InvalidRun) as err:
        RunSpec.build(task="HILL", method="STOC2", options={"robust": robust_options})
    assert any(loc[:3] == ("options", "robust", field) for loc, _ in err.value.problems), err.value.problems


def test_a_kind_listed_twice_is_a_checked_problem():
    with pytest.raises(InvalidRun) as err:
        RunSpec(task="HILL", method="STOC2", options={"robust": {"kinds": ["push", "push"]}}).check()
    assert [loc for loc, _ in err.value.problems] == [("options", "robust", "kinds")]


def test_cli_flags(run_cli, tmp_path):
    out = run_cli("continue", "--task", "HILL", "--method", "STOC2", "--out", str(tmp_path / "p.json"),
                  "--robust-max-fail-share", "0.5")
    assert out.returncode == 2 and "--robust-scenarios" in out.stderr and "Traceback" not in out.stderr
    out = run_cli("continue", "--task", "HILL", "--method", "STOC2", "--out", str(tmp_path / "p.json"),
                  "--robust-scenarios", "64")
    assert out.returncode == 2 and "robust.scenarios" in out.stderr and "Traceback" not in out.stderr
    out = run_cli("continue", "--task", "HILL", "--method", "STOC2", "--budget", "3", "--no-robustness", "--quiet",
                  "--out", str(tmp_path / "p.json"), "--robust-scenarios", "2", "--robust-max-fail-share", "0.5")
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["spec"]["options"]["robust"]["scenarios"] == 2
    assert doc["spec"]["options"]["robust"]["max_fail_share"] == 0.5
    assert RunSpec.from_path_document(doc).options.robust == RobustOptions(scenarios=2, max_fail_share=0.5)


def test_a_robust_point_must_also_do_the_plain_task():
    """A robust rib of the measured STEPUP region kept a controller that survived 3 of its 4 perturbed
    scenarios yet fails the unperturbed scene. Robust evaluation runs each point once more, unperturbed,
    in the same call, and such a point fails."""
    from pathlib import Path

    from stepstone.evaluation import Candidate
    from stepstone.tasks import get_task

    case = json.loads((Path(__file__).parent / "data" / "robust-nominal-failure.json").read_text())
    task = get_task(case["task"], "planar")
    axis = task.axis(case["axis"])
    theta = [case["theta"][n] for n in task.parameter_names]
    plain = BatchedEvaluator(character="planar").evaluate(
        task, [Candidate(case["gamma"], tuple(theta), **axis.candidate_fields(case["value"]))])[0]
    assert plain.failed

    calls = []

    class Counting:
        def __init__(self):
            self.inner = BatchedEvaluator(character="planar")

        def evaluate(self, t, cands):
            calls.append(len(cands))
            return self.inner.evaluate(t, cands)

    options = RobustOptions(scenarios=4, magnitude="small")
    run = robust.batch_fn(task, Counting(), options, 0, place=lambda v: (case["gamma"], axis.candidate_fields(v)))
    (out,) = run([(case["value"], theta)], 3)
    assert calls == [5]  # K scenarios and the unperturbed scene, one call
    assert out.failed and out.reason == f"in the unperturbed scene: {plain.reason}"
