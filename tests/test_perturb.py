"""The perturbation family (stepstone.perturb) and the per-kind robustness report.

No perturbation runs exactly as before; each kind changes what it says and nothing
else; draws are fixed by their key; the nominal controller survives the small
magnitude of every kind on every planar task; the report spreads its runs over
every kind and both magnitudes; the CLI's bad input is one line."""

import dataclasses
import json
import math
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stepstone import continuation, perturb, simulation
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate, Result, SerialEvaluator, episode_inputs, scene_model
from stepstone.methods import Path as SolutionPath
from stepstone.runspec import InvalidRun, RunOptions, RunSpec
from stepstone.tasks import TASK_NAMES, get_task

ROOT = Path(__file__).resolve().parents[1]


def _same(a: Result, b: Result) -> bool:
    def eq(x, y):
        return (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)) or x == y

    return all(eq(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(Result) if f.name != "measures") \
        and json.dumps(a.measures, sort_keys=True) == json.dumps(b.measures, sort_keys=True)


def _theta0(name, character="planar"):
    task = get_task(name, character)
    return task, tuple(task.theta0())


# --- no perturbation: bit for bit as before

def test_no_perturbation_and_a_null_one_run_bit_for_bit_as_a_plain_candidate():
    task, th = _theta0("STEPUP")
    plain = [Candidate(0.04, th), Candidate(0.02, th, speed_scale=1.05, obstacle_shift_m=-0.01)]
    null = [dataclasses.replace(c, perturbation=perturb.Perturbation("placement", "small")) for c in plain]
    none = [dataclasses.replace(c, perturbation=None) for c in plain]
    ev = BatchedEvaluator()
    want = ev.evaluate(task, plain)
    for got in (ev.evaluate(task, null), ev.evaluate(task, none), SerialEvaluator().evaluate(task, null)):
        assert all(_same(a, b) for a, b in zip(want, got, strict=True))
    # the null perturbation shares the unperturbed compiled model
    assert episode_inputs(task, null).models[0] is scene_model("STEPUP", "planar", 0.04, 0.0)


def test_perturbed_neighbours_leave_a_plain_candidate_alone():
    """In one batch with pushes, heavier segments and slippery floors, and after them in the same
    cached batch, a plain candidate's result is what it is alone (no push leaks)."""
    task, th = _theta0("HILL")
    others = [Candidate(2.0, th, perturbation=perturb.draw(task, k, "large", replicate=i))
              for i, k in enumerate(("push", "push", "mass", "friction", "push"))]
    plain = Candidate(2.0, th)
    ev = BatchedEvaluator()
    alone = ev.evaluate(task, [plain])[0]
    mixed = ev.evaluate(task, [*others[:2], plain, *others[2:]])
    assert _same(mixed[2], alone)
    after = ev.evaluate(task, [plain] * 6)  # the batch of six that just ran pushes
    assert all(_same(r, alone) for r in after)


# --- each kind changes what it says

def _model_arrays(model) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray):
            out[name] = value
    return out


def _differing(a, b) -> set[str]:
    x, y = _model_arrays(a), _model_arrays(b)
    assert x.keys() == y.keys()
    return {k for k in x if x[k].shape != y[k].shape or not np.array_equal(x[k], y[k], equal_nan=True)}


@pytest.mark.parametrize("character", ["planar", "3d"])
def test_friction_changes_only_the_scenes_friction(character):
    for name in ("ICE", "PUSH"):
        task, th = _theta0(name, character)
        p = perturb.Perturbation("friction", "large", friction_scale=0.9)
        base = scene_model(name, character, task.gamma0, 0.0)
        model = episode_inputs(task, [Candidate(task.gamma0, th, perturbation=p)]).models[0]
        assert _differing(base, model) == {"geom_friction"}
        mine = np.isin(base.geom_bodyid, [mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, b)
                                          for b in perturb.character_bodies(character)])
        assert np.array_equal(model.geom_friction[mine], base.geom_friction[mine])
        np.testing.assert_allclose(model.geom_friction[~mine, :2], 0.9 * base.geom_friction[~mine, :2], rtol=1e-15)
        assert np.array_equal(model.geom_friction[:, 2], base.geom_friction[:, 2])
    task, th = _theta0("ICE", character)
    ice = episode_inputs(task, [Candidate(0.2, th, perturbation=p)]).models[0]
    geom = mujoco.mj_name2id(ice, mujoco.mjtObj.mjOBJ_GEOM, "ice")
    assert ice.geom_friction[geom, 0] == pytest.approx(0.9 * 0.2)  # ICE's gamma is scaled too


