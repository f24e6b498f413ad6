"""The evaluator: candidates (gamma, theta) in, objective results out, in order.

`BatchedEvaluator` runs candidates in batches through `simulation.run_episodes`;
`SerialEvaluator` runs them one at a time through `simulation.run_serial`. A
candidate's result never depends on which batch it ran in (the batch steps
each simulation exactly as a loop over one `MjData` would), and the two
evaluators agree bit for bit.

f = sum of the task's style terms + w_theta * |theta - theta0|^2. A failed
evaluation (fell, stalled, left the course, diverged) has no f: `failed` is
true and `reason` says why. The continuation reward -c_gamma * advance is the
STOC methods' business, not the evaluator's.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np

from stepstone import completion, gait, perturb, simulation
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.tasks import Layout, Task, get_task
from stepstone.tasks.base import Physics


@dataclasses.dataclass(frozen=True)
class Candidate:
    gamma: float
    theta: tuple[float, ...]  # in the task's parameter order
    speed_scale: float = 1.0  # start velocity multiplier (robustness checks)
    obstacle_shift_m: float = 0.0  # moves the task's obstacle along x (robustness checks)
    extra_footfalls: int = 0  # footfalls walked past the scored window ("walks on")
    # every scene surface's friction scaled (a task axis of multidimensional continuation, stepstone.region);
    # a perturbation's friction multiplies it
    friction_scale: float = 1.0
    # a load strapped to the torso's back, kg (ICE's backpack axis); 0: none
    backpack_kg: float = 0.0
    # a drawn scenario of the perturbation family (stepstone.perturb), on top of the fields above;
    # None runs exactly as a candidate without it
    perturbation: perturb.Perturbation | None = None

    @property
    def shift_m(self) -> float:
        """Where the task's obstacle is moved along x, the perturbation's placement included."""
        p = self.perturbation
        return float(self.obstacle_shift_m) if p is None else float(self.obstacle_shift_m) + p.obstacle_shift_m

    @property
    def start_speed_scale(self) -> float:
        p = self.perturbation
        return float(self.speed_scale) if p is None else float(self.speed_scale) * p.speed_scale


@dataclasses.dataclass(frozen=True)
class Result:
    f: float  # nan when failed
    terms: dict[str, float]  # the style terms of g and "delta_theta"
    failed: bool
    reason: str | None
    steps: int  # footfalls completed
    sim_time_s: float
    distance_m: float
    step_lengths_m: tuple[float, ...]
    measures: dict = dataclasses.field(default_factory=dict)  # what the completion checks measured
    walked_on: int | None = None  # footfalls past the window that kept the rules (extra_footfalls > 0)
    status: kn.Status = kn.Status.DONE  # how the simulation ended (a run that ended DONE may still fail the task)

    @property
    def g(self) -> float:
        return sum(v for k, v in self.terms.items() if k != "delta_theta")

    def public(self) -> dict:
        return {"f": None if self.failed else self.f, "terms": self.terms, "failed": self.failed,
                "reason": self.reason, "steps": self.steps, "sim_time_s": self.sim_time_s,
                "distance_m": self.distance_m, "step_lengths_m": list(self.step_lengths_m),
                "measures": self.measures, "walked_on": self.walked_on, "status": self.status.name.lower()}


class Evaluator(Protocol):
    def evaluate(self, task: Task | str, candidates: Sequence[Candidate]) -> list[Result]:
        """One result per candidate, in order."""


BACKPACK = "backpack"  # the geom a backpack load adds to the torso
BACKPACK_HALF_M = (0.06, 0.14, 0.13)  # its box's half sizes (a 12 × 28 × 26 cm pack)
BACKPACK_POS_M = (-0.18, 0.0, 0.3)  # its centre in the torso's frame: on the back, between the shoulder blades


def add_backpack(spec: mujoco.MjSpec, kg: float) -> None:
    """Strap a `kg` load to the torso's back: a box of that mass in the torso's body (so it moves
    with the torso and adds to its inertia), that touches nothing (contype and conaffinity 0: a
    fall is decided by the torso and head, as without it)."""
    torso = spec.body("torso")
    torso.add_geom(name=BACKPACK, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(BACKPACK_HALF_M), pos=list(BACKPACK_POS_M),
                   mass=float(kg), contype=0, conaffinity=0, rgba=[0.55, 0.35, 0.2, 1.0])


def scene_spec(task_name: str, character_name: str, gamma: float, shift_m: float = 0.0,
               friction_scale: float = 1.0, mass_scales: tuple[tuple[str, float], ...] = (),
               backpack_kg: float = 0.0, *, physics: Physics | None = None) -> mujoco.MjSpec:
    """The scene of a task at gamma, as a fresh MjSpec: the character and the task's world on the
    task's model (`Task.physics`; `physics` instead where given: the bench's comparisons), its
    surfaces' friction and the character's segment masses scaled as a perturbation says, and a
    backpack of `backpack_kg` on the torso (none at 0)."""
    task = get_task(task_name, character_name)
    spec = get_character(character_name).make_spec()
    task.build_scene(spec, gamma, layout(character_name, shift_m))
    (task.physics if physics is None else physics).apply(spec)
    if friction_scale != 1.0 or mass_scales:
        perturb.apply_to_spec(spec, character_name, friction_scale, mass_scales)
    if backpack_kg > 0:
        add_backpack(spec, backpack_kg)
    return spec


@functools.lru_cache(maxsize=1024)
def scene_model(task_name: str, character_name: str, gamma: float, shift_m: float = 0.0,
                friction_scale: float = 1.0, mass_scales: tuple[tuple[str, float], ...] = (),
                backpack_kg: float = 0.0, *, physics: Physics | None = None) -> mujoco.MjModel:
    """The compiled scene of a task at gamma (one model per gamma keeps contacts exact), and
    per perturbed friction and masses and per backpack (and per model, `scene_spec`'s `physics`)."""
    return scene_spec(task_name, character_name, gamma, shift_m, friction_scale, mass_scales, backpack_kg,
                      physics=physics).compile()


def _scene_args(c: Candidate) -> tuple:
    """scene_spec's / scene_model's arguments after the names for a candidate: gamma, the
    obstacle's shift, then only what differs from the plain scene (so a candidate whose
    perturbation leaves the model alone shares the unperturbed one's cache entry)."""
    key = c.perturbation.model_key if c.perturbation is not None else ()
    if float(c.friction_scale) != 1.0:  # the candidate's own friction, a perturbation's on top
        friction, masses = (key[0], key[1]) if key else (1.0, ())
        key = (float(c.friction_scale) * friction, masses)
    if float(c.backpack_kg) > 0:
        friction, masses = (key[0], key[1]) if key else (1.0, ())
        key = (friction, masses, float(c.backpack_kg))
    return (float(c.gamma), c.shift_m, *key)


def candidate_spec(task_name: str, character_name: str, c: Candidate) -> mujoco.MjSpec:
    """The scene a candidate runs in, as a fresh MjSpec (what a renderer dresses)."""
    return scene_spec(task_name, character_name, *_scene_args(c))


def candidate_model(task_name: str, character_name: str, c: Candidate, *, physics: Physics | None = None
                    ) -> mujoco.MjModel:
    """The compiled scene a candidate runs in: one cached model per distinct scenario (`physics`
    passed only where given, so the cache holds one entry per scene whoever asks for it)."""
    if physics is None:
        return scene_model(task_name, character_name, *_scene_args(c))
    return scene_model(task_name, character_name, *_scene_args(c), physics=physics)


@functools.cache
def layout(character_name: str, shift_m: float = 0.0) -> Layout:
    return Layout(tuple(x + shift_m for x in simulation.nominal_footfalls_x(character_name)))


def episode_inputs(task: Task, candidates: Sequence[Candidate], character_name: str | None = None, *,
                   physics: Physics | None = None) -> simulation.EpisodeInputs:
    """The simulations of candidates on the task's model (`physics` instead where given)."""
    character_name = _check_character(task, character_name)
    character = get_character(character_name)
    nominal = task.nominal_table(character)
    models, rows, tables = [], [], []
    for c in candidates:
        model = candidate_model(task.name, character_name, c, physics=physics)
        models.append(model)
        lay = layout(character_name, c.shift_m)
        extra = int(c.extra_footfalls)
        row = kn.open_ended_params(1, t_max_s=task.horizon_s + _EXTRA_FOOTFALL_S * extra)[0]
        row[kn.P_N_WARM] = task.n_warm
        row[kn.P_N_TASK] = task.n_task
        row[kn.P_N_ACTIVE] = task.n_active
        row[kn.P_INVOKE_ON_HAND] = float(task.invoke_on_hand)
        goal, scene = task.goal, completion_scene(task, character_name, float(c.gamma), lay)
        row[kn.P_REGION_X] = completion.region_centre_x(goal, scene)
        row[kn.P_N_REGION] = goal.n_region
        # the window covers region_m along the ground: horizontally region_m cos(slope), less a footfall's slack
        row[kn.P_REGION_DX] = goal.region_m * math.cos(scene.slope_rad) - 1e-6 if goal.region_m else 0.0
        row[kn.P_N_EXTRA] = extra
        row[kn.P_HANDS_FREE] = float(goal.hands_free)
        row[kn.P_MAX_BODY_IMPULSE] = task.max_body_impulse_ns
        for key, value in task.scene_row(float(c.gamma), lay).items():
            row[key] = value
        p = c.perturbation
        if p is not None and p.pushes:
            row[kn.P_PUSH_FOOTFALL] = p.push_footfall
            row[kn.P_PUSH_FORCE] = p.push_force_n
            row[kn.P_PUSH_S] = p.push_s
        rows.append(row)
        tables.append(task.table(nominal, np.asarray(c.theta, dtype=float)))
    return simulation.EpisodeInputs(
        character=character, models=models, nominal=nominal,
        modified=np.asarray(tables).reshape(len(candidates), *nominal.shape),
        params=np.asarray(rows).reshape(len(candidates), kn.N_PARAMS),
        speed_scale=np.array([c.start_speed_scale for c in candidates], dtype=float))


_EXTRA_FOOTFALL_S = 1.0  # time allowed per footfall past the window


def completion_scene(task: Task, character_name: str, gamma: float, lay: Layout) -> completion.Scene:
    """The geometry the completion checks of `task` at gamma need."""
    character = get_character(character_name)
    walk = simulation.nominal_walk(character_name)
    return completion.Scene(
        region_x=float(task.region_x(gamma, lay)), gamma=gamma,
        slope_rad=float(task.slope_rad(gamma)), left_start_x=gait.start_state(character_name).left_foot_x,
        nominal_stride_m=walk.stride_m, nominal_speed_m_s=walk.speed_m_s, flat_land_z_m=walk.land_z_m,
        foot_half_m=character.foot_half_length_m)


@functools.lru_cache(maxsize=64)
def _load_joints(task_name: str, character_name: str) -> tuple[list[str], list[float]]:
    """The torque-checked joints of a task's scene, and their limits."""
    joints = kn.load_joints(scene_model(task_name, character_name, 0.0))
    limits = get_character(character_name).torque_limits_nm
    return joints, [_joint_limit(j, limits) for j in joints]


@functools.lru_cache(maxsize=64)
def _prop_qpos(task_name: str, character_name: str, joint: str) -> int:
    model = scene_model(task_name, character_name, 0.0)
    return int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def _check_character(task: Task, character_name: str | None) -> str:
    if character_name is not None and get_character(character_name).name != task.character:
        raise ValueError(f"task {task.name} is {task.character}'s, not {character_name}'s")
    return task.character


def _task(task: Task | str, character: str) -> Task:
    """A task given by name is this character's; a Task object carries its own."""
    return get_task(task, character) if isinstance(task, str) else task


def score(task: Task, candidates: Sequence[Candidate], episodes: simulation.Episodes) -> list[Result]:
    """Objective results from finished episodes: a run that does not complete the task
    (`stepstone.completion`) fails with the reason; one that does gets its style terms."""
    theta0 = task.theta0()
    joints, limits = _load_joints(task.name, task.character)
    prop = _prop_qpos(task.name, task.character, task.goal.prop_joint) if task.goal.prop_joint else -1
    out = []
    for i, c in enumerate(candidates):
        status = int(episodes.status[i])
        rec = episodes.records[i]
        k0 = int(episodes.invoked[i])
        steps = int(episodes.steps[i])
        lengths = tuple(float(x) for x in rec[: min(steps, kn.MAX_STEPS), kn.R_LEN])
        lay = layout(task.character, c.shift_m)
        scene = completion_scene(task, task.character, float(c.gamma), lay)
        travel = float(episodes.final_qpos[i, prop] - episodes.start_qpos[i, prop]) if prop >= 0 else 0.0
        verdict = completion.check(
            task.goal, scene, status=status, rec=rec, k0=k0, steps=steps, window_end=int(episodes.window_end[i]),
            fail_t=float(episodes.end_time_s[i]), fail_what=int(episodes.fail_what[i]),
            summary=episodes.summary[i], joints=joints, limits=limits, prop_travel_m=travel,
            n_extra=int(c.extra_footfalls))
        failed, reason, terms = not verdict.passed, verdict.reason, {}
        if not failed:
            terms = task.style(rec, k0, float(c.gamma))
            if not all(math.isfinite(v) for v in terms.values()):
                failed, reason = True, kn.STATUS_REASON[kn.DIVERGED]
        if failed:
            f = math.nan
            terms = {}
        else:
            d = np.asarray(c.theta, dtype=float) - theta0
            # an exactly rounded sum, not BLAS's dot (whose kernels, and last bits, differ by CPU):
            # the same candidate scores the same on every machine
            terms["delta_theta"] = task.w_theta * math.fsum(d * d)
            f = float(sum(terms.values()))
        out.append(Result(f=f, terms=terms, failed=failed, reason=reason, steps=steps,
                          sim_time_s=float(episodes.end_time_s[i]),
                          distance_m=float(episodes.distance_m[i]), step_lengths_m=lengths,
                          measures=verdict.measures, walked_on=verdict.walked_on, status=kn.Status(status)))
    return out


def inspect(task: Task, gamma: float, theta: Sequence[float], *,
            extra_footfalls: int = completion.WALK_ON_FOOTFALLS) -> dict:
    """One controller examined: the completion checks with what they measured, the torque each
    joint carried (motor + stop, filtered) against its limit, the non-foot contact with the
    scene per body (and the legs' push on each other where they collide), the deepest
    penetration, every footfall, and the footfalls it keeps walking past the scored window (of
    `extra_footfalls`)."""
    gamma = task.check_gamma(gamma)
    cand = Candidate(float(gamma), tuple(float(t) for t in theta), extra_footfalls=int(extra_footfalls))
    inputs = episode_inputs(task, [cand])
    episodes = simulation.run_episodes(inputs, record=True)
    return inspect_episode(task, cand, episodes, model=inputs.models[0])


def inspect_episode(task: Task, cand: Candidate, episodes: simulation.Episodes,
                    model: mujoco.MjModel | None = None) -> dict:
    """`inspect`'s report from a finished run of one candidate (episodes row 0); with the run's
    `model` and recorded frames, also how far a planted foot turned (`gait.stance_turns_deg`, the
    3D character's: a planar foot cannot turn) and how close its legs came (`gait.legs_apart_m`)."""
    result = score(task, [cand], episodes)[0]
    rec, k0 = episodes.records[0], int(episodes.invoked[0])
    scene = completion_scene(task, task.character, float(cand.gamma), layout(task.character, cand.shift_m))
    limits = get_character(task.character).torque_limits_nm
    m = result.measures
    joints = [{"joint": j, "peak_nm": m["joint_nm"][j], "stop_nm": m["stop_nm"][j],
               "limit_nm": _joint_limit(j, limits)} for j in m.get("joint_nm", {})]
    end = int(episodes.window_end[0]) if episodes.window_end[0] >= 0 else 10**9
    footfalls = [{"index": i - k0, "foot": "left" if rec[i, kn.R_FOOT] else "right",
                  "x_m": float(rec[i, kn.R_LAND_X]), "z_m": float(rec[i, kn.R_LAND_Z]),
                  "t_s": float(rec[i, kn.R_TIME]), "step_m": float(rec[i, kn.R_LEN]), "scored": k0 <= i < end,
                  "slip_m": float(rec[i, kn.R_SLIP]), "penetration_m": float(rec[i, kn.R_PEN])}
                 for i in range(int(episodes.steps[0]))]
    return {"task": task.name, "character": task.character, "gamma": float(cand.gamma), "done": not result.failed,
            "reason": result.reason, "f": None if result.failed else result.f, "terms": result.terms,
            "goal": task.goal.public(), "region_x_m": scene.region_x if math.isfinite(scene.region_x) else None,
            "checks": {k: v for k, v in m.items() if k not in ("joint_nm", "stop_nm", "contact_impulse_ns")},
            "joints": joints, "contact_impulse_ns": m.get("contact_impulse_ns", {}),
            "max_penetration_m": m.get("max_penetration_m"),
            "walked_on": result.walked_on if not result.failed else 0, "of": int(cand.extra_footfalls),
            "planted_foot_turn_deg": _planted_foot_turn(task, model, episodes),
            "legs_apart_m": _legs_apart(task, model, episodes), "footfalls": footfalls}


def _planted_foot_turn(task: Task, model: mujoco.MjModel | None, episodes: simulation.Episodes) -> dict | None:
    """A planted foot's turn about the vertical per stance over the whole run, median and largest
    (degrees); None for the planar character or without the run's frames."""
    if model is None or episodes.frames is None or get_character(task.character).planar:
        return None
    turns = gait.stance_turns_deg(model, episodes.frames[0])
    return {"median": float(np.median(turns)), "max": float(turns.max()), "stances": int(turns.size)} \
        if turns.size else None


def _legs_apart(task: Task, model: mujoco.MjModel | None, episodes: simulation.Episodes) -> dict | None:
    """How close the legs came over the whole run (`gait.legs_apart_m`): the least distance
    (negative: one leg inside the other) and in how many of the recorded frames one was deeper
    inside the other than a contact may sink (`completion.MAX_PENETRATION_M`: legs that collide
    press into each other a few millimetres, as a sole into the floor); None for the planar
    character (its legs pass each other in one plane) or without frames."""
    if model is None or episodes.frames is None or get_character(task.character).planar:
        return None
    apart = gait.legs_apart_m(model, episodes.frames[0])
    inside = int((apart < -completion.MAX_PENETRATION_M).sum())
    return {"least": float(apart.min()), "overlapping_frames": inside, "frames": int(apart.size)} \
        if apart.size else None


def _joint_limit(joint: str, limits: dict[str, float]) -> float:
    """The limit of a joint named side_kind (r_hip -> hip, waist -> waist)."""
    kind = joint.split("_", 1)[1] if joint[:2] in ("r_", "l_") else joint
    return float(limits[kind])


def _layout(model: mujoco.MjModel) -> tuple:
    """What models stepped in one MuJoCo batch must share."""
    return (model.nq, model.nv, model.nu, model.nbody, model.ngeom, model.nsensordata, model.nuserdata)


class BatchedEvaluator:
    """Steps up to `max_batch` candidates at once on `nthread` threads.

    A task given as a `Task` runs with its own character; `character` is the
    one a task given by name means."""

    def __init__(self, *, character: str = "planar", max_batch: int = 64, nthread: int = 1):
        self.character = character
        self.max_batch = max_batch
        self.nthread = nthread
        self.evaluations = 0
        self.sim_steps = 0

    def evaluate(self, task: Task | str, candidates: Sequence[Candidate]) -> list[Result]:
        """Candidates whose models share a layout step together (a MuJoCo batch needs one; a
        backpack adds a geom), in chunks of `max_batch`; results in the candidates' order (each
        simulation is independent of its batch, so the grouping changes no result)."""
        task = _task(task, self.character)
        groups: dict[tuple, list[int]] = {}
        for i, c in enumerate(candidates):
            groups.setdefault(_layout(candidate_model(task.name, task.character, c)), []).append(i)
        out: list[Result | None] = [None] * len(candidates)
        for idx in groups.values():
            for start in range(0, len(idx), self.max_batch):
                mine = idx[start: start + self.max_batch]
                chunk = [candidates[i] for i in mine]
                episodes = simulation.run_episodes(episode_inputs(task, chunk), nthread=self.nthread)
                self.sim_steps += episodes.sim_steps
                for i, r in zip(mine, score(task, chunk, episodes), strict=True):
                    out[i] = r
        self.evaluations += len(candidates)
        return out


class SerialEvaluator:
    """The reference evaluator: one plain MjData loop per candidate."""

    def __init__(self, *, character: str = "planar"):
        self.character = character
        self.evaluations = 0

    def evaluate(self, task: Task | str, candidates: Sequence[Candidate]) -> list[Result]:
        task = _task(task, self.character)
        inputs = episode_inputs(task, list(candidates))
        self.evaluations += len(candidates)
        return score(task, list(candidates), simulation.run_serial(inputs))
