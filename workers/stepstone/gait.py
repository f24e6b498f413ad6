"""The nominal gait on flat ground: the floor and the start state every
evaluation begins from (where its footfalls land, which the tasks place their
obstacles by, is `simulation.nominal_footfalls_x`: it runs the simulator).

Evaluations start at a footfall of the steady nominal walk, in state 0 (right
stance) with the right foot's centre at x = 0, so the start-up transient of a
walk from rest never enters an objective.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from stepstone.characters import Character, get_character
from stepstone.characters import kernel as kn

FLOOR_FRICTION = 0.8
# Torsional friction (a foot turning on the ground) is the sliding coefficient times the
# radius of the sole's contact patch; only contacts with condim >= 4 (the 3D feet) use it.
TORSION_PATCH_M = 0.06


def surface(mu: float) -> list[float]:
    """A world geom's MuJoCo friction for sliding coefficient mu: sliding, torsional, rolling."""
    return [float(mu), TORSION_PATCH_M * float(mu), 0.0001]

_WARMUP_STEPS = 12


@dataclasses.dataclass(frozen=True)
class StartState:
    qpos: np.ndarray  # the character's qpos prefix
    qvel: np.ndarray
    left_foot_x: float  # the swing foot, behind the stance foot at x = 0


def add_floor(spec: mujoco.MjSpec, *, friction: float = FLOOR_FRICTION, name: str = "floor") -> None:
    spec.worldbody.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[200, 5, 0.1],
        friction=surface(friction), contype=1, conaffinity=2, rgba=[0.85, 0.85, 0.8, 1],
    )


def heading_rad(quat: np.ndarray) -> np.ndarray:
    """The heading (rotation about z) of orientations given as (..., 4) quaternions w, x, y, z."""
    w, x, y, z = np.moveaxis(np.asarray(quat), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def stance_turns_deg(model: mujoco.MjModel, qpos_frames: np.ndarray, *, min_frames: int = 4) -> np.ndarray:
    """How far each foot turned about the vertical while it stood on the world (degrees), one
    value per stance of at least `min_frames` recorded frames, both feet: a planted sole hardly
    turns (the 3D character's own 1 ms model: 1-3 degrees), a sole that slides about its
    contact spins. From recorded qpos (a replay's frames): contacts and the feet's orientation
    are recomputed per frame."""
    data = mujoco.MjData(model)
    feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{side}_foot") for side in ("r", "l")]
    on = np.zeros((len(qpos_frames), 2), dtype=bool)
    yaw = np.zeros((len(qpos_frames), 2))
    for i, q in enumerate(qpos_frames):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        c = data.contact[:data.ncon]
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        for j, foot in enumerate(feet):
            on[i, j] = bool(np.any(((b1 == foot) & (b2 == 0)) | ((b2 == foot) & (b1 == 0))))
            yaw[i, j] = heading_rad(data.xquat[foot])
    turns = []
    for j in range(2):
        edges = np.flatnonzero(np.diff(np.concatenate(([0], on[:, j].astype(int), [0]))))
        for start, end in zip(edges[::2], edges[1::2], strict=True):
            if end - start >= min_frames:
                y = np.unwrap(yaw[start:end, j])
                turns.append(np.degrees(y.max() - y.min()))
    return np.asarray(turns)


def legs_apart_m(model: mujoco.MjModel, qpos_frames: np.ndarray, *, distmax: float = 0.5) -> np.ndarray:
    """How far apart the two legs are in each recorded frame (metres): the least signed distance
    between any left and any right thigh, shank or foot geom (`kernel.LEG_SEGMENTS`),
    negative where one leg is inside the other (on a model whose legs do not collide, a leg
    swung through the other; docs/measurements.md#crossing-legs), capped at `distmax`. From
    recorded qpos (a replay's frames)."""
    data = mujoco.MjData(model)
    gid = {(side, seg): mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_{seg}")
           for side in ("r", "l") for seg in kn.LEG_SEGMENTS}
    pairs = [(gid["r", a], gid["l", b]) for a in kn.LEG_SEGMENTS for b in kn.LEG_SEGMENTS]
    out = np.full(len(qpos_frames), distmax)
    for i, q in enumerate(qpos_frames):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g1, g2 in pairs:
            out[i] = min(out[i], mujoco.mj_geomDistance(model, data, g1, g2, distmax, None))
    return out


def flat_model(character: Character) -> mujoco.MjModel:
    spec = character.make_spec()
    add_floor(spec)
    return spec.compile()


@functools.cache
def start_state(character_name: str = "planar") -> StartState:
    """Walk from rest on flat ground and keep the state at a steady footfall."""
    character = get_character(character_name)
    model = flat_model(character)
    data = mujoco.MjData(model)
    adr = character.layout(model)
    nominal = character.nominal_table()
    params = kn.open_ended_params(1)
    ist, xs, rec, summ = kn.controller_arrays(1, stance_x=0.0, swing_x=-0.3)
    character.start_pose(model, data, adr)
    mujoco.mj_forward(model, data)
    ids = np.zeros(1, np.int64)
    prev_fsm = 0
    for _ in range(60_000):
        mujoco.mj_step1(model, data)
        character.control_step(ids, data.qpos[None], data.qvel[None], data.sensordata[None],
                               data.ctrl[None], np.array([data.time]), adr, nominal,
                               nominal[None], params, ist, xs, rec, summ, model.opt.timestep)
        if ist[0, kn.I_STATUS] != kn.RUNNING:
            raise RuntimeError("the nominal gait fell while warming up")
        fsm = ist[0, kn.I_FSM]
        if fsm == 0 and prev_fsm == 3 and ist[0, kn.I_STEPS] >= _WARMUP_STEPS:
            break
        prev_fsm = fsm
        mujoco.mj_step2(model, data)
    else:
        raise RuntimeError("the nominal gait never reached a steady footfall")
    qpos = data.qpos[: character.n_char_qpos].copy()
    right_x = data.sensordata[adr[kn.A_FOOT_X + kn.RIGHT]]
    left_x = data.sensordata[adr[kn.A_FOOT_X + kn.LEFT]]
    qpos[adr[kn.A_ROOT_X]] -= right_x
    return StartState(qpos=qpos, qvel=data.qvel[: character.n_char_qvel].copy(),
                      left_foot_x=float(left_x - right_x))
