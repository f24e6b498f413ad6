"""The evaluator benchmark: evaluations per second per core for each task, the
ratio to the physics floor, and the speed-up over a one-at-a-time loop.

The physics floor is measured in the same run: the same simulations replayed
open loop with their recorded controls through `Batch.rollout` (pure MuJoCo
cost, no controller, no Python per step). The ratio compares cost per
simulated step, closed loop against open loop, on one thread.
"""

from __future__ import annotations

import dataclasses
import platform
import time

import mujoco
import numpy as np

from stepstone import evaluation, simulation
from stepstone.characters import character_names
from stepstone.tasks import TASK_NAMES, Task, get_task
from stepstone.tasks.base import Physics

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
    # a task with a lighter model than its character's (`Task.physics`): the same candidates on
    # the character's own model too, in the same run
    out["physics"] = task.physics.public()
    if task.physics != Physics():
        own = evaluation.episode_inputs(task, cands, physics=Physics())
        simulation.run_episodes(own, nthread=1)
        wall = _best_of(repeats, lambda: simulation.run_episodes(own, nthread=1))
        out["character_model_evals_per_s_per_core_1t"] = batch / wall
        out["speedup_over_character_model_1t"] = out["evals_per_s_per_core_1t"] / (batch / wall)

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


def _model_cell(r: dict) -> str:
    """The task's model, and its speed-up over the character's own where it is lighter."""
    name = str(Physics(**(r.get("physics") or {})))
    if "speedup_over_character_model_1t" not in r:
        return f"{name} | —"
    return f"{name} | {r['speedup_over_character_model_1t']:.2f}× ({r['character_model_evals_per_s_per_core_1t']:.1f})"


def table(result: dict) -> str:
    head = ("| character | task | sim s/eval | evals/s/core 1t | evals/s/core 2t | µs/step 1t | floor µs/step "
            "| ratio to floor | speed-up over serial | model "
            "| speed-up over the character's model (its evals/s/core 1t) |"
            "\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = [
        f"| {r.get('character', 'planar')} | {r['task']} | {r['sim_s_per_evaluation']:.2f} | "
        f"{r['evals_per_s_per_core_1t']:.1f} | "
        f"{r['evals_per_s_per_core_2t']:.1f} | {r['us_per_sim_step_1t']:.2f} | "
        f"{r['floor_us_per_sim_step']:.2f} | {r['ratio_to_floor_1t']:.2f} | "
        f"{r['speedup_over_serial_1t']:.2f}× | {_model_cell(r)} |"
        for r in result["tasks"]
    ]
    return head + "\n".join(lines) + "\n"


# --- the model's own cost: what each change to its options does (issue #15, item 2)