@pytest.mark.parametrize("character", ["planar", "3d"])
def test_mass_changes_only_the_segments_masses_and_what_follows_from_them(character):
    task, th = _theta0("STEPUP", character)
    p = perturb.draw(task, "mass", "large", seed=3)
    base = scene_model("STEPUP", character, 0.0, 0.0)
    model = episode_inputs(task, [Candidate(0.0, th, perturbation=p)]).models[0]
    # mass, inertia and the quantities MuJoCo derives from them; no geometry, no friction, no joints
    derived = {"body_mass", "body_inertia", "body_subtreemass", "body_invweight0", "dof_invweight0",
               "actuator_acc0", "tendon_invweight0", "dof_M0", "dof_length", "flex_vertmass",
               "light_poscom0", "cam_poscom0",  # the subtree's centre of mass they track
               "body_ipos", "body_iquat", "bvh_aabb"}  # a two-geom body's centre, in its last bits
    differing = _differing(base, model)
    assert {"body_mass", "body_inertia"} <= differing <= derived, differing - derived
    for name in ("body_ipos", "bvh_aabb"):
        np.testing.assert_allclose(getattr(model, name), getattr(base, name), rtol=0, atol=1e-12)
    for seg, scale in p.mass_scales:
        b = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, seg)
        assert model.body_mass[b] == pytest.approx(scale * base.body_mass[b], rel=1e-12)
        np.testing.assert_allclose(model.body_inertia[b], scale * base.body_inertia[b], rtol=1e-9)
    assert 0.05 <= min(abs(s - 1) for _, s in p.mass_scales) and max(abs(s - 1) for _, s in p.mass_scales) <= 0.10
    with pytest.raises(InvalidInput, match="not segments"):
        perturb.apply_to_spec(mujoco.MjSpec(), character, 1.0, (("wing", 1.1),))


def _run(task, cand, *, record=False):
    return simulation.run_episodes(episode_inputs(task, [cand]), record=record)


@pytest.mark.parametrize("character", ["planar", "3d"])
def test_a_push_moves_the_root_after_its_footfall_and_not_before(character):
    task, th = _theta0("HILL", character)
    gamma = task.gamma0
    plain = _run(task, Candidate(gamma, th), record=True)
    footfall = 2
    push = perturb.Perturbation("push", "large", push_footfall=footfall, push_force_n=80.0, push_s=0.2)
    pushed = _run(task, Candidate(gamma, th, perturbation=push), record=True)
    k = int(plain.invoked[0]) + footfall
    t0 = plain.records[0, k, kn.R_TIME]
    assert pushed.records[0, k, kn.R_TIME] == t0  # the same run up to that landing
    assert np.array_equal(pushed.records[0, :k + 1], plain.records[0, :k + 1], equal_nan=True)
    n = min(plain.frames.shape[1], pushed.frames.shape[1])  # a pushed run may end sooner
    t, a, b = plain.frame_times_s[:n], plain.frames[0, :n], pushed.frames[0, :n]
    model = episode_inputs(task, [Candidate(gamma, th)]).models[0]
    root = int(get_character(character).layout(model)[kn.A_ROOT_X])
    before = t <= t0
    assert before.sum() > 30 and np.array_equal(b[before], a[before])
    # forwards: the root ahead and faster over the push, by about the impulse over the mass
    during = (t > t0 + 0.1) & (t < t0 + 0.2)
    v_plain, v_pushed = np.gradient(a[:, root], t), np.gradient(b[:, root], t)
    assert (b[during, root] > a[during, root]).all()
    gain = v_pushed[(t > t0 + 0.2) & (t < t0 + 0.25)].mean() - v_plain[(t > t0 + 0.2) & (t < t0 + 0.25)].mean()
    assert 0.05 < gain < 0.5  # 16 N s on 70 kg is 0.23 m/s, less what the stance foot takes
    # a run that pushes for longer than it lasts leaves no force behind when it stops
    endless = perturb.Perturbation("push", "large", push_footfall=0, push_force_n=60.0, push_s=1e6)
    episodes = _run(task, Candidate(gamma, th, perturbation=endless))
    assert episodes.status[0] != kn.RUNNING
    batch = next(b for key, b in simulation._BATCHES.items()
                 if key[0] == model.nq and key[7] == 1 and key[9] == threading.get_ident())
    assert not batch.bind("qfrc_applied").any()


