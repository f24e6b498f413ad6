"""Episodes: many simulations of one task stepped together.

`run_episodes` steps a persistent `mujoco.batch.Batch` (one compiled model per
simulation, so each may have its own gamma) with the character's compiled
controller running across all live simulations between physics steps; a
simulation that has finished or failed is no longer stepped. `run_serial` is
the plain one-`MjData`-at-a-time reference; both give bit-identical results.
"""

from __future__ import annotations

import dataclasses

import mujoco
import mujoco.batch
import numpy as np

from stepstone import gait
from stepstone.characters import Character
from stepstone.characters import planar_simbicon as ps

_VEL = mujoco.mjtStage.mjSTAGE_VEL.value
RECORD_FPS = 30


@dataclasses.dataclass
class Episodes:
    """What happened in each of n simulations (arrays of length n)."""

    status: np.ndarray  # ps status codes
    steps: np.ndarray  # footfalls completed
    invoked: np.ndarray  # footfall index where the modifiable controller took over, -1 never
    records: np.ndarray  # (n, MAX_STEPS, N_RECORD)
    end_time_s: np.ndarray
    distance_m: np.ndarray  # pelvis travel along x
    sim_steps: int = 0  # physics steps taken, summed over simulations
    frames: np.ndarray | None = None  # (n, nframe, nq) qpos at RECORD_FPS
    frame_times_s: np.ndarray | None = None
    controls: np.ndarray | None = None  # (n, nstep, nu), when asked for (the benchmark's replay)


@dataclasses.dataclass
class EpisodeInputs:
    """Everything one batch of simulations needs; rows line up with `models`."""

    character: Character
    models: list[mujoco.MjModel]
    nominal: np.ndarray  # (4, F)
    modified: np.ndarray  # (n, 4, F)
    params: np.ndarray  # (n, N_PARAMS)
    speed_scale: np.ndarray  # (n,) start velocity multiplier

    def __len__(self) -> int:
        return len(self.models)


_BATCHES: dict[tuple, mujoco.batch.Batch] = {}


def _batch_for(models: list[mujoco.MjModel], nthread: int) -> mujoco.batch.Batch:
    key = (models[0].nq, models[0].nv, models[0].nu, models[0].nsensordata,
           models[0].nbody, models[0].ngeom, len(models), nthread)
    batch = _BATCHES.get(key)
    if batch is None:
        if len(_BATCHES) > 16:
            _BATCHES.clear()
        batch = mujoco.batch.Batch(models[0], nsim=len(models), nthread=nthread, persistent=True)
        _BATCHES[key] = batch
    batch.set_models(models)
    return batch


def _initial_state(inputs: EpisodeInputs, model: mujoco.MjModel, i: int):
    start = gait.start_state(inputs.character.name)
    nc, nv = inputs.character.n_char_qpos, inputs.character.n_char_qvel
    qpos = model.qpos0.copy()
    qpos[:nc] = start.qpos
    qvel = np.zeros(model.nv)
    qvel[:nv] = start.qvel * inputs.speed_scale[i]
    return qpos, qvel, start