# Each variant is a change to the compiled model's `opt` (mjOption) or to the feet's contact
# dimensionality, applied to copies of the models a batch runs. The base is the model as the
# character builds it, also where a task runs a lighter one (`Task.physics`): Newton, 100
# iterations, Euler, 1 ms, feet with condim 4; pyramidal cones, but for ICE's elliptic ones with
# impratio 10, so the "elliptic cones" variant changes nothing there (the impratio-100 ones raise
# its 10). The nominal walk's column also says how far a planted foot turns per stance
# (`gait.stance_turns_deg`, docs/measurements.md#planted-feet). The controller's clocks
# follow the model's timestep (kernel.U_DT), so a time-step variant is the same controller in
# simulated time.
_S, _I, _C = mujoco.mjtSolver, mujoco.mjtIntegrator, mujoco.mjtCone
MODEL_OPTIONS: dict[str, dict] = {
    "base": {},
    "iterations 20, line search 10": {"iterations": 20, "ls_iterations": 10},
    "iterations 5, line search 5": {"iterations": 5, "ls_iterations": 5},
    "tolerance 1e-6": {"tolerance": 1e-6},
    "elliptic cones": {"cone": _C.mjCONE_ELLIPTIC},
    "CG solver": {"solver": _S.mjSOL_CG},
    "PGS solver": {"solver": _S.mjSOL_PGS},
    "no warm start": {"disableflags": mujoco.mjtDisableBit.mjDSBL_WARMSTART.value},
    "implicitfast integrator": {"integrator": _I.mjINT_IMPLICITFAST},
    "time step 1.5 ms": {"timestep": 0.0015},
    "time step 2 ms": {"timestep": 0.002},
    "time step 2 ms, implicitfast": {"timestep": 0.002, "integrator": _I.mjINT_IMPLICITFAST},
    "time step 3 ms, implicitfast": {"timestep": 0.003, "integrator": _I.mjINT_IMPLICITFAST},
    "feet without torsional friction": {"foot_condim": 3},
    "feet without torsional friction, time step 2 ms": {"foot_condim": 3, "timestep": 0.002},
    # MuJoCo's remedy for soft contacts' creep: friction constraints 100 times as stiff as the normal
    # ones (impratio, elliptic cones only); the friction coefficient, hence the slide limit, unchanged
    "elliptic cones, impratio 100": {"cone": _C.mjCONE_ELLIPTIC, "impratio": 100.0},
    "elliptic cones, impratio 100, time step 2 ms": {"cone": _C.mjCONE_ELLIPTIC, "impratio": 100.0,
                                                      "timestep": 0.002},
    "elliptic cones, impratio 100, time step 2 ms, feet without torsional friction": {
        "cone": _C.mjCONE_ELLIPTIC, "impratio": 100.0, "timestep": 0.002, "foot_condim": 3},
    # at 2 ms a planted foot reaches its torsional friction limit and swivels: more torsional friction
    "time step 2 ms, torsional friction ×1.25": {"timestep": 0.002, "torsion_scale": 1.25},
    "time step 2 ms, torsional friction ×1.5": {"timestep": 0.002, "torsion_scale": 1.5},
    "time step 2 ms, torsional friction ×2": {"timestep": 0.002, "torsion_scale": 2.0},
    # the 3D legs collide with each other (docs/measurements.md#crossing-legs): what the nine pairs cost
    "legs collide": {"leg_contacts": True},
    "time step 2 ms, torsional friction ×1.5, legs collide": {"timestep": 0.002, "torsion_scale": 1.5,
                                                               "leg_contacts": True},
}
# Not mjOption fields: the contact dimensionality of the feet (4: torsional friction; 3: none), a
# factor on every geom's torsional friction (`tasks.base.Physics.torsion_scale`), and the legs'
# contact pairs (`Physics.leg_contacts`, which a compiled model cannot gain: built into the scene).
_FOOT_CONDIM = "foot_condim"
_TORSION_SCALE = "torsion_scale"
_LEG_CONTACTS = "leg_contacts"


def physics_options(physics) -> dict:
    """A task's `Physics` as model options, keyed as `MODEL_OPTIONS` keys them (the variant of the
    model-options bench that is that task's model)."""
    return {k: v for k, v in ((_FOOT_CONDIM, physics.foot_condim), ("timestep", physics.timestep_s),
                              (_TORSION_SCALE, physics.torsion_scale), (_LEG_CONTACTS, physics.leg_contacts))
            if v is not None}


def _variant_inputs(task: Task, cands: list, options: dict) -> simulation.EpisodeInputs:
    """The candidates on the character's own model under a variant's options (the legs' pairs
    built into the scenes where it has them, the rest set on the compiled models)."""
    inputs = evaluation.episode_inputs(task, cands, physics=Physics(leg_contacts=options.get(_LEG_CONTACTS)))
    return dataclasses.replace(inputs, models=_with_options(inputs.models, options))


def lighter_tasks_text(character_name: str) -> str:
    """Which of the character's tasks run a lighter model than its own, and what it is, in words."""
    by_model: dict[str, list[str]] = {}
    for name in TASK_NAMES:
        physics = get_task(name, character_name).physics
        if physics != Physics():
            by_model.setdefault(str(physics), []).append(name)
    return "; ".join(f"{', '.join(names)} run{'s' if len(names) == 1 else ''} {model}"
                     for model, names in by_model.items()) or "none does"


