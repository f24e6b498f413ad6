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

from stepstone import gait, simulation
from stepstone.characters import get_character
from stepstone.characters import planar_simbicon as ps
from stepstone.tasks import Layout, Task, get_task


@dataclasses.dataclass(frozen=True)
class Candidate:
    gamma: float
    theta: tuple[float, ...]  # in the task's parameter order
    speed_scale: float = 1.0  # start velocity multiplier (robustness checks)
    obstacle_shift_m: float = 0.0  # moves the task's obstacle along x (robustness checks)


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

    @property
    def g(self) -> float:
        return sum(v for k, v in self.terms.items() if k != "delta_theta")

    def public(self) -> dict:
        return {"f": None if self.failed else self.f, "terms": self.terms, "failed": self.failed,
                "reason": self.reason, "steps": self.steps, "sim_time_s": self.sim_time_s,
                "distance_m": self.distance_m, "step_lengths_m": list(self.step_lengths_m)}


class Evaluator(Protocol):
    def evaluate(self, task: Task | str, candidates: Sequence[Candidate]) -> list[Result]:
        """One result per candidate, in order."""


@functools.lru_cache(maxsize=1024)
def scene_model(task_name: str, character_name: str, gamma: float, shift_m: float = 0.0) -> mujoco.MjModel:
    """The compiled scene of a task at gamma (one model per gamma keeps contacts exact)."""
    task = get_task(task_name, character_name)
    spec = get_character(character_name).make_spec()
    task.build_scene(spec, gamma, layout(character_name, shift_m))
    return spec.compile()


@functools.cache
def layout(character_name: str, shift_m: float = 0.0) -> Layout:
    return Layout(tuple(x + shift_m for x in gait.nominal_footfalls_x(character_name)))


def episode_inputs(task: Task, candidates: Sequence[Candidate], character_name: str | None = None
                   ) -> simulation.EpisodeInputs:
    character_name = _check_character(task, character_name)
    character = get_character(character_name)
    nominal = task.nominal_table(character)
    models, rows, tables = [], [], []
    for c in candidates:
        model = scene_model(task.name, character_name, float(c.gamma), float(c.obstacle_shift_m))
        models.append(model)
        lay = layout(character_name, float(c.obstacle_shift_m))
        row = gait.open_ended_params(1, t_max_s=task.horizon_s)[0]
        row[ps.P_N_WARM] = task.n_warm
        row[ps.P_N_TASK] = task.n_task
        row[ps.P_N_ACTIVE] = task.n_active
        row[ps.P_INVOKE_ON_HAND] = float(task.invoke_on_hand)
        for key, value in task.scene_row(float(c.gamma), lay).items():
            row[key] = value
        rows.append(row)
        tables.append(task.table(nominal, np.asarray(c.theta, dtype=float)))
    return simulation.EpisodeInputs(
        character=character, models=models, nominal=nominal,
        modified=np.asarray(tables).reshape(len(candidates), *nominal.shape),
        params=np.asarray(rows).reshape(len(candidates), ps.N_PARAMS),
        speed_scale=np.array([c.speed_scale for c in candidates], dtype=float))


def _check_character(task: Task, character_name: str | None) -> str:
    if character_name is not None and get_character(character_name).name != task.character:
        raise ValueError(f"task {task.name} is {task.character}'s, not {character_name}'s")
    return task.character


def _task(task: Task | str, character: str) -> Task:
    """A task given by name is this character's; a Task object carries its own."""
    return get_task(task, character) if isinstance(task, str) else task


def score(task: Task, candidates: Sequence[Candidate], episodes: simulation.Episodes) -> list[Result]:
    """Objective results from finished episodes."""
    theta0 = task.theta0()
    out = []
    for i, c in enumerate(candidates):
        status = int(episodes.status[i])
        rec = episodes.records[i]
        k0 = int(episodes.invoked[i])
        steps = int(episodes.steps[i])
        lengths = tuple(float(x) for x in rec[: min(steps, ps.MAX_STEPS), ps.R_LEN])
        reason = ps.STATUS_REASON.get(status, "stalled")
        terms: dict[str, float] = {}
        if status == ps.DONE:
            heights = rec[:, ps.R_H_EDGE]
            missing = np.isnan(heights)
            heights[missing] = rec[missing, ps.R_LAND_Z]  # never passed the edge: its landing height
            terms = task.style(rec, k0, float(c.gamma))
            if task.min_speed_m_s > 0:
                a, b = k0 + 1, k0 + task.n_task - 1
                dt = rec[b, ps.R_TIME] - rec[a, ps.R_TIME]
                speed = (rec[b, ps.R_LAND_X] - rec[a, ps.R_LAND_X]) / dt if dt > 0 else 0.0
                if speed < task.min_speed_m_s:
                    status, reason = ps.STALLED, "stalled (stopped walking forward)"
            slips = rec[k0: k0 + task.n_task, ps.R_SLIP]
            if status == ps.DONE and task.max_slip_m and slips.max() > task.max_slip_m:
                status, reason = ps.FELL, f"slipped (a stance foot slid {slips.max():.3f} m)"
            if status == ps.DONE and not all(math.isfinite(v) for v in terms.values()):
                status, reason = ps.DIVERGED, ps.STATUS_REASON[ps.DIVERGED]
        failed = status != ps.DONE
        if failed:
            f = math.nan
        else:
            d = np.asarray(c.theta, dtype=float) - theta0
            terms["delta_theta"] = float(task.w_theta * d @ d)
            f = float(sum(terms.values()))
            reason = None
        out.append(Result(f=f, terms=terms, failed=failed, reason=reason, steps=steps,
                          sim_time_s=float(episodes.end_time_s[i]),
                          distance_m=float(episodes.distance_m[i]), step_lengths_m=lengths))
    return out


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
        task = _task(task, self.character)
        out: list[Result] = []
        for start in range(0, len(candidates), self.max_batch):
            chunk = list(candidates[start: start + self.max_batch])
            inputs = episode_inputs(task, chunk)
            episodes = simulation.run_episodes(inputs, nthread=self.nthread)
            self.sim_steps += episodes.sim_steps
            out.extend(score(task, chunk, episodes))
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
