"""Episodes: many simulations of one task stepped together.

`run_episodes` steps a persistent `mujoco.batch.Batch` (one compiled model per
simulation, so each may have its own gamma) with the character's compiled
controller running inside MuJoCo's step as its control callback (mjcb_control,
installed for the duration of a run), so the batch advances CHUNK_STEPS
milliseconds per call. A simulation that finishes or fails keeps its results
as they were at that millisecond and is dropped after the call. `run_serial`
is the plain one-`MjData`-at-a-time reference, with the same callback in
mj_step; both give bit-identical results, whatever the chunk size, batch size
or thread count.
"""

from __future__ import annotations

import dataclasses
import functools
import threading

import mujoco
import mujoco.batch
import numpy as np

from stepstone import gait
from stepstone.characters import Character, get_character, mjcb
from stepstone.characters import kernel as kn

_NONE = mujoco.mjtStage.mjSTAGE_NONE.value
RECORD_FPS = 30
# Physics steps per Batch.step call. A simulation that stops inside a call is
# stepped (uncontrolled, its results already kept) to the end of the call, so
# larger costs more wasted steps and fewer calls; results do not depend on it.
CHUNK_STEPS = 50


@dataclasses.dataclass
class Episodes:
    """What happened in each of n simulations (arrays of length n)."""

    status: np.ndarray  # kernel status codes
    steps: np.ndarray  # footfalls completed
    invoked: np.ndarray  # footfall index where the modifiable controller took over, -1 never
    records: np.ndarray  # (n, MAX_STEPS, N_RECORD)
    end_time_s: np.ndarray
    distance_m: np.ndarray  # pelvis travel along x
    window_end: np.ndarray  # footfall index where the scored window ended, -1 never
    fail_what: np.ndarray  # the joint (OVERLOADED) or body (BRACED) that failed, else -1
    summary: np.ndarray  # (n, N_SUMMARY): the honest-body measures
    final_qpos: np.ndarray  # (n, nq): where each simulation stopped
    start_qpos: np.ndarray  # (n, nq): where it started
    sim_steps: int = 0  # physics steps taken while running, summed over simulations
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
_BATCHES_LOCK = threading.Lock()


def _batch_for(models: list[mujoco.MjModel], nthread: int) -> mujoco.batch.Batch:
    """A cached batch for these models, the calling thread's own: runs in several
    Python threads at once (the service's jobs) must not share one."""
    key = (models[0].nq, models[0].nv, models[0].nu, models[0].nsensordata, models[0].nuserdata,
           models[0].nbody, models[0].ngeom, len(models), nthread, threading.get_ident())
    with _BATCHES_LOCK:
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