def _with_options(models, options: dict) -> list:
    import copy

    out = []
    for m in models:
        m = copy.deepcopy(m)
        for key, value in options.items():
            if key == _LEG_CONTACTS:  # built into the scene (`_variant_inputs`, `_flat_walk`)
                if bool(value) != bool(m.npair):
                    raise ValueError(f"{_LEG_CONTACTS}={value} on a model with {m.npair} contact pairs")
            elif key == _FOOT_CONDIM:
                for side in ("r", "l"):
                    foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
                    if foot < 0:
                        raise ValueError(f"the model has no geom {side}_foot for {_FOOT_CONDIM}")
                    m.geom_condim[foot] = value
            elif key == _TORSION_SCALE:  # as `Physics.apply`: every geom's
                m.geom_friction[:, 1] *= value
            else:
                setattr(m.opt, key, value)
        out.append(m)
    return out


def _flat_walk(character_name: str, options: dict, steps: int = 60) -> dict:
    """The nominal controller on flat ground under the options: does it still walk, and how
    (for the 3D character also how far its heading and the pelvis stray sideways)."""
    from stepstone import gait
    from stepstone.characters import get_character
    from stepstone.characters import kernel as kn

    character = get_character(character_name)
    spec = character.make_spec()
    gait.add_floor(spec)
    Physics(leg_contacts=options.get(_LEG_CONTACTS)).apply(spec)
    params = kn.open_ended_params(1, t_max_s=60.0)
    params[0, kn.P_N_WARM], params[0, kn.P_N_TASK], params[0, kn.P_N_ACTIVE] = 1, steps - 2, 0
    nominal = character.nominal_table()
    inputs = simulation.EpisodeInputs(character=character, models=_with_options([spec.compile()], options),
                                      nominal=nominal, modified=nominal[None].copy(), params=params,
                                      speed_scale=np.ones(1))
    ep = simulation.run_episodes(inputs, nthread=1, record=True)
    n, rec = int(ep.steps[0]), ep.records[0]
    lengths = rec[2:n, kn.R_LEN]
    t = float(ep.end_time_s[0])
    out = {"status": kn.Status(int(ep.status[0])).name.lower(), "footfalls": n,
           "step_m": float(np.mean(lengths)) if lengths.size else None,
           "speed_m_s": float(ep.distance_m[0] / t) if t > 0 else None}
    frames = ep.frames[0]
    if character.kind == kn.BIPED3D:
        yaw = gait.heading_rad(frames[:, 3:7])  # the free root's quaternion
        out["heading_error_rad"] = float(np.abs(yaw - yaw[0]).max())
        out["lateral_drift_m"] = float(np.abs(frames[:, 1] - frames[0, 1]).max())
        turns = gait.stance_turns_deg(inputs.models[0], frames)
        out["foot_turn_median_deg"] = float(np.median(turns)) if turns.size else None
        out["foot_turn_max_deg"] = float(turns.max()) if turns.size else None
    return out


