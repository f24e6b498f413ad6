"""Task completion: what the old success test let through now fails, with the reason a user
would give; the nominal walk and controllers that really do the task pass."""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stepstone import completion, evaluation, gait, simulation
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.methods.path import Path as SolutionPath
from stepstone.tasks import TASK_NAMES, get_task

DATA = Path(__file__).parent / "data"
EXPLOITS = json.loads((DATA / "old_success_test_exploits.json").read_text())
HONEST = json.loads((DATA / "honest_controllers.json").read_text())


def _run(entry, extra=0):
    task = get_task(entry["task"], entry["character"])
    theta = tuple(entry["theta"][n] for n in task.parameter_names)
    ev = BatchedEvaluator(character=entry["character"])
    return ev.evaluate(task, [Candidate(entry["gamma"], theta, extra_footfalls=extra)])[0]


@pytest.mark.parametrize(("name", "reason"), [
    ("stepup_hybrid_final", "thigh pressed on the scene"),  # stepped in place, thigh braced on the riser
    ("stepup3d_stoc3_seed1_final", "thigh pressed on the scene"),
    ("stepover_stoc2_final", "footfall on the sill"),  # used the sill as a stepping stone
    ("hill_stoc3_final", "did not climb"),  # walked backwards off the foot of the hill
    ("push_hybrid_final", "thigh pressed on the scene"),  # its thigh pushed the box
])
def test_controllers_the_old_success_test_passed_now_fail_with_the_reason(name, reason):
    r = _run(EXPLOITS[name])
    assert r.failed and reason in r.reason, r.reason
    assert np.isnan(r.f) and r.terms == {}


@pytest.mark.parametrize("character", ["planar", "3d"])
@pytest.mark.parametrize("name", TASK_NAMES)
def test_theta0_at_gamma0_completes_every_task_and_walks_on(name, character):
    task = get_task(name, character)
    r = BatchedEvaluator(character=character).evaluate(
        task, [Candidate(task.gamma0, tuple(task.theta0()), extra_footfalls=20)])[0]
    assert not r.failed, r.reason
    assert r.walked_on == 20
    assert r.measures["max_penetration_m"] <= completion.MAX_PENETRATION_M
    assert r.measures["nonfoot_impulse_ns"] == 0.0


@pytest.mark.parametrize("name", TASK_NAMES)
def test_controllers_that_do_the_task_pass_and_walk_on(name):
    entry = HONEST[name]
    r = _run(entry, extra=20)
    assert not r.failed, r.reason
    assert r.walked_on == 20
    task = get_task(name)
    assert task.advance(entry["gamma"]) > 0.5 * task.advance(task.gamma_target)  # far from the easy start


def test_a_joint_stop_carrying_more_than_the_limit_fails_the_run():
    """The waist asked for 2 rad, past its 1 rad stop: the motor saturates at its 150 N·m
    limit and the stop adds to it; motor + stop is over the limit, so the run fails and
    says which joint. Without the stop the same saturated motor is within its limit."""
    character = get_character("planar")
    nominal = character.nominal_table()
    table = nominal.copy()
    table[:, character.field_index["waist"]] = 2.0

    def run(model):
        params = kn.open_ended_params(1, t_max_s=5.0)
        params[0, kn.P_N_WARM] = 1
        params[0, kn.P_N_TASK] = 6
        params[0, kn.P_N_ACTIVE] = 6
        inputs = simulation.EpisodeInputs(character=character, models=[model], nominal=nominal,
                                          modified=table[None].copy(), params=params, speed_scale=np.ones(1))
        return simulation.run_episodes(inputs)

    model = gait.flat_model(character)
    stopped = run(model)
    joints = kn.load_joints(model)
    assert stopped.status[0] == kn.OVERLOADED and joints[stopped.fail_what[0]] == "waist"
    assert stopped.summary[0, kn.S_STOP_PEAK + joints.index("waist")] > 0.0
    reason = completion._status_reason(kn.OVERLOADED, int(stopped.fail_what[0]), stopped.summary[0], joints,
                                       [150.0] * len(joints))
    assert reason.startswith("the waist and its stop carried") and "over the joint's 150 N·m limit" in reason

    free = gait.flat_model(character)
    free.jnt_limited[mujoco.mj_name2id(free, mujoco.mjtObj.mjOBJ_JOINT, "waist")] = 0
    unstopped = run(free)
    assert unstopped.status[0] != kn.OVERLOADED or joints[unstopped.fail_what[0]] != "waist"
    assert unstopped.summary[0, kn.S_LOAD_PEAK + joints.index("waist")] <= 150.0 + 1e-9