def test_placement_and_speed_are_the_candidates_own_shift_and_speed():
    task, th = _theta0("STEPOVER")
    ev = BatchedEvaluator()
    own = ev.evaluate(task, [Candidate(0.1, th, speed_scale=0.97, obstacle_shift_m=0.015)])[0]
    drawn = ev.evaluate(task, [Candidate(0.1, th, speed_scale=0.97, perturbation=perturb.Perturbation(
        "placement", "small", obstacle_shift_m=0.015))])[0]
    assert _same(own, drawn)
    drawn = ev.evaluate(task, [Candidate(0.1, th, obstacle_shift_m=0.015, perturbation=perturb.Perturbation(
        "speed", "small", speed_scale=0.97))])[0]
    assert _same(own, drawn)


@pytest.mark.parametrize("kind", perturb.KINDS)
def test_every_kind_changes_the_run(kind):
    task, th = _theta0("STEPUP")
    ev = BatchedEvaluator()
    plain = ev.evaluate(task, [Candidate(0.1, th)])[0]
    got = ev.evaluate(task, [Candidate(0.1, th, perturbation=perturb.draw(task, kind, "large", seed=5))])[0]
    assert (got.failed, got.f, got.sim_time_s, got.step_lengths_m) != (plain.failed, plain.f, plain.sim_time_s,
                                                                      plain.step_lengths_m)


# --- draws

def test_draws_are_fixed_by_their_key_and_independent_of_the_others():
    task = get_task("PUSH")
    a = perturb.scenarios(task, 40, seed=7)
    assert a == perturb.scenarios(task, 40, seed=7)
    assert perturb.scenarios(task, 20, seed=7) == a[:20]  # a longer list only adds scenarios
    assert a != perturb.scenarios(task, 40, seed=8) and a != perturb.scenarios(task, 40, seed=7, stream=1)
    assert a[13] == perturb.draw(task, *perturb.CELLS[3], seed=7, replicate=1)
    rng = np.random.default_rng(0)
    rng.random(5)  # global and other generators' state plays no part
    np.random.seed(123)
    assert perturb.scenarios(task, 40, seed=7) == a
    for p in a:
        band = perturb.FAMILY[p.kind][p.magnitude]
        size = {"placement": abs(p.obstacle_shift_m), "speed": abs(p.speed_scale - 1),
                "push": abs(p.push_force_n), "friction": abs(p.friction_scale - 1),
                "mass": None}[p.kind]
        sizes = [abs(s - 1) for _, s in p.mass_scales] if p.kind == "mass" else [size]
        assert all(band.lo <= s <= band.hi for s in sizes), p
        if p.kind == "push":
            assert 0 <= p.push_footfall < perturb.PUSH_FOOTFALLS and p.push_s == perturb.PUSH_S[p.magnitude]


def test_results_do_not_depend_on_the_batch_order():
    task, th = _theta0("ICE")
    cands = [Candidate(0.15, th, perturbation=p) for p in perturb.scenarios(task, 10, seed=2)]
    ev = BatchedEvaluator(max_batch=4)
    forward = ev.evaluate(task, cands)
    backward = BatchedEvaluator(max_batch=3).evaluate(task, cands[::-1])[::-1]
    assert all(_same(a, b) for a, b in zip(forward, backward, strict=True))