def model_options(*, character: str = "3d", tasks: list[str] | None = None, batch: int = 16,
                  repeats: int = 3, variants: list[str] | None = None) -> dict:
    """Every variant of `MODEL_OPTIONS` against the base, in one run: µs per simulated step of a
    typical batch (one thread, best of `repeats`, variants interleaved per repeat so a noisy
    machine slows them alike), how many of the batch's verdicts (done or failed, and why) change,
    and the nominal walk on flat ground."""
    names = variants or list(MODEL_OPTIONS)
    if "base" not in names:
        names = ["base", *names]
    rows = {name: {"variant": name, "options": {k: (v.name if hasattr(v, "name") else v)
                                                for k, v in MODEL_OPTIONS[name].items()}, "tasks": {}}
            for name in names}
    for task_name in tasks or TASK_NAMES:
        task = get_task(task_name, character)
        cands = _candidates(task, batch, seed=1)
        # every variant starts from the character's own model, also where the task runs a lighter one;
        # still a continuation problem under the variant: θ0 does the task at γ0, fails it at γT
        ends = [evaluation.Candidate(float(g), tuple(task.theta0())) for g in (task.gamma0, task.gamma_target)]
        runs, problem = {}, {}
        for name in names:
            inputs = _variant_inputs(task, cands, MODEL_OPTIONS[name])
            episodes = simulation.run_episodes(inputs, nthread=1)  # warm, and the verdicts
            verdicts = [(r.failed, (r.reason or "").split(" (")[0]) for r in evaluation.score(task, cands, episodes)]
            runs[name] = (inputs, episodes.sim_steps, verdicts)
            at = evaluation.score(task, ends, simulation.run_episodes(_variant_inputs(task, ends, MODEL_OPTIONS[name])))
            problem[name] = {"theta0_at_gamma0": "done" if not at[0].failed else at[0].reason,
                             "theta0_at_target": "done" if not at[1].failed else at[1].reason}
        best = {name: float("inf") for name in names}
        for _ in range(repeats):
            for name in names:
                inputs = runs[name][0]
                t0 = time.perf_counter()
                simulation.run_episodes(inputs, nthread=1)
                best[name] = min(best[name], time.perf_counter() - t0)
        base_us = best["base"] / runs["base"][1] * 1e6
        for name in names:
            _, steps, verdicts = runs[name]
            # per simulated second, so a longer time step counts as the saving it is
            us_per_ms = best[name] / steps * 1e6 * (0.001 / runs[name][0].models[0].opt.timestep)
            rows[name]["tasks"][task.name] = {
                "us_per_sim_ms": us_per_ms, "speedup": base_us / us_per_ms,
                "failed": sum(f for f, _ in verdicts),
                "verdicts_changed": sum(a != b for a, b in zip(verdicts, runs["base"][2], strict=True)),
                "batch": batch, **problem[name]}
    for name in names:
        rows[name]["walk"] = _flat_walk(character, MODEL_OPTIONS[name])
    return {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "mujoco": mujoco.__version__, "cpus": __import__("os").cpu_count()},
            "character": character, "batch": batch, "repeats": repeats, "variants": list(rows.values())}


def _problem_note(cell: dict) -> str:
    """What a variant breaks of the task as a continuation problem (θ0 done at γ0, failed at γT)."""
    notes = []
    if cell["theta0_at_gamma0"] != "done":
        notes.append(f"**θ0 fails at γ0**: {cell['theta0_at_gamma0']}")
    if cell["theta0_at_target"] == "done":
        notes.append("**θ0 already does γT**")
    return "".join(f"; {n}" for n in notes)


def options_table(result: dict) -> str:
    tasks = list(result["variants"][0]["tasks"])
    head = ("| variant | " + " | ".join(f"{t} speed-up (verdicts changed)" for t in tasks)
            + " | nominal walk |\n|---|" + "---|" * len(tasks) + "---|\n")
    lines = []
    for v in result["variants"]:
        w = v["walk"]
        walk = f"{w['status']}, {w['footfalls']} footfalls"
        if w["step_m"] is not None:
            walk += f", {w['step_m']:.2f} m steps at {w['speed_m_s']:.2f} m/s"
            if w.get("heading_error_rad") is not None:
                walk += f", heading within {w['heading_error_rad']:.3f} rad, {w['lateral_drift_m']:.2f} m sideways"
            if w.get("foot_turn_max_deg") is not None:
                walk += (f", a planted foot turns {w['foot_turn_median_deg']:.1f}° per stance (median), "
                         f"at most {w['foot_turn_max_deg']:.1f}°")
        cells = [f"{c['speedup']:.2f}× ({c['verdicts_changed']} of {c['batch']})" + _problem_note(c)
                 for c in v["tasks"].values()]
        lines.append(f"| {v['variant']} | " + " | ".join(cells) + f" | {walk} |")
    return head + "\n".join(lines) + "\n"
