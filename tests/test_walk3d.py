"""The 3D character: it walks straight under 3D SIMBICON, deterministically, the same in batch and alone."""

import mujoco
import numpy as np
import pytest

from stepstone import gait, simulation
from stepstone.characters import get_character, mjcb
from stepstone.characters import kernel as kn
from stepstone.characters import simbicon3d as s3


@pytest.fixture(scope="module")
def walk60():
    return simulation.walk_flat(character_name="3d", steps=60, record=True)


def test_3d_walks_60_steps_straight_on_flat_ground(walk60):
    """Issue #15's walking bar: steps of at least 0.35 m at 0.7 m/s or more, the heading held
    within 0.05 rad over 60 steps."""
    ep = walk60
    assert ep.status[0] == kn.DONE and ep.steps[0] >= 60
    frames = ep.frames[0]
    assert frames.shape[0] > 30 * 15
    heading = gait.heading_rad(frames[:, 3:7])
    assert np.abs(heading - heading[0]).max() < 0.05
    assert np.abs(frames[:, 1] - frames[0, 1]).max() < 0.3  # lateral drift of the pelvis
    speed = ep.distance_m[0] / ep.end_time_s[0]
    assert 0.7 <= speed < 1.1
    lengths = ep.records[0, 1:60, kn.R_LEN]
    assert 0.35 <= lengths.mean() < 0.5
    assert np.all((lengths > 0.3) & (lengths < 0.5))
    # the pelvis stays upright and at walking height
    assert frames[:, 2].min() > 0.85


def test_3d_stance_foot_keeps_its_footing_on_flat_ground(walk60):
    # the slip record (the stance foot's centre, x and y, from its touch-down to the next):
    # about 1 cm a step, well under the 3 cm at which ICE counts a step as slipped
    slips = walk60.records[0, 1:60, kn.R_SLIP]
    assert slips.max() < 0.02


@pytest.mark.parametrize("name", ["STEPUP", "STEPOVER", "PUSH", "HILL", "ICE"])
def test_3d_tasks_are_continuation_problems(name):
    """theta0 works at gamma0 and fails at the paper's target, on every task."""
    from stepstone.evaluation import BatchedEvaluator, Candidate
    from stepstone.tasks import get_task

    task = get_task(name, "3d")
    ev = BatchedEvaluator(character="3d")
    at0, at_target = ev.evaluate(task, [Candidate(g, tuple(task.theta0()))
                                        for g in (task.gamma0, task.gamma_target)])
    assert not at0.failed, at0.reason
    assert at_target.failed


@pytest.mark.parametrize("name", ["STEPUP", "STEPOVER", "PUSH", "HILL", "ICE"])
def test_every_3d_task_runs_one_model_wherever_it_runs(name):
    """Each 3D task's model (`Task.physics`): STEPUP, STEPOVER, PUSH and HILL step 2 ms with every
    surface's torsional friction 1.5x (issue #15's cheaper model), ICE its character's 1 ms; on
    every one the legs collide with each other. The evaluator's scene, a course of the task and an
    exported controller all run the task's model, and the exported controller's clock ticks at the
    scene's step."""
    from stepstone import course, evaluation, export
    from stepstone.tasks import get_task

    task = get_task(name, "3d")
    physics = task.physics
    step_s = 0.001 if name == "ICE" else 0.002
    assert physics.leg_contacts  # no 3D task lets a leg swing through the other
    course_name = {"STEPUP": "low-staircase", "STEPOVER": None, "PUSH": "light-boxes", "HILL": "changing-slope",
                   "ICE": "ice-patches"}[name]
    models = [evaluation.scene_model(name, "3d", task.gamma0 + task.delta_gamma)]
    if course_name:
        models.append(course.scene_spec(course.named(course_name, "3d"), "3d").compile())
    for model in models:
        assert model.opt.timestep == step_s
        for side in ("r", "l"):
            foot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
            assert model.geom_condim[foot] == (physics.foot_condim or 4)
        # every world surface's torsional friction: mu times the sole's patch, times the factor
        world = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0 and model.geom_friction[g, 0] > 0.05]
        assert world
        for g in world:
            mu, torsion = model.geom_friction[g, :2]
            assert torsion == pytest.approx(gait.TORSION_PATCH_M * mu * (physics.torsion_scale or 1.0))
        # every left-right thigh, shank and foot pair, and the sensor of their push on each other
        pairs = {(model.geom(int(a)).name, model.geom(int(b)).name)
                 for a, b in zip(model.pair_geom1, model.pair_geom2, strict=True)}
        legs = {(f"r_{a}", f"l_{b}") for a in ("thigh", "shank", "foot") for b in ("thigh", "shank", "foot")}
        assert pairs == legs
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, kn.LEGS_SENSOR) >= 0
    doc = export.controller_document(task, task.gamma0, task.theta0())
    assert doc["timestep"] == doc["constants"]["fsm_dt_s"] == step_s
    assert doc["evaluator"]["task_done"], doc["evaluator"]["reason"]
    # the planar character keeps its own 1 ms model, its legs passing each other in one plane
    planar = evaluation.scene_model(name, "planar", get_task(name).gamma0)
    assert planar.opt.timestep == 0.001 and planar.npair == 0


def test_3d_walk_is_bit_identical_run_to_run(walk60):
    again = simulation.walk_flat(character_name="3d", steps=60, record=True)
    assert np.array_equal(again.frames, walk60.frames)
    assert np.array_equal(again.records, walk60.records, equal_nan=True)