def test_a_perturbation_refuses_nonsense():
    with pytest.raises(InvalidInput, match="unknown perturbation kind"):
        perturb.Perturbation("wind", "small")
    with pytest.raises(InvalidInput, match="unknown magnitude"):
        perturb.draw(get_task("HILL"), "push", "huge")
    with pytest.raises(InvalidInput, match="positive"):
        perturb.Perturbation("friction", "small", friction_scale=0.0)
    with pytest.raises(InvalidInput, match="finite"):
        perturb.Perturbation("placement", "small", obstacle_shift_m=math.nan)
    with pytest.raises(InvalidInput, match="a push needs"):
        perturb.Perturbation("push", "small", push_force_n=30.0)


# --- the nominal controller survives the small magnitude

@pytest.mark.parametrize("name", TASK_NAMES)
def test_theta0_at_gamma0_survives_every_small_perturbation_on_every_planar_task(name):
    task, th = _theta0(name)
    small = [(k, m) for k, m in perturb.CELLS if m == "small"]
    scenarios = [perturb.draw(task, k, m, seed=11, replicate=r) for k, m in small for r in range(3)]
    results = BatchedEvaluator().evaluate(task, [Candidate(task.gamma0, th, perturbation=p) for p in scenarios])
    failed = [(p.public(), r.reason) for p, r in zip(scenarios, results, strict=True) if r.failed]
    assert not failed


# --- the report

class _Stub:
    """Fails every push and every large friction change; counts what it was asked."""

    def __init__(self):
        self.calls = []

    def evaluate(self, task, candidates):
        self.calls.append(list(candidates))
        out = []
        for c in candidates:
            p = c.perturbation
            bad = p is not None and (p.kind == "push" or (p.kind, p.magnitude) == ("friction", "large"))
            out.append(Result(f=math.nan if bad else 0.1, terms={}, failed=bad,
                              reason=f"fell (at {c.gamma:g})" if bad else None, steps=9, sim_time_s=5.0,
                              distance_m=4.0, step_lengths_m=()))
        return out


def test_the_report_spreads_its_runs_over_every_kind_and_both_magnitudes_in_one_batch():
    task, th = _theta0("HILL")
    stub = _Stub()
    report = continuation.robustness_report(task, stub, 4.0, th, runs=40, seed=1)
    assert len(stub.calls) == 1 and len(stub.calls[0]) == 40 >= continuation.REPORT_MIN_RUNS
    assert report["runs"] == 40 and report["survived"] == 40 - 8 - 4 and report["share"] == 28 / 40
    for kind in perturb.KINDS:
        for m in perturb.MAGNITUDES:
            assert report["by_kind"][kind][m]["runs"] == 4
    assert report["by_kind"]["push"]["small"]["share"] == 0.0 and report["by_kind"]["friction"]["small"]["share"] == 1
    assert report["by_kind"]["friction"]["both"] == {"runs": 8, "survived": 4, "share": 0.5, "reasons": {"fell": 4}}
    assert report["by_magnitude"]["large"]["survived"] == 20 - 8
    assert report["reasons"] == {"fell": 12} and len(report["failed"]) == 12
    assert report["failed"][0]["reason"] == "fell (at 4)" and report["failed"][0]["kind"] == "push"
    assert set(report["family"]["kinds"]) == set(perturb.KINDS)
    json.dumps(report)  # plain JSON
    with pytest.raises(InvalidInput, match="at least 32"):
        continuation.robustness_report(task, stub, 4.0, th, runs=31)


