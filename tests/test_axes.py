"""Every task's further axes (multidimensional continuation): each is a real change of the scene,
θ0 does the task where the task's own continuation runs (value0), and ICE's backpack is a load on
the torso that weighs what it says and touches nothing."""

import mujoco
import pytest

from stepstone import evaluation
from stepstone.evaluation import BatchedEvaluator, Candidate, SerialEvaluator
from stepstone.tasks import TASK_NAMES, get_task

AXES = [(name, a.name) for name in TASK_NAMES for a in get_task(name, "planar").axes]


def test_the_tasks_declare_the_issues_axes():
    assert set(AXES) >= {("STEPUP", "edge"), ("HILL", "friction"), ("ICE", "backpack"), ("PUSH", "friction")}


@pytest.mark.parametrize(("task_name", "axis_name"), AXES)
def test_theta0_does_the_task_at_gamma0_and_value0(task_name, axis_name):
    task = get_task(task_name, "planar")
    axis = task.axis(axis_name)
    (r,) = BatchedEvaluator(character="planar").evaluate(
        task, [Candidate(task.gamma0, tuple(task.theta0()), **axis.candidate_fields(axis.value0))])
    assert not r.failed, r.reason


def test_the_backpack_weighs_its_kg_on_the_torso_and_touches_nothing():
    for kg in (0.0, 7.5):
        model = evaluation.scene_model("ICE", "planar", 0.18, 0.0, 1.0, (), kg)
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        bare = evaluation.scene_model("ICE", "planar", 0.18)
        assert model.body_subtreemass[0] == pytest.approx(bare.body_subtreemass[0] + kg)
        assert model.body_mass[torso] == pytest.approx(bare.body_mass[torso] + kg)
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, evaluation.BACKPACK)
        assert (g >= 0) == (kg > 0)
        if g >= 0:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
            assert model.geom_bodyid[g] == torso and model.geom_pos[g][0] < 0  # on the back


def test_with_and_without_a_backpack_in_one_batch_each_runs_as_alone():
    """A backpack adds a geom, so those models cannot step in one MuJoCo batch with bare ones: the
    evaluator groups them, and every result is what a one-by-one run gives; the load matters."""
    task = get_task("ICE", "planar")
    axis = task.axis("backpack")
    theta = tuple(task.theta0())
    cands = [Candidate(task.gamma0, theta, **axis.candidate_fields(v)) for v in (0.0, 10.0, 0.0, 20.0, 5.0)]
    batched = BatchedEvaluator(character="planar", max_batch=2).evaluate(task, cands)
    serial = SerialEvaluator(character="planar").evaluate(task, cands)
    assert [(r.failed, r.reason, r.f if not r.failed else None) for r in batched] == [
        (r.failed, r.reason, r.f if not r.failed else None) for r in serial]
    assert batched[0] == batched[2] and not batched[0].failed
    assert any(r.failed for r in batched[1::2]), "20 or 10 kg on the back should upset θ0 on this ice"