def _records(xs, zs=None):
    """Step records of footfalls landing at xs (one every 0.4 s), the first scored at index 1."""
    rec = kn.empty_records(1)[0]
    zs = zs if zs is not None else [0.031] * len(xs)
    for i, (x, z) in enumerate(zip(xs, zs, strict=True)):
        rec[i, kn.R_LAND_X], rec[i, kn.R_LAND_Z], rec[i, kn.R_TIME] = x, z, 0.4 * (i + 1)
        rec[i, kn.R_H_EDGE] = 0.3
    return rec


def _check(goal, scene, rec, n):
    """The window: footfalls 1..n-1; footfall n settles it (one stride on)."""
    rec[n] = rec[n - 1]
    rec[n, kn.R_LAND_X] += 0.44
    rec[n, kn.R_TIME] += 0.4
    return completion.check(goal, scene, status=kn.DONE, rec=rec, k0=1, steps=n + 1, window_end=n, fail_t=9.0,
                            fail_what=-1, summary=np.zeros(kn.N_SUMMARY), joints=[], prop_travel_m=0.0, n_extra=0)


_SCENE = completion.Scene(region_x=-np.inf, left_start_x=-0.43, nominal_stride_m=0.88, nominal_speed_m_s=1.2,
                          flat_land_z_m=0.031)


def test_stepping_in_place_and_walking_backwards_fail():
    goal = completion.Goal(n_region=4)
    walking = _records([0.44, 0.88, 1.32, 1.76, 2.2, 2.64])
    assert _check(goal, _SCENE, walking, 6).passed
    in_place = _records([0.44, 0.88, 0.9, 0.95, 1.0, 1.05])
    c = _check(goal, _SCENE, in_place, 6)
    assert not c.passed and c.reason.startswith("stepped in place (footfall 2: a stride of 0.07 m)")
    back = _records([0.44, 0.88, 0.3, 0.2, 0.1, 0.0])
    assert _check(goal, _SCENE, back, 6).reason.startswith("stepped backwards")


def test_a_step_landing_short_of_the_step_top_is_not_on_it():
    goal = completion.Goal(region="onto the step", enter_by=1, n_region=3, on_top=True, heel_margin_m=0.055)
    scene = completion.Scene(region_x=0.65, gamma=0.3, left_start_x=-0.43, nominal_stride_m=0.88,
                             nominal_speed_m_s=1.2, flat_land_z_m=0.031)
    up = _records([0.44, 0.9, 1.3, 1.7, 2.1], [0.031, 0.331, 0.331, 0.331, 0.331])
    assert _check(goal, scene, up, 5).passed
    # past the edge in x but at floor height: it stands in front of the riser (a foot under it)
    under = _records([0.44, 0.9, 1.3, 1.7, 2.1], [0.031] * 5)
    assert _check(goal, scene, under, 5).reason == "did not get onto the step"


def test_a_path1_file_is_refused_not_rescored():
    doc = {"schema": "stepstone.path/1", "task": "HILL", "method": "STOC2", "parameters": [], "theta0": {},
           "points": [], "evaluations": 0}
    with pytest.raises(InvalidInput, match="stepstone.path/1 file.*run the job again"):
        SolutionPath.from_json(doc)


def test_inspect_reports_the_checks_joints_contacts_and_footfalls():
    entry = EXPLOITS["stepup_hybrid_final"]
    task = get_task(entry["task"])
    report = evaluation.inspect(task, entry["gamma"], [entry["theta"][n] for n in task.parameter_names])
    assert not report["done"] and "thigh" in report["reason"]
    assert report["contact_impulse_ns"]["r_thigh"] > task.max_body_impulse_ns
    assert {j["joint"] for j in report["joints"]} >= {"waist", "r_hip", "l_knee"}
    assert all(j["limit_nm"] > 0 for j in report["joints"])
    assert report["footfalls"] and report["max_penetration_m"] > 0
    assert report["planted_foot_turn_deg"] is None  # a planar foot cannot turn