def test_family_robustness_checks_every_midpoint_in_one_batch():
    doc = json.loads((ROOT / "docs/reproduction/paths/hill-hybrid-seed0.json").read_text())
    path = SolutionPath.from_json(doc)
    task = get_task("HILL")
    stub = _Stub()
    report = continuation.family_robustness(path, task, stub, runs_per_point=3, seed=0)
    gammas = [p.gamma for p in path.points]
    mids = [0.5 * (a + b) for a, b in zip(gammas, gammas[1:], strict=False) if a != b]
    assert len(stub.calls) == 1 and [c.gamma for c in stub.calls[0]] == [g for g in mids for _ in range(3)]
    assert report["midpoints"] == len(mids) and report["runs"] == 3 * len(mids)
    assert [p["gamma"] for p in report["points"]] == mids and all(p["runs"] == 3 for p in report["points"])
    counts = [report["by_kind"][k][m]["runs"] for k, m in perturb.CELLS]
    assert max(counts) - min(counts) <= 1  # spread evenly over the whole path
    assert stub.calls[0][0].theta == tuple(path.theta_at(mids[0]))
    empty = SolutionPath.from_json({**doc, "points": doc["points"][:1]})
    assert continuation.family_robustness(empty, task, _Stub(), runs_per_point=3)["runs"] == 0


def test_the_final_report_adds_the_robustness_report_only_when_asked():
    doc = json.loads((ROOT / "docs/reproduction/paths/hill-hybrid-seed0.json").read_text())
    path = SolutionPath.from_json(doc)
    spec = RunSpec.from_path_document(doc)
    assert spec.options.robustness_report_runs == 0  # a stored path's options: none
    assert "robustness_report" not in continuation.final_report(path, spec.replace(
        options={**spec.options.model_dump(), "robustness_runs": 0}), _Stub())
    asked = spec.replace(options={**spec.options.model_dump(), "robustness_runs": 0, "robustness_report_runs": 32})
    report = continuation.final_report(path, asked, _Stub())["robustness_report"]
    assert report["runs"] == 32 and report["gamma"] == path.gamma_reached
    with pytest.raises(InvalidRun, match="at least 32"):
        RunSpec.build(task="HILL", method="GRAD", options={"robustness_report_runs": 8}).check()
    assert RunOptions.from_stored({"robustness_report_runs": 40}).robustness_report_runs == 40


# --- the command line

def test_stepstone_robustness_prints_survival_per_kind_and_magnitude(run_cli):
    res = run_cli("robustness", "--task", "hill", "--runs", "32", "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["task"] == "HILL" and report["runs"] == 32 and report["gamma"] == 0.0
    assert set(report["by_kind"]) == set(perturb.KINDS)
    res = run_cli("robustness", "--task", "hill", "--runs", "32", "--quiet")
    assert res.returncode == 0 and "survived" in res.stdout
    for kind in perturb.KINDS:
        assert kind in res.stdout


def test_stepstone_robustness_family_checks_each_midpoint_of_a_stored_path(run_cli):
    doc = json.loads((ROOT / "docs/reproduction/paths/hill-hybrid-seed0.json").read_text())
    gammas = [p["gamma"] for p in doc["points"]]
    res = run_cli("robustness", "--task", "HILL", "--params", "docs/reproduction/paths/hill-hybrid-seed0.json",
                  "--family", "--runs", "1", "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["midpoints"] == sum(a != b for a, b in zip(gammas, gammas[1:], strict=False)) == report["runs"]
    assert 0 <= report["survived"] <= report["runs"] and set(report["by_kind"]) == set(perturb.KINDS)


@pytest.mark.parametrize(("args", "needle"), [
    (("--task", "HILL", "--runs", "8"), "--runs must be at least 32"),
    (("--task", "HILL", "--runs", "0"), "must be at least 1"),
    (("--task", "HILL", "--family"), "--family needs --params PATH.json"),
    (("--task", "NOPE"), "unknown task 'NOPE'"),
    (("--task", "HILL", "--params", "docs/reproduction/paths/hill-hybrid-seed0.json", "--family", "--at-gamma", "3"),
     "leave out --at-gamma"),
    (("--task", "ICE", "--params", "docs/reproduction/paths/hill-hybrid-seed0.json"), "is a HILL path, not ICE"),
    (("--task", "ICE", "--params", "docs/reproduction/paths/hill-hybrid-seed0.json", "--family"),
     "is a HILL path, not ICE"),
    (("--task", "HILL", "--at-gamma", "99"), "gamma"),
])
def test_stepstone_robustness_bad_input_is_one_line(run_cli, args, needle):
    res = run_cli("robustness", *args)
    assert res.returncode == 2 and needle in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