def _inputs(n: int, t_max_s: float) -> simulation.EpisodeInputs:
    character = get_character("3d")
    nominal = character.nominal_table()
    rng = np.random.default_rng(3)
    modified = np.repeat(nominal[None], n, 0)
    modified[:, :, s3.F["swing_hip"]] += rng.uniform(-0.1, 0.1, (n, 1))
    modified[:, :, s3.F["cv_lat"]] += rng.uniform(-0.1, 0.1, (n, 1))
    params = kn.open_ended_params(n, t_max_s=t_max_s)
    params[:, kn.P_N_WARM] = 2
    params[:, kn.P_N_TASK] = 6
    params[:, kn.P_N_ACTIVE] = 3
    speed = rng.uniform(0.8, 1.2, n)
    speed[-1] = 1e4  # diverges at once
    return simulation.EpisodeInputs(character=character, models=[gait.flat_model(character)] * n,
                                    nominal=nominal, modified=modified, params=params, speed_scale=speed)


def test_3d_serial_equals_batched_bit_for_bit():
    inputs = _inputs(4, t_max_s=6.0)
    batched = simulation.run_episodes(inputs, chunk_steps=7, nthread=2)
    serial = simulation.run_serial(inputs)
    for field in ("status", "steps", "invoked", "records", "end_time_s", "distance_m"):
        a, b = getattr(batched, field), getattr(serial, field)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), field
    assert batched.sim_steps == serial.sim_steps
    assert batched.status[-1] == kn.DIVERGED
    assert (batched.status[:-1] == kn.DONE).all() and (batched.steps[:-1] == 9).all()  # 2 + 6 + the settling footfall
    # the modifiable table ran for the scored steps: the records differ from row to row
    assert len({tuple(r) for r in batched.records[:-1, 3, :2]}) == 3


def test_one_callback_runs_each_simulation_with_its_own_character():
    """Both characters are found by their own magic; data of neither is left alone."""
    assert get_character("3d").magic == kn.MAGIC_3D != get_character("planar").magic == kn.MAGIC_PLANAR
    character = get_character("planar")
    model = gait.flat_model(character)
    data = mujoco.MjData(model)
    nominal = character.nominal_table()
    ist, xs, rec, summ = kn.controller_arrays(1, stance_x=0.0, swing_x=-0.3)
    params = kn.open_ended_params(1)
    adr = character.layout(model)
    qlast = data.qpos[None].copy()
    data.userdata[:] = character.userdata_rows(model, ist, xs, rec, params, nominal[None].copy(), nominal,
                                               adr, qlast, summ)[0]
    data.userdata[kn.U_MAGIC] = 1.0  # nobody's
    with mjcb.control_callback(kn.callback_address()):
        for _ in range(5):
            mujoco.mj_step(model, data)
    assert not data.ctrl.any() and xs[0, kn.X_LAST_T] == -1.0 and ist[0, kn.I_LIVE_STEPS] == 0


def test_a_planar_and_a_3d_evaluation_run_at_once_in_one_process():
    """Two job threads (or two /motion requests) with different characters: each gets its
    own results, the same as alone."""
    from concurrent.futures import ThreadPoolExecutor

    from stepstone.evaluation import BatchedEvaluator, Candidate
    from stepstone.tasks import get_task

    def cands(task):
        return [Candidate(task.gamma0 + k * task.delta_gamma, tuple(task.theta0())) for k in range(3)]

    tasks = [get_task("STEPUP", "planar"), get_task("HILL", "3d")]
    alone = [BatchedEvaluator(character=t.character).evaluate(t, cands(t)) for t in tasks]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(lambda t: BatchedEvaluator(character=t.character).evaluate(t, cands(t)), tasks))
    for a, b in zip(alone, together, strict=True):
        assert [(r.f, r.failed, r.reason, r.steps) for r in a] == [(r.f, r.failed, r.reason, r.steps) for r in b]
    assert not alone[0][0].failed and not alone[1][0].failed


def test_3d_layout_shares_the_entries_the_simulation_layer_reads():
    character = get_character("3d")
    model = gait.flat_model(character)
    data = mujoco.MjData(model)
    adr = character.layout(model)
    assert adr.dtype == np.int64 and adr.shape == (kn.N_ADR_3D + kn.N_WATCH,)
    data.qpos[adr[1]] = 0.7
    mujoco.mj_forward(model, data)
    assert data.qpos[0] == 0.7 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert data.sensordata[adr[12]] == data.site("r_foot").xpos[0]
    assert data.sensordata[adr[13]] == data.site("l_foot").xpos[0]
    assert character.n_char_qpos == model.nq and character.n_char_qvel == model.nv
    assert s3.FIELDS[:len(kn.FIELDS_PLANAR)] == kn.FIELDS_PLANAR
    assert model.nuserdata == kn.N_USERDATA and (model.dof_armature[6:] == 0.01).all()


def test_3d_walk_and_tasks_from_the_cli(run_cli):
    import json

    out = run_cli("walk", "--character", "3d", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["steps"] >= 60 and report["failed"] is False
    out = run_cli("walk", "--character", "3d", "--task", "stepup", "--gamma", "0.65", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["failed"] is True
    out = run_cli("tasks", "--character", "3d", "--json")
    sizes = {t["name"]: t["n_parameters"] for t in json.loads(out.stdout)}
    assert sizes == {"STEPUP": 40, "STEPOVER": 40, "PUSH": 16, "HILL": 12, "ICE": 32}  # SPEC §2, 3D column
    bad = run_cli("walk", "--character", "robot")
    assert bad.returncode == 2 and "unknown character 'robot'" in bad.stderr and "Traceback" not in bad.stderr
