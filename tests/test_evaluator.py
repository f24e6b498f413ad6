"""The evaluator: batched equals serial, order kept, batch-independent, failures contained."""

import math

import pytest
from candidates import near_theta0

from stepstone.evaluation import BatchedEvaluator, Candidate, SerialEvaluator
from stepstone.tasks import TASKS


def _same(a, b):
    return (a.failed == b.failed and a.reason == b.reason and a.terms == b.terms
            and (a.f == b.f or (math.isnan(a.f) and math.isnan(b.f)))
            and a.step_lengths_m == b.step_lengths_m)


@pytest.mark.parametrize("name", list(TASKS))
def test_serial_equals_batched_bit_for_bit(name):
    task = TASKS[name]
    cands = near_theta0(task, 5, seed=7)
    batched = BatchedEvaluator().evaluate(task, cands)
    serial = SerialEvaluator().evaluate(task, cands)
    assert all(_same(a, b) for a, b in zip(batched, serial, strict=True))


def test_result_does_not_depend_on_batch_or_threads():
    task = TASKS["STEPOVER"]
    cands = near_theta0(task, 7, seed=3)
    whole = BatchedEvaluator(max_batch=64).evaluate(task, cands)
    pieces = BatchedEvaluator(max_batch=3, nthread=2).evaluate(task, cands[::-1])[::-1]
    assert all(_same(a, b) for a, b in zip(whole, pieces, strict=True))
    assert len({r.f for r in whole if not r.failed}) > 1  # the candidates really differ


def test_a_simulation_that_blows_up_is_a_failed_evaluation():
    task = TASKS["HILL"]
    good = Candidate(0.0, tuple(task.theta0()))
    wild = Candidate(0.0, tuple(task.theta0()), speed_scale=1e4)
    res = BatchedEvaluator().evaluate(task, [good, wild, good])
    assert not res[0].failed and not res[2].failed and res[0].f == res[2].f
    assert res[1].failed and res[1].reason == "simulation diverged"