class _Controllers:
    """The controller's arrays for n simulations, which `mjcb_control` reads and
    writes through each simulation's userdata row."""

    def __init__(self, inputs: EpisodeInputs, model: mujoco.MjModel, rows: slice, swing_x: float,
                 qpos: np.ndarray):
        n = len(qpos)
        self.character = inputs.character
        self.adr = np.ascontiguousarray(inputs.character.layout(model), dtype=np.int64)
        self.ist, self.xs, self.rec, self.summ = kn.controller_arrays(n, stance_x=0.0, swing_x=swing_x)
        self.params = np.ascontiguousarray(inputs.params[rows], dtype=np.float64)
        self.modified = np.ascontiguousarray(inputs.modified[rows], dtype=np.float64)
        self.nominal = np.ascontiguousarray(inputs.nominal, dtype=np.float64)
        self.qlast = np.array(qpos, dtype=np.float64)  # qpos at the last update: where a stopped one stopped
        self.qstart = self.qlast.copy()

    def userdata(self, model: mujoco.MjModel) -> np.ndarray:
        return self.character.userdata_rows(model, self.ist, self.xs, self.rec, self.params, self.modified,
                                            self.nominal, self.adr, self.qlast, self.summ)

    def unlinked(self, ids: np.ndarray, userdata: np.ndarray) -> None:
        """Simulations whose userdata lost its link while running: MuJoCo reset them
        (a NaN or huge state zeroes MjData, userdata included). They diverged at
        the step after their last update."""
        lost = ids[(userdata[:, kn.U_MAGIC] != self.character.magic) & (self.ist[ids, kn.I_STATUS] == kn.RUNNING)]
        self.ist[lost, kn.I_STATUS] = kn.DIVERGED
        self.xs[lost, kn.X_FAIL_T] = self.xs[lost, kn.X_TIME]

    def check_ran(self, ids: np.ndarray, last: np.ndarray) -> None:
        """Raise if a running simulation was stepped without its controller (it would never end)."""
        if ((self.ist[ids, kn.I_STATUS] == kn.RUNNING) & (self.xs[ids, kn.X_LAST_T] == last)).any():
            raise RuntimeError("the controller callback did not run: was mjcb_control replaced during a run?")

    def episodes(self, root_x0: np.ndarray, **extra) -> Episodes:
        ist, xs = self.ist, self.xs
        return Episodes(
            status=ist[:, kn.I_STATUS].copy(), steps=ist[:, kn.I_STEPS].copy(),
            invoked=ist[:, kn.I_INVOKED].copy(), records=self.rec,
            end_time_s=np.where(xs[:, kn.X_FAIL_T] > 0, xs[:, kn.X_FAIL_T], np.maximum(xs[:, kn.X_LAST_T], 0.0)),
            distance_m=self.qlast[:, self.adr[kn.A_ROOT_X]] - root_x0,
            window_end=ist[:, kn.I_WINDOW_END].copy(), fail_what=ist[:, kn.I_FAIL_WHAT].copy(),
            summary=self.summ, final_qpos=self.qlast, start_qpos=self.qstart,
            sim_steps=int(ist[:, kn.I_LIVE_STEPS].sum()), **extra)


def _no_episodes() -> Episodes:
    none = np.zeros(0, np.int64)
    return Episodes(status=none, steps=none, invoked=none, records=kn.empty_records(0), end_time_s=np.zeros(0),
                    distance_m=np.zeros(0), window_end=none, fail_what=none, summary=np.zeros((0, kn.N_SUMMARY)),
                    final_qpos=np.zeros((0, 0)), start_qpos=np.zeros((0, 0)))


def run_episodes(inputs: EpisodeInputs, *, nthread: int = 1, record: bool = False,
                 record_controls: bool = False, chunk_steps: int = CHUNK_STEPS) -> Episodes:
    """Simulate every row of `inputs` to its end, stepping them as one batch.

    The controller runs inside MuJoCo's step (`mjcb_control`), so the batch
    advances `chunk_steps` physics steps per call (33, one frame, when
    recording frames; 1 when recording controls).
    """
    n = len(inputs)
    if not n:
        return _no_episodes()
    model0 = inputs.models[0]
    batch = _batch_for(inputs.models, nthread)
    qpos, qvel, ctrl, time = (batch.bind(f) for f in ("qpos", "qvel", "ctrl", "time"))
    userdata = batch.bind("userdata")
    batch.reset(stage=_NONE)
    for i, model in enumerate(inputs.models):
        qpos[i], qvel[i], start = _initial_state(inputs, model, i)
    time[:] = 0.0
    batch.forward()  # before the userdata links: the callback leaves this one alone
    ctl = _Controllers(inputs, model0, slice(None), start.left_foot_x, qpos)
    root_x0 = qpos[:, ctl.adr[kn.A_ROOT_X]].copy()
    userdata[:] = ctl.userdata(model0)
    every = int(round(1.0 / (RECORD_FPS * model0.opt.timestep)))
    chunk = 1 if record_controls else every if record else max(1, int(chunk_steps))
    ist = ctl.ist
    ids = np.arange(n, dtype=np.int64)
    frames, frame_t, controls = [], [], []
    k = 0
    try:
        with mjcb.control_callback(kn.callback_address()):
            while ids.size:
                if record and k % every == 0:
                    running = (ist[:, kn.I_STATUS] == kn.RUNNING)[:, None]
                    frames.append(np.where(running, qpos, ctl.qlast))
                    frame_t.append(k * model0.opt.timestep)
                last = ctl.xs[ids, kn.X_LAST_T]
                try:
                    batch.step(ids, nstep=chunk)
                except mujoco.batch.SimulationError as err:
                    ist[err.ids, kn.I_STATUS] = kn.DIVERGED
                if record_controls:
                    controls.append(ctrl.copy())
                ctl.unlinked(ids, userdata[ids])
                ctl.check_ran(ids, last)
                ids = ids[ist[ids, kn.I_STATUS] == kn.RUNNING]
                k += chunk
    finally:
        userdata[:] = 0.0  # no stale links to arrays about to be freed
    if record_controls:
        # ctrl after step k is the control step k applied (a stopped simulation keeps its
        # last); the replay covers the steps until the last simulation stopped
        controls = controls[:max(1, int(ist[:, kn.I_LIVE_STEPS].max()))]
    return ctl.episodes(
        root_x0,
        frames=np.stack(frames, axis=1) if record else None,
        frame_times_s=np.asarray(frame_t) if record else None,
        controls=np.stack(controls, axis=1) if record_controls else None,
    )