def test_inspect_says_how_far_a_3d_planted_foot_turned():
    """inspect says how far each planted foot turned about the vertical per stance. On the 3D
    tasks' model (2 ms steps, torsional friction 1.5x, docs/measurements.md#planted-feet) a planted
    foot holds as on the character's own model: the nominal walk's feet turn a few degrees, and
    the stored STEPOVER STOC2 final, whose predecessor on the earlier model spun a stance foot
    158°, keeps its feet within a few degrees per stance and never turns one by a quarter turn."""
    import json
    from pathlib import Path

    doc = json.loads((Path(__file__).resolve().parents[1] / "docs/reproduction/3d/paths/stepover-stoc2-seed0.json")
                     .read_text())
    task = get_task("STEPOVER", "3d")
    final = doc["points"][-1]
    report = evaluation.inspect(task, final["gamma"], [final["theta"][n] for n in task.parameter_names])
    turn = report["planted_foot_turn_deg"]
    assert report["done"] and turn["stances"] >= 20 and turn["median"] < 5 and turn["max"] < 45
    nominal = evaluation.inspect(task, task.gamma0, task.theta0())["planted_foot_turn_deg"]
    assert nominal["stances"] >= 20 and nominal["max"] < 10


def test_a_leg_swung_through_the_other_is_seen_and_where_the_legs_collide_it_cannot_be():
    """The 3D character's geoms collide with the world only; on such a model the stored 3D
    STEPOVER STOC3 final did the task by swinging its left thigh through the right one
    (docs/measurements.md#crossing-legs). inspect shows it: the legs' least distance is far below
    zero, for a run of frames. On the model whose legs collide (`tasks.base.LIGHT`, nine left-right
    contact pairs) the same controller cannot pass one leg through the other: the legs stay
    outside each other, push on each other, and the run fails naming the other leg."""
    from stepstone import simulation
    from stepstone.tasks.base import LIGHT, Physics

    entry = EXPLOITS["stepover3d_stoc3_crossing_legs"]
    task = get_task(entry["task"], entry["character"])
    cand = Candidate(entry["gamma"], tuple(entry["theta"][n] for n in task.parameter_names), extra_footfalls=20)

    def inspect_on(physics):
        inputs = evaluation.episode_inputs(task, [cand], physics=physics)
        return evaluation.inspect_episode(task, cand, simulation.run_episodes(inputs, record=True),
                                          model=inputs.models[0])

    ghost = inspect_on(Physics(**entry["physics"]))
    assert ghost["done"], ghost["reason"]
    assert ghost["legs_apart_m"]["least"] < -0.05 and ghost["legs_apart_m"]["overlapping_frames"] >= 5
    assert ghost["checks"]["legs_impulse_ns"] == 0.0  # legs that do not collide never push on each other

    solid = inspect_on(LIGHT["3d"])
    assert solid["legs_apart_m"]["overlapping_frames"] == 0
    assert solid["legs_apart_m"]["least"] > -completion.MAX_PENETRATION_M
    assert solid["checks"]["legs_impulse_ns"] > 0
    assert not solid["done"] and "the other leg" in solid["reason"], solid["reason"]


def test_a_foot_standing_on_the_other_foot_is_bracing():
    """The stored 3D ICE STOC2 final (µ 0.163) did the task on the colliding legs while its left
    foot came down on the right one again and again (docs/measurements.md#foot-on-foot): the feet
    never passed through each other, but one stood on the other, held up by a body that is not the
    ground. It is counted like any non-foot contact: past the task's bound the run fails, naming it,
    and inspect lists it among the contacts. The nominal walk never puts a foot on the other."""
    task = get_task("ICE", "3d")
    entry = EXPLOITS["ice3d_stoc2_foot_on_foot"]
    report = evaluation.inspect(task, entry["gamma"], [entry["theta"][n] for n in task.parameter_names])
    assert not report["done"] and "a foot stood on the other foot" in report["reason"], report["reason"]
    feet = report["contact_impulse_ns"]["foot_on_foot"]
    assert feet > task.max_body_impulse_ns
    assert report["checks"]["feet_impulse_ns"] == feet <= report["checks"]["legs_impulse_ns"]
    assert report["legs_apart_m"]["overlapping_frames"] == 0  # solid legs: on, not through

    nominal = evaluation.inspect(task, task.gamma0, task.theta0())
    assert nominal["done"] and nominal["checks"]["feet_impulse_ns"] == 0.0


def test_inspect_reports_no_legs_distance_for_the_planar_walker():
    task = get_task("STEPUP")
    assert evaluation.inspect(task, task.gamma0, task.theta0())["legs_apart_m"] is None
