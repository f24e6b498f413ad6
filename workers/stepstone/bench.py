"""The evaluator benchmark: evaluations per second per core for each task, the
ratio to the physics floor, and the speed-up over a one-at-a-time loop.

The physics floor is measured in the same run: the same simulations replayed
open loop with their recorded controls through `Batch.rollout` (pure MuJoCo
cost, no controller, no Python per step). The ratio compares cost per
simulated step, closed loop against open loop, on one thread.
"""

from __future__ import annotations

import platform
import time

import mujoco
import numpy as np

from stepstone import evaluation, simulation
from stepstone.characters import character_names
from stepstone.tasks import TASK_NAMES, Task, get_task

_CTRL = mujoco.mjtState.mjSTATE_CTRL.value


def _candidates(task: Task, n: int, seed: int) -> list[evaluation.Candidate]:
    """A typical batch: theta within STOC's window of theta0, gamma within a step of gamma0."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        theta = task.clip(task.theta0() + rng.uniform(-1, 1, len(task.parameters)) * task.window())
        gamma = task.gamma0 + task.delta_gamma * rng.uniform(0.0, 0.5)
        out.append(evaluation.Candidate(float(gamma), tuple(theta)))
    return out


def _best_of(repeats: int, fn) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_task(task: Task, *, batch: int = 32, repeats: int = 3, serial_n: int = 4) -> dict:
    cands = _candidates(task, batch, seed=1)
    inputs = evaluation.episode_inputs(task, cands)
    episodes = simulation.run_episodes(inputs, record_controls=True)  # also warms the caches
    sim_steps = episodes.sim_steps
    out: dict = {"character": task.character, "task": task.name, "batch": batch,
                 "failed": int(sum(r.failed for r in evaluation.score(task, cands, episodes))),
                 "sim_s_per_evaluation": float(np.mean(episodes.end_time_s))}
    for nthread in (1, 2):
        wall = _best_of(repeats, lambda n=nthread: simulation.run_episodes(inputs, nthread=n))
        out[f"evals_per_s_{nthread}t"] = batch / wall
        out[f"evals_per_s_per_core_{nthread}t"] = batch / wall / nthread
        out[f"us_per_sim_step_{nthread}t"] = wall / sim_steps * 1e6

    # the floor: the same simulations, open loop, recorded controls, one thread
    controls = episodes.controls
    nstep = controls.shape[1]
    roll = simulation._batch_for(inputs.models, 1)
    qpos, qvel, time_f = roll.bind("qpos"), roll.bind("qvel"), roll.bind("time")

    def replay():
        roll.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        for i, model in enumerate(inputs.models):
            qpos[i], qvel[i], _ = simulation._initial_state(inputs, model, i)
        time_f[:] = 0.0
        roll.forward()
        roll.rollout(nstep, control=controls, control_spec=_CTRL, record=("qpos",))

    floor_wall = _best_of(repeats, replay)
    floor_us = floor_wall / (batch * nstep) * 1e6
    out["floor_us_per_sim_step"] = floor_us
    out["ratio_to_floor_1t"] = floor_us / out["us_per_sim_step_1t"]

    # a plain loop: one MjData at a time, stepped from Python
    serial_inputs = evaluation.episode_inputs(task, cands[:serial_n])
    serial_wall = _best_of(1, lambda: simulation.run_serial(serial_inputs))
    out["serial_evals_per_s"] = serial_n / serial_wall
    out["speedup_over_serial_1t"] = out["evals_per_s_1t"] / out["serial_evals_per_s"]
    return out


def run(*, tasks: list[str] | None = None, batch: int = 32, repeats: int = 3,
        characters: list[str] | None = None) -> dict:
    rows = [bench_task(get_task(name, character), batch=batch, repeats=repeats)
            for character in (characters or character_names()) for name in (tasks or TASK_NAMES)]
    return {
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "mujoco": mujoco.__version__, "cpus": __import__("os").cpu_count()},
        "batch": batch,
        "tasks": rows,
    }


def table(result: dict) -> str:
    head = ("| character | task | sim s/eval | evals/s/core 1t | evals/s/core 2t | µs/step 1t | floor µs/step "
            "| ratio to floor | speed-up over serial |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = [
        f"| {r.get('character', 'planar')} | {r['task']} | {r['sim_s_per_evaluation']:.2f} | "
        f"{r['evals_per_s_per_core_1t']:.1f} | "
        f"{r['evals_per_s_per_core_2t']:.1f} | {r['us_per_sim_step_1t']:.2f} | "
        f"{r['floor_us_per_sim_step']:.2f} | {r['ratio_to_floor_1t']:.2f} | "
        f"{r['speedup_over_serial_1t']:.2f}× |"
        for r in result["tasks"]
    ]
    return head + "\n".join(lines) + "\n"