def run_serial(inputs: EpisodeInputs) -> Episodes:
    """The reference: each simulation alone in its own MjData, one mj_step at a time."""
    n = len(inputs)
    character = inputs.character
    out = []
    with mjcb.control_callback(kn.callback_address()):
        for i, model in enumerate(inputs.models):
            data = mujoco.MjData(model)
            data.qpos[:], data.qvel[:], start = _initial_state(inputs, model, i)
            mujoco.mj_forward(model, data)
            ctl = _Controllers(inputs, model, slice(i, i + 1), start.left_foot_x, data.qpos[None])
            root_x0 = data.qpos[ctl.adr[kn.A_ROOT_X]]
            data.userdata[:] = ctl.userdata(model)[0]
            ist, xs, userdata = ctl.ist[0], ctl.xs[0], data.userdata
            while ist[kn.I_STATUS] == kn.RUNNING:
                last = xs[kn.X_LAST_T]
                mujoco.mj_step(model, data)
                if userdata[kn.U_MAGIC] != character.magic:
                    ctl.unlinked(np.zeros(1, np.int64), userdata[None])
                elif xs[kn.X_LAST_T] == last:
                    ctl.check_ran(np.zeros(1, np.int64), np.array([last]))
            userdata[:] = 0.0
            out.append(ctl.episodes(np.array([root_x0])))
    if not n:
        return _no_episodes()
    fields = ("status", "steps", "invoked", "records", "end_time_s", "distance_m", "window_end", "fail_what",
              "summary", "final_qpos", "start_qpos")
    return Episodes(**{f: np.concatenate([getattr(o, f) for o in out]) for f in fields},
                    sim_steps=sum(o.sim_steps for o in out))