def run_episodes(inputs: EpisodeInputs, *, nthread: int = 1, record: bool = False,
                 record_controls: bool = False) -> Episodes:
    """Simulate every row of `inputs` to its end, stepping them as one batch."""
    n = len(inputs)
    character = inputs.character
    batch = _batch_for(inputs.models, nthread)
    qpos, qvel, ctrl, time = (batch.bind(f) for f in ("qpos", "qvel", "ctrl", "time"))
    sens = batch.bind("sensordata")
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    for i, model in enumerate(inputs.models):
        qpos[i], qvel[i], start = _initial_state(inputs, model, i)
    time[:] = 0.0
    batch.forward()
    adr = character.layout(inputs.models[0])
    ist, xs, rec = gait.initial_controller_state(n, stance_x=0.0, swing_x=start.left_foot_x)
    params = np.ascontiguousarray(inputs.params)
    ids = np.arange(n, dtype=np.int64)
    frames, frame_t, controls = [], [], []
    every = int(round(1.0 / (RECORD_FPS * inputs.models[0].opt.timestep)))
    root_x0 = qpos[:, adr[1]].copy()
    sim_steps = 0
    k = 0
    while ids.size:
        if record and k % every == 0:
            frames.append(qpos.copy())
            frame_t.append(k * inputs.models[0].opt.timestep)
        if character.control_step(ids, qpos, qvel, sens, ctrl, time, adr, inputs.nominal,
                                  inputs.modified, params, ist, xs, rec):
            ids = ids[ist[ids, ps.I_STATUS] == ps.RUNNING]
            if not ids.size:
                break
        if record_controls:
            controls.append(ctrl.copy())
        try:
            batch.step(ids, stage=_VEL)
        except mujoco.batch.SimulationError as err:
            ist[err.ids, ps.I_STATUS] = ps.DIVERGED
            ids = ids[ist[ids, ps.I_STATUS] == ps.RUNNING]
        sim_steps += ids.size
        k += 1
    return Episodes(
        status=ist[:, ps.I_STATUS].copy(), steps=ist[:, ps.I_STEPS].copy(),
        invoked=ist[:, ps.I_INVOKED].copy(), records=rec,
        end_time_s=np.where(xs[:, ps.X_FAIL_T] > 0, xs[:, ps.X_FAIL_T], time),
        distance_m=qpos[:, adr[1]] - root_x0, sim_steps=sim_steps,
        frames=np.stack(frames, axis=1) if record else None,
        frame_times_s=np.asarray(frame_t) if record else None,
        controls=np.stack(controls, axis=1) if record_controls else None,
    )


def run_serial(inputs: EpisodeInputs) -> Episodes:
    """The reference: each simulation alone in its own MjData, one at a time."""
    n = len(inputs)
    character = inputs.character
    out = []
    for i, model in enumerate(inputs.models):
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:], start = _initial_state(inputs, model, i)
        mujoco.mj_forward(model, data)
        adr = character.layout(model)
        ist, xs, rec = gait.initial_controller_state(1, stance_x=0.0, swing_x=start.left_foot_x)
        ids = np.zeros(1, np.int64)
        root_x0 = data.qpos[adr[1]]
        sim_steps = 0
        while True:
            time = np.array([data.time])
            if character.control_step(ids, data.qpos[None], data.qvel[None], data.sensordata[None],
                                      data.ctrl[None], time, adr, inputs.nominal,
                                      inputs.modified[i:i + 1], inputs.params[i:i + 1], ist, xs, rec):
                break
            mujoco.mj_step2(model, data)
            mujoco.mj_step1(model, data)
            sim_steps += 1
        out.append((ist[0], xs[0], rec[0], data.time, data.qpos[adr[1]] - root_x0, sim_steps))
    return Episodes(
        status=np.array([o[0][ps.I_STATUS] for o in out]),
        steps=np.array([o[0][ps.I_STEPS] for o in out]),
        invoked=np.array([o[0][ps.I_INVOKED] for o in out]),
        records=np.stack([o[2] for o in out]) if n else gait.empty_records(0),
        end_time_s=np.array([o[1][ps.X_FAIL_T] if o[1][ps.X_FAIL_T] > 0 else o[3] for o in out]),
        distance_m=np.array([o[4] for o in out]),
        sim_steps=sum(o[5] for o in out),
    )


def walk_flat(*, character_name: str = "planar", steps: int = 30, t_max_s: float = 60.0,
              record: bool = False) -> Episodes:
    """The nominal controller on flat ground from the start state, for `steps` footfalls."""
    from stepstone.characters import get_character

    character = get_character(character_name)
    params = gait.open_ended_params(1, t_max_s=t_max_s)
    params[0, ps.P_N_WARM] = 1  # the footfall count: 1 + the steps after it
    params[0, ps.P_N_TASK] = steps - 1
    params[0, ps.P_N_ACTIVE] = 0
    nominal = character.nominal_table()
    inputs = EpisodeInputs(character=character, models=[gait.flat_model(character)],
                           nominal=nominal, modified=nominal[None].copy(), params=params,
                           speed_scale=np.ones(1))
    return run_episodes(inputs, record=record)
