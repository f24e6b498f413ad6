"""Motion for replay: one simulation recorded at 30 fps, as the poses of every
geom, plus the static scene. A planar character's poses are sagittal (x, z,
pitch; "view": "side"); any other's are 3D (x, y, z, qw, qx, qy, qz; "view": "3d")."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import mujoco
import numpy as np

from stepstone import completion, evaluation, simulation
from stepstone.tasks import Task, get_task

_TYPES = {int(mujoco.mjtGeom.mjGEOM_PLANE): "plane", int(mujoco.mjtGeom.mjGEOM_BOX): "box",
          int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere"}


def _pose(data: mujoco.MjData, g: int) -> list[float]:
    x, _, z = data.geom_xpos[g]
    zx, _, zz = data.geom_xmat[g].reshape(3, 3)[:, 2]  # the geom's own z axis, in the world
    # the pitch of the geom's own z axis, (sin, cos) = its direction in the x-z plane: a capsule's
    # frame may be flipped (the torso's, built from an upward fromto, is turned 180 deg about x),
    # and reading the angle off the x axis then mirrored its lean
    return [round(float(x), 4), round(float(z), 4), round(math.atan2(zx, zz), 4)]


def _pose3(data: mujoco.MjData, g: int) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
    return [round(float(v), 4) for v in (*data.geom_xpos[g], *quat)]


WALK_ON_FOOTFALLS = completion.WALK_ON_FOOTFALLS  # the replay goes on past the scored window


@dataclasses.dataclass
class Recording:
    """One controller simulated at 30 fps: its model, the qpos of every frame, and what
    the evaluator and the completion checks made of the run."""

    task: Task
    gamma: float
    model: mujoco.MjModel
    qpos: np.ndarray  # (nframe, nq)
    frame_times_s: np.ndarray
    result: evaluation.Result
    report: dict  # evaluation.inspect_episode's
    planar: bool

    @property
    def seconds(self) -> float:
        return len(self.qpos) / simulation.RECORD_FPS


def record(task_name: str, gamma: float, theta: Sequence[float], *, character: str = "planar",
           extra_footfalls: int = WALK_ON_FOOTFALLS, fields: dict | None = None) -> Recording:
    """Simulate theta at gamma, recording qpos at RECORD_FPS. The run goes on
    `extra_footfalls` footfalls past the scored window (the walk-on check), so a replay
    shows the walker carrying on in the new condition. `fields`: further `Candidate` fields
    (a point of a region on a task's further axis: `Axis.candidate_fields`)."""
    task = get_task(task_name, character)
    cand = evaluation.Candidate(float(gamma), tuple(float(t) for t in theta), extra_footfalls=int(extra_footfalls),
                                **(fields or {}))
    inputs = evaluation.episode_inputs(task, [cand], character)
    episodes = simulation.run_episodes(inputs, record=True)
    return Recording(task=task, gamma=float(gamma), model=inputs.models[0], qpos=episodes.frames[0],
                     frame_times_s=np.asarray(episodes.frame_times_s),
                     result=evaluation.score(task, [cand], episodes)[0],
                     report=evaluation.inspect_episode(task, cand, episodes, model=inputs.models[0]),
                     planar=inputs.character.planar)


def record_motion(task_name: str, gamma: float, theta: Sequence[float], *, character: str = "planar",
                  fields: dict | None = None) -> dict:
    """Simulate theta at gamma and return what a viewer needs to draw it, and what the
    completion checks found in that run (`inspect`: evaluation.inspect's report).

    geoms[i] = {name, type, size, rgba, static}; frames[k][j] = (x, z, pitch) of the
    j-th moving geom. A capsule spans +-size[1] along its local z axis, which
    points along (sin pitch, cos pitch) in the x-z plane.
    """
    rec = record(task_name, gamma, theta, character=character, fields=fields)
    return {"task": rec.task.name, "gamma": float(gamma), "character": character, "fps": simulation.RECORD_FPS,
            "view": "side" if rec.planar else "3d", **scene_frames(rec.model, rec.qpos, planar=rec.planar),
            "result": rec.result.public(), "inspect": rec.report,
            "frame_times_s": [round(float(t), 4) for t in rec.frame_times_s]}


def scene_frames(model: mujoco.MjModel, qpos_frames: np.ndarray, *, planar: bool,
                 mocap_pos: np.ndarray | None = None) -> dict:
    """The geoms of a model and each frame's poses of the moving ones, from recorded qpos: what a
    viewer draws. Geoms of the world and of mocap bodies (a course's placed steps, at
    `mocap_pos`) are static, drawn once."""
    pose = _pose if planar else _pose3
    data = mujoco.MjData(model)
    if mocap_pos is not None and model.nmocap:
        data.mocap_pos[:] = mocap_pos
    data.qpos[:] = qpos_frames[0]
    mujoco.mj_kinematics(model, data)
    geoms, moving = [], []
    for g in range(model.ngeom):
        kind = _TYPES.get(int(model.geom_type[g]))
        if kind is None:
            continue
        body = model.geom_bodyid[g]
        static = body == 0 or model.body_mocapid[body] >= 0
        size = [round(float(s), 4) for s in model.geom_size[g]]
        geom = {"name": mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}", "type": kind,
                "size": size, "rgba": [round(float(c), 3) for c in model.geom_rgba[g]], "static": bool(static)}
        if static:
            geom["pose"] = pose(data, g)
        else:
            moving.append(g)
        geoms.append(geom)
    frames = []
    for qpos in qpos_frames:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        frames.append([pose(data, g) for g in moving])
    return {"geoms": geoms, "moving": [i for i, g in enumerate(geoms) if not g["static"]], "frames": frames}