def run_stepped(inputs: EpisodeInputs, on_footfall, *, record: bool = False,
                setup=None, teardown=None) -> Episodes:
    """One simulation (row 0 of `inputs`) alone in its own MjData, as `run_serial` steps it,
    calling `on_footfall(n, controllers, data)` after every physics step in which a footfall
    landed (n: footfalls so far). The callback may change what the controller reads next — its
    `modified` table, the `I_ACTIVE` flag of `ist`, the `params` row — and the scene's mocap
    bodies; it returns True to end the run as DONE. A course (`stepstone.course`) runs so.
    `setup(data)` runs once before the first step, `teardown(data)` once after the last."""
    character = inputs.character
    model = inputs.models[0]
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], start = _initial_state(inputs, model, 0)
    if setup is not None:
        setup(data)
    mujoco.mj_forward(model, data)
    ctl = _Controllers(inputs, model, slice(0, 1), start.left_foot_x, data.qpos[None])
    root_x0 = data.qpos[ctl.adr[kn.A_ROOT_X]]
    every = int(round(1.0 / (RECORD_FPS * model.opt.timestep)))
    frames, frame_t = [], []
    ist, xs, userdata = ctl.ist[0], ctl.xs[0], data.userdata
    seen, k = 0, 0
    with mjcb.control_callback(kn.callback_address()):
        userdata[:] = ctl.userdata(model)[0]
        try:
            while ist[kn.I_STATUS] == kn.RUNNING:
                if record and k % every == 0:
                    frames.append(data.qpos.copy())
                    frame_t.append(k * model.opt.timestep)
                last = xs[kn.X_LAST_T]
                mujoco.mj_step(model, data)
                k += 1
                if userdata[kn.U_MAGIC] != character.magic:
                    ctl.unlinked(np.zeros(1, np.int64), userdata[None])
                    break
                if xs[kn.X_LAST_T] == last:
                    ctl.check_ran(np.zeros(1, np.int64), np.array([last]))
                if ist[kn.I_STEPS] > seen and ist[kn.I_STATUS] == kn.RUNNING:
                    seen = int(ist[kn.I_STEPS])
                    if on_footfall(seen, ctl, data):
                        ist[kn.I_STATUS] = kn.DONE
        finally:
            userdata[:] = 0.0
    if teardown is not None:
        teardown(data)
    if record:
        frames.append(ctl.qlast[0].copy())
        frame_t.append(k * model.opt.timestep)
    return ctl.episodes(np.array([root_x0]), frames=np.stack(frames)[None] if record else None,
                        frame_times_s=np.asarray(frame_t) if record else None)


def walk_flat(*, character_name: str = "planar", steps: int = 30, t_max_s: float = 60.0,
              record: bool = False) -> Episodes:
    """The nominal controller on flat ground from the start state, for `steps` footfalls."""
    character = get_character(character_name)
    params = kn.open_ended_params(1, t_max_s=t_max_s)
    params[0, kn.P_N_WARM] = 1  # the footfall count: 1 + the steps after it + the settling one
    params[0, kn.P_N_TASK] = max(steps - 2, 0)
    params[0, kn.P_N_ACTIVE] = 0
    nominal = character.nominal_table()
    inputs = EpisodeInputs(character=character, models=[gait.flat_model(character)],
                           nominal=nominal, modified=nominal[None].copy(), params=params,
                           speed_scale=np.ones(1))
    return run_episodes(inputs, record=record)


@functools.cache
def nominal_footfalls_x(character_name: str = "planar", n: int = 8) -> tuple[float, ...]:
    """Where the nominal gait's first n footfalls from the start state land."""
    result = walk_flat(character_name=character_name, steps=n)
    return tuple(float(x) for x in result.records[0, :n, kn.R_LAND_X])


@dataclasses.dataclass(frozen=True)
class NominalWalk:
    """The nominal walk on flat ground, as the completion checks measure against it."""

    stride_m: float  # a foot's travel from one of its footfalls to the next
    speed_m_s: float
    land_z_m: float  # a footfall's recorded height on flat ground


@functools.cache
def nominal_walk(character_name: str = "planar") -> NominalWalk:
    rec = walk_flat(character_name=character_name, steps=12).records[0, :12]
    x, t = rec[:, kn.R_LAND_X], rec[:, kn.R_TIME]
    return NominalWalk(stride_m=float(np.mean(x[4:] - x[2:-2])),
                       speed_m_s=float((x[-1] - x[2]) / (t[-1] - t[2])),
                       land_z_m=float(np.median(rec[:, kn.R_LAND_Z])))
