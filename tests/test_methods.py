"""The continuation methods on analytic problems where the right behaviour is known."""

import json

import numpy as np
import pytest
from analytic import problem, valley, wall

from stepstone.errors import InvalidInput
from stepstone.methods import METHODS, get_method
from stepstone.methods.gradient import Hybrid


def _run(name, prob, **kw):
    method = get_method(name)(prob, **kw)
    checkpoints = []
    path = method.run(on_step=lambda m: checkpoints.append(json.loads(json.dumps(m.checkpoint()))))
    return path, checkpoints


def _same_path(a, b):
    return (len(a.points) == len(b.points) and all(p.same_as(q) for p, q in zip(a.points, b.points, strict=True))
            and a.stop_reason == b.stop_reason and a.evaluations == b.evaluations and a.events == b.events)


def test_hybrid_predictor_is_exact_on_a_straight_valley():
    a, b = np.array([0.3, -0.2]), np.array([1.0, -0.5])
    method = Hybrid(problem(valley(a, b)), seed=0, budget=10_000)
    method.state.gamma, method.state.theta, method.state.f = 0.4, list(a + b * 0.4), 0.0
    method.state.prev = (0.1, list(a + b * 0.1))
    for gamma in (0.42, 0.5, 0.8):
        np.testing.assert_allclose(method.predict(gamma), a + b * gamma, rtol=0, atol=1e-12)


def test_hybrid_follows_the_valley_and_takes_large_advances():
    path, _ = _run("HYBRID", problem(valley(), gamma_target=1.0, delta_gamma=0.05), seed=0, budget=5000)
    assert path.stop_reason == "reached target"
    # advances of up to 2 delta_gamma: fewer steps than a fixed delta_gamma would need
    assert len(path.points) - 1 < 1.0 / 0.05
    # once two points lie near the floor, the prediction lands near the floor too
    assert all(p.f < 0.05 for p in path.points[2:])


def test_grad_stops_at_a_failure_wall_that_stoc_crosses():
    grad, _ = _run("GRAD", problem(wall, gamma_target=1.0), seed=0, budget=5000)
    assert grad.stop_reason == "failed"
    assert grad.gamma_reached < 0.45
    assert any(e["kind"] == "gradient failure" for e in grad.events)
    stoc, _ = _run("STOC2", problem(wall, gamma_target=1.0), seed=0, budget=5000)
    assert stoc.stop_reason == "reached target" and stoc.gamma_reached == 1.0
    # every point it kept is feasible: it went around the wall, not through it
    assert all(wall(p.gamma, p.vector(stoc.parameter_names)) is not None for p in stoc.points)


def test_a_larger_c_gamma_advances_faster():
    reached = {}
    for name in ("STOC1", "STOC2", "STOC3"):
        steep = valley(b=(4.0, -2.0))  # theta must move faster than gamma: advancing costs
        path, _ = _run(name, problem(steep, gamma_target=100.0, c0=0.1), seed=3, budget=400)
        reached[name] = path.gamma_reached
    assert reached["STOC1"] < reached["STOC2"] < reached["STOC3"]


@pytest.mark.parametrize("name", list(METHODS))
def test_resume_from_any_checkpoint_equals_an_uninterrupted_run(name):
    prob_fn = wall if name != "GRAD" else valley()
    full, checkpoints = _run(name, problem(prob_fn, gamma_target=0.6), seed=5, budget=1500)
    assert len(checkpoints) >= 3
    for k in (1, len(checkpoints) // 2, len(checkpoints) - 2):
        method = get_method(name).restore(problem(prob_fn, gamma_target=0.6), checkpoints[k])
        resumed = method.run()
        assert _same_path(full, resumed), (name, k)


@pytest.mark.parametrize("name", ["STOC2", "HYBRID", "CMA"])
def test_same_seed_same_path_and_batch_size_does_not_change_it(name):
    paths = [_run(name, problem(wall, gamma_target=0.6), seed=11, budget=800, batch_size=bs)[0]
             for bs in (1, 5, 32)]
    assert all(_same_path(paths[0], p) for p in paths[1:])
    other = _run(name, problem(wall, gamma_target=0.6), seed=12, budget=800)[0]
    if name != "HYBRID":  # HYBRID draws only in its fallback
        assert not _same_path(paths[0], other)


def test_every_simulation_is_counted():
    calls = []

    def counting(gamma, theta):
        calls.append(1)
        return wall(gamma, theta)

    path, _ = _run("GRAD", problem(counting), seed=0, budget=5000)
    assert path.evaluations == path.simulations == len(calls)
    stoc, _ = _run("STOC3", problem(wall), seed=0, budget=300, batch_size=8)
    assert stoc.evaluations <= stoc.simulations
    assert stoc.evaluations <= 300


def test_budget_is_respected_and_reported():
    path, _ = _run("STOC1", problem(valley(), gamma_target=100.0), seed=0, budget=120)
    assert path.stop_reason == "budget spent" and path.evaluations <= 120


def test_path_interpolates_and_rejects_gammas_outside():
    path, _ = _run("HYBRID", problem(valley(), gamma_target=0.5), seed=0, budget=3000)
    g = [p.gamma for p in path.points]
    mid = 0.5 * (g[1] + g[2])
    names = path.parameter_names
    expected = 0.5 * (path.points[1].vector(names) + path.points[2].vector(names))
    np.testing.assert_allclose(path.theta_at(mid), expected)
    np.testing.assert_allclose(path.theta_at(g[-1]), path.points[-1].vector(names))
    with pytest.raises(InvalidInput, match="outside the path"):
        path.theta_at(g[-1] + 0.1)
    with pytest.raises(InvalidInput):
        path.theta_at(-0.01)


def test_path_json_round_trip():
    from stepstone.methods import Path
    path, _ = _run("STOC2", problem(wall, gamma_target=0.4), seed=0, budget=500)
    back = Path.from_json(json.loads(json.dumps(path.to_json())))
    assert _same_path(path, back) and back.parameter_names == path.parameter_names
    with pytest.raises(InvalidInput):
        Path.from_json({"schema": "something else"})


def test_points_carry_kinds():
    path, _ = _run("HYBRID", problem(wall, gamma_target=1.0), seed=0, budget=5000)
    kinds = {p.kind for p in path.points}
    assert path.points[0].kind == "start" and "advance" in kinds
    assert {"start", "advance", "refinement", "stochastic fallback", "gradient failure"} >= kinds


def test_method_names_any_case_and_unknown_rejected():
    assert get_method("hybrid") is get_method("HYBRID")
    with pytest.raises(InvalidInput, match="unknown method"):
        get_method("annealing")
