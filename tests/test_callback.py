"""The controller as MuJoCo's control callback: results independent of how the batch is stepped."""

import copy

import mujoco
import numpy as np
import pytest

from stepstone import evaluation, simulation
from stepstone.characters import kernel as kn
from stepstone.characters import mjcb
from stepstone.evaluation import Candidate
from stepstone.tasks import TASKS


def _inputs(task, n, seed, extra=()):
    rng = np.random.default_rng(seed)
    cands = [Candidate(float(task.gamma0 + task.delta_gamma * rng.uniform(0, 4)),
                       tuple(task.clip(task.theta0() + rng.uniform(-2, 2, len(task.parameters)) * task.window())))
             for _ in range(n)]
    return evaluation.episode_inputs(task, cands + list(extra))


def _assert_same(a, b):
    for field in ("status", "steps", "invoked", "records", "end_time_s", "distance_m"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), field
    assert a.sim_steps == b.sim_steps


@pytest.mark.parametrize("name", ["STEPOVER", "PUSH"])
def test_results_do_not_depend_on_the_chunk_size(name):
    task = TASKS[name]
    wild = Candidate(task.gamma0, tuple(task.theta0()), speed_scale=1e4)  # diverges at once
    inputs = _inputs(task, 6, seed=5, extra=[wild])
    whole = simulation.run_episodes(inputs, chunk_steps=50)
    odd = simulation.run_episodes(inputs, chunk_steps=7, nthread=2)
    _assert_same(whole, odd)
    assert len(set(whole.status)) > 1  # some finish, some fail
    assert whole.status[-1] == kn.DIVERGED
    # what a stopped simulation did after it stopped never counts
    assert whole.sim_steps == int(np.rint(whole.end_time_s / 0.001).sum())


def test_a_simulation_mujoco_resets_is_diverged_in_batch_and_serial(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the warning to MUJOCO_LOG.TXT here
    task = TASKS["HILL"]
    inputs = _inputs(task, 2, seed=1)
    blown = copy.copy(inputs.models[1])
    blown.actuator_gear[:, 0] = 1e15  # qacc beyond mjMAXVAL: MuJoCo resets the data, userdata too
    inputs.models[1] = blown
    batched = simulation.run_episodes(inputs, chunk_steps=20)
    serial = simulation.run_serial(inputs)
    _assert_same(batched, serial)
    assert batched.status[1] == kn.DIVERGED and batched.end_time_s[1] == pytest.approx(0.001)
    assert batched.status[0] != kn.RUNNING and batched.status[0] != kn.DIVERGED


def test_the_callback_is_installed_only_for_a_run_and_ignores_other_models():
    before = mujoco.get_mjcb_control()
    simulation.walk_flat(steps=3)
    assert mujoco.get_mjcb_control() is before

    # a model of the character whose userdata is not linked: the callback leaves it alone
    model = evaluation.scene_model("HILL", "planar", 0.0)
    plain, other = mujoco.MjData(model), mujoco.MjData(model)
    with mjcb.control_callback(kn.callback_address()):
        for _ in range(5):
            mujoco.mj_step(model, other)
    for _ in range(5):
        mujoco.mj_step(model, plain)
    assert np.array_equal(plain.qpos, other.qpos) and not other.ctrl.any()


def test_runs_in_several_python_threads_at_once_keep_their_results():
    from concurrent.futures import ThreadPoolExecutor

    before = mujoco.get_mjcb_control()
    task = TASKS["HILL"]
    inputs = [_inputs(task, 3, seed=s) for s in (2, 3)]
    alone = [simulation.run_episodes(x) for x in inputs]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(simulation.run_episodes, inputs))
    for a, b in zip(alone, together, strict=True):
        _assert_same(a, b)
    assert mujoco.get_mjcb_control() is before


def test_a_run_whose_callback_does_not_run_raises_rather_than_never_ending(monkeypatch):
    import contextlib

    monkeypatch.setattr(simulation.mjcb, "control_callback", lambda address: contextlib.nullcontext())
    inputs = _inputs(TASKS["HILL"], 2, seed=4)
    with pytest.raises(RuntimeError, match="callback did not run"):
        simulation.run_episodes(inputs)
    with pytest.raises(RuntimeError, match="callback did not run"):
        simulation.run_serial(inputs)
