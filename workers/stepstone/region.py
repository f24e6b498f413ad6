"""Multidimensional continuation: one skill over a region of task space (the paper's first item
of future work).

A region is a box over two axes of a task: its gamma (the first axis: STEPUP's height, HILL's
slope) and one of its further axes (`Task.axes`: STEPUP's step edge, HILL's friction). It is
covered by a *family of 1-D continuation paths*, each along one axis at a fixed value of the
other (its *line*), run by the ordinary methods (STOC2, HYBRID, CMA, ...) on an ordinary
`Problem`:

* `ribs` (the default): a spine, the task's own continuation along gamma at the axis's value0,
  then, at spine points about `rib_spacing` apart, a rib along the axis from value0 to each end
  of the box, warm-started from that spine point's controller (which does the task there). A
  rib's later points warm-start from its earlier ones, as any continuation does.
* `lines`: separate 1-D paths along gamma from theta0, one per axis value on a grid of the
  axis's delta: what running separate 1-D jobs for the same coverage costs.

theta(gamma, value) is linear between the two lines around the point, defined where both reach
it (a ribs family run with a `gamma_margin`: the controller of the line before the point, nearer
gamma0, which the margin made cover it — the one right before, or one farther back within the
margin where that one does not reach the point's value; `interpolation_for`), each line's own
path interpolated as a 1-D path is (`Path.theta_at`); on a line it is that line's controller (at
a path point, the stored one).

A region runs one sub-run at a time, one continuation step per `step()`, each step's batch one
evaluator call (so Ray spreads it). Its checkpoint holds the finished sub-runs' paths and the
running one's method checkpoint; `Region(spec, evaluator, checkpoint=)` carries on bit for bit.
Seeds: sub-run k runs with `sub_seed(seed, k)`, so no sub-run's draws depend on another's.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from stepstone import tasks
from stepstone.errors import InvalidInput
from stepstone.methods import Outcome, Path, PathPoint, Problem, StopReason, get_method
from stepstone.runspec import (
    MAX_BUDGET,
    MAX_SEED,
    InvalidRun,
    RobustOptions,
    canonical_character,
    canonical_method,
    gamma_problem,
)

SCHEMA = "stepstone.region/1"
CHECKPOINT_SCHEMA = "stepstone.region-checkpoint/1"
STRATEGIES = ("ribs", "lines")
MAX_LINES = 64  # ribs or lines in one region
MAX_REFINE = 3  # rounds of refinement
_FROZEN = ConfigDict(extra="forbid", frozen=True)


class RegionSpec(BaseModel):
    """A 2-D continuation run: the box [gamma0, gamma_target] x axis_range of a task, covered by
    one method's 1-D paths."""

    model_config = _FROZEN
    task: str = Field(..., min_length=1, max_length=32, examples=["STEPUP"])
    character: str = Field("planar", min_length=1, max_length=32)
    method: str = Field("STOC2", min_length=1, max_length=16)
    axis: str = Field(..., min_length=1, max_length=32, description="the task's further axis (Task.axes)",
                      examples=["edge"])
    axis_range: tuple[float, float] = Field(..., description="the box along the axis: [low, high], around its value0")
    gamma_target: float | None = Field(None, strict=True, allow_inf_nan=False,
                                       description="the box along gamma: gamma0 to this (default: the task's target)")
    strategy: Literal["ribs", "lines"] = Field("ribs", description="how the region is covered (see stepstone.region)")
    rib_spacing: float | None = Field(None, gt=0, strict=True, allow_inf_nan=False,
                                      description="ribs: gamma between ribs (default: 5 of the task's steps)")
    spine_budget: int = Field(2000, ge=1, le=MAX_BUDGET, strict=True,
                              description="evaluations of the spine (ribs) or of each line (lines)")
    rib_budget: int = Field(300, ge=1, le=MAX_BUDGET, strict=True, description="evaluations of each rib")
    refine: int = Field(0, ge=0, le=MAX_REFINE, strict=True,
                        description="ribs: rounds of refinement; each probes theta(gamma, value) at the cell "
                                    "centres and adds ribs inside the gamma cells where one fails")
    extend_ribs: bool = Field(False, strict=True,
                              description="ribs: every refinement round also continues each rib that spent its "
                                          "budget short of the box's edge, from its last controller, with "
                                          "another rib_budget")
    batch_size: int = Field(16, ge=1, le=256, strict=True)
    seed: int = Field(0, ge=0, le=MAX_SEED, strict=True)
    gamma_margin: float = Field(0.0, ge=0, strict=True, allow_inf_nan=False,
                                description="every candidate must also do the task this much farther along "
                                            "gamma (same theta, same axis value), so a stored controller "
                                            "works from its own gamma to gamma + margin (0: off)")
    robust: RobustOptions | None = Field(None, description="robust evaluation of every sub-run's candidates, as "
                                                            "a run's (each sub-run draws its scenarios from its "
                                                            "own seed), and each must also do the task in the "
                                                            "unperturbed scene")

    @classmethod
    def build(cls, **fields) -> RegionSpec:
        try:
            return cls(**fields)
        except ValidationError as err:
            raise InvalidRun([(tuple(e["loc"]), e["msg"]) for e in err.errors()]) from None

    def check(self, *, max_budget: int = MAX_BUDGET) -> RegionSpec:
        """The spec with canonical names and defaults resolved, or InvalidRun naming every field.
        The character, method and target follow a run spec's rules (`runspec`'s shared checks);
        `max_budget` caps each sub-run's budget as a run's (a server's STEPSTONE_MAX_BUDGET)."""
        from stepstone.tasks import get_task

        problems: list[tuple[tuple, str]] = []
        fixed: dict = {}
        character, problem = canonical_character(self.character)
        if problem:
            problems.append((("character",), problem))
        fixed["character"] = character
        method, problem = canonical_method(self.method)
        if problem:
            problems.append((("method",), problem))
        fixed["method"] = method
        cap = min(int(max_budget), MAX_BUDGET)
        problems += [((name,), f"must be at most {cap} evaluations") for name in ("spine_budget", "rib_budget")
                     if getattr(self, name) > cap]
        try:
            task = get_task(self.task, character)
        except InvalidInput as err:
            raise InvalidRun([*problems, (("task",), str(err))]) from None
        fixed["task"] = task.name
        try:
            axis = task.axis(self.axis)
            fixed["axis"] = axis.name
        except InvalidInput as err:
            raise InvalidRun([*problems, (("axis",), str(err))]) from None
        lo, hi = self.axis_range
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            problems.append((("axis_range",), "must be two finite numbers, low <= high"))
        elif not (axis.lower <= lo <= axis.value0 <= hi <= axis.upper) or lo == hi:
            problems.append((("axis_range",), f"must hold {axis.name}'s value0 {axis.value0:g} and lie in "
                                              f"[{axis.lower:g}, {axis.upper:g}] {axis.unit}, low < high"))
        target = task.gamma_target if self.gamma_target is None else self.gamma_target
        if problem := gamma_problem(task, target):
            problems.append((("gamma_target",), problem))
        fixed["gamma_target"] = float(target)
        spacing = 5 * abs(task.delta_gamma) if self.rib_spacing is None else self.rib_spacing
        fixed["rib_spacing"] = float(spacing)
        if self.gamma_margin:
            lo_g, hi_g = sorted((task.gamma0, task.gamma_limit))
            ahead = float(target) + math.copysign(self.gamma_margin, task.delta_gamma)
            if not lo_g <= ahead <= hi_g:
                problems.append((("gamma_margin",), f"takes the target {float(target):g} past {task.name}'s "
                                                    f"range [{lo_g:g}, {hi_g:g}] {task.gamma_unit}"))
            if self.robust is not None:
                problems.append((("gamma_margin",), "cannot be combined with robust evaluation yet: use one"))
        if self.refine and self.strategy != "ribs":
            problems.append((("refine",), "refines ribs only: use strategy 'ribs' or refine 0"))
        if self.extend_ribs and not (self.refine and self.strategy == "ribs"):
            problems.append((("extend_ribs",), "ribs are extended by refinement rounds: use strategy 'ribs' "
                                               "with refine of 1 or more"))
        n_lines = (abs(target - task.gamma0) / spacing if self.strategy == "ribs"
                   else (hi - lo) / axis.delta) if not problems else 0
        if n_lines + 1 > MAX_LINES:
            field = "rib_spacing" if self.strategy == "ribs" else "axis_range"
            problems.append(((field,), f"asks for {math.floor(n_lines) + 1} lines; at most {MAX_LINES}"))
        if problems:
            raise InvalidRun(problems)
        return self.model_copy(update=fixed)

    def task_for(self):
        from stepstone.tasks import get_task

        return get_task(self.task, self.character)


def sub_seed(seed: int, k: int) -> int:
    """Sub-run k's seed: the spec's for the first, a distinct one for every other."""
    return int(seed) if k == 0 else (int(seed) * 1_000_003 + 7_919 * k) % MAX_SEED


@dataclasses.dataclass
class SubRun:
    """One 1-D path of the family: along `along` ("gamma" or the axis) at `at` on the other,
    from `start` with theta0 `theta0`, towards `target`."""

    role: str  # spine, rib, line, extension (a rib's continuation past where its budget ran out)
    along: str  # "gamma" or the axis's name
    at: float  # the fixed coordinate (the axis's value for a line, gamma for a rib)
    start: float
    target: float
    theta0: list[float]
    budget: int
    seed: int
    path: dict | None = None  # the finished path (stepstone.path/2, without the final report)
    checkpoint: dict | None = None  # the running method's
    round: int = 0  # 0: planned from the spine; r > 0: added by refinement round r

    def points(self) -> list[dict]:
        """Its path points so far (as stored): the finished path's, or the running method's."""
        if self.path is not None:
            return self.path["points"]
        return self.checkpoint["state"]["points"] if self.checkpoint is not None else []

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


class Region:
    """A 2-D continuation run in progress (see the module's doc)."""

    def __init__(self, spec: RegionSpec, evaluator, *, checkpoint: dict | None = None):
        self.spec = spec.check()
        self.task = self.spec.task_for()
        self.axis = self.task.axis(self.spec.axis)
        self.evaluator = evaluator
        self._method = None  # (index, Method) of the running sub-run
        self._t0, self._wall0 = time.perf_counter(), 0.0
        # refinement rounds: {"probed": [cells as the dense check gives them, with the two lines
        # that bracketed each], "added": [gammas of new ribs]}
        self.rounds: list[dict] = []
        if checkpoint is None:
            self.subruns: list[SubRun] = self._first_subruns()
            self.planned = self.spec.strategy == "lines"
        else:
            if checkpoint.get("schema") != CHECKPOINT_SCHEMA:
                raise InvalidInput(f"not a region checkpoint (schema {checkpoint.get('schema')!r})")
            if RegionSpec.model_validate(checkpoint["spec"]).check() != self.spec:
                raise InvalidInput("the checkpoint belongs to another region spec")
            self.subruns = [SubRun(**s) for s in checkpoint["subruns"]]
            self.planned = bool(checkpoint["planned"])
            self.rounds = list(checkpoint.get("rounds", []))
            self._wall0 = float(checkpoint["wall_s"])

    # --- the family

    def _first_subruns(self) -> list[SubRun]:
        s, t, a = self.spec, self.task, self.axis
        theta0 = [float(x) for x in t.theta0()]
        if s.strategy == "ribs":
            return [SubRun("spine", "gamma", a.value0, t.gamma0, s.gamma_target, theta0, s.spine_budget, s.seed)]
        lo, hi = s.axis_range
        n = int(math.floor((hi - lo) / a.delta + 1e-9))
        values = sorted({round(lo + i * a.delta, 12) for i in range(n + 1)} | {float(hi), a.value0})
        return [SubRun("line", "gamma", v, t.gamma0, s.gamma_target, theta0, s.spine_budget, sub_seed(s.seed, k))
                for k, v in enumerate(values)]

    def _plan_ribs(self, spine: Path) -> None:
        """Ribs at the spine points nearest every rib_spacing (and its last point), each way."""
        s, t = self.spec, self.task
        gammas = [p.gamma for p in spine.points]
        chosen: list[int] = []
        n = int(math.floor(t.advance(spine.gamma_reached) / s.rib_spacing + 1e-9))
        for k in range(n + 1):
            u = t.gamma0 + math.copysign(k * s.rib_spacing, t.delta_gamma)
            # the last point at the nearest gamma (a refined point replaces the one before it)
            i = min(range(len(gammas)), key=lambda j: (abs(gammas[j] - u), -j))
            if i not in chosen:
                chosen.append(i)
        if len(gammas) - 1 not in chosen:
            chosen.append(len(gammas) - 1)
        for i in sorted(chosen):
            self._add_ribs(spine, spine.points[i], 0)
        self.planned = True

    def _add_ribs(self, spine: Path, p: PathPoint, round_: int) -> None:
        """A rib each way along the axis from spine point p, warm-started from its controller."""
        s, a = self.spec, self.axis
        theta = [float(x) for x in p.vector(spine.parameter_names)]
        for end in (s.axis_range[1], s.axis_range[0]):
            if end != a.value0:
                k = len(self.subruns)
                self.subruns.append(SubRun("rib", a.name, p.gamma, a.value0, end, theta, s.rib_budget,
                                           sub_seed(s.seed, k), round=round_))

    def _spine(self) -> Path | None:
        sub = next((x for x in self.subruns if x.role == "spine"), None)
        return None if sub is None or sub.path is None else Path.from_json(sub.path)

    @property
    def refined(self) -> bool:
        """No refinement round is left to run (none asked, all run, or the last one added nothing)."""
        return (self.spec.strategy != "ribs" or len(self.rounds) >= self.spec.refine
                or bool(self.rounds and not self.rounds[-1]["added"] and not self.rounds[-1].get("extended")))

    def _refine(self) -> None:
        """One refinement round: theta(gamma, value) at the centres of today's cells not probed
        before (one batch), then, in every gamma cell where a centre the family reaches fails, a
        rib pair at the spine point nearest the cell's middle (strictly inside it, on no line yet);
        with `extend_ribs`, also an extension of every rib that spent its budget short of its end."""
        s, t, a = self.spec, self.task, self.axis
        fam = self.family()

        def key(g, v):  # a verdict holds while the same two lines bracket the point (the same theta)
            return g, v, fam.bracketing(g, v)

        seen = {(c["gamma"], c["value"], tuple(c["lines"])): c for r in self.rounds for c in r["probed"]}
        gs, vs = check_grid(s, t, a, splits=fam.splits)
        todo = [(g, v) for g, v in centres(gs, vs) if fam.bracketed(g, v) and key(g, v) not in seen]
        probed = [{**c, "lines": list(fam.bracketing(c["gamma"], c["value"]))}
                  for c in _verdicts(fam, t, a, todo, self.evaluator)]
        seen.update({(c["gamma"], c["value"], tuple(c["lines"])): c for c in probed})
        spine, ats = self._spine(), {ln.at for ln in fam.lines}
        added: list[float] = []
        for g0, g1 in itertools.pairwise(gs):
            mid = (g0 + g1) / 2
            if not any(not seen[key(mid, v)]["done"] for v in centres_1d(vs)
                       if fam.bracketed(mid, v) and key(mid, v) in seen):
                continue
            inside = [q for q in spine.points if min(g0, g1) < q.gamma < max(g0, g1) and q.gamma not in ats
                      and q.gamma not in added]
            if inside and len(fam.lines) + len(added) < MAX_LINES:
                q = min(inside, key=lambda q: abs(q.gamma - mid))
                self._add_ribs(spine, q, len(self.rounds) + 1)
                added.append(q.gamma)
        extended = self._extend_ribs(len(self.rounds) + 1) if s.extend_ribs else []
        self.rounds.append({"probed": probed, "added": added, "extended": extended})

    def _extend_ribs(self, round_: int) -> list[float]:
        """An extension (a sub-run on the same line, towards the same end) from the last controller
        of every finished rib or extension that stopped on its budget short of its end; the gammas
        of the lines extended."""
        s, a = self.spec, self.axis
        out: list[float] = []
        begun = {(x.at, x.start, x.target) for x in self.subruns if x.role == "extension"}
        for sub in list(self.subruns):
            if sub.role not in ("rib", "extension") or sub.path is None:
                continue
            path = Path.from_json(sub.path)
            if not path.points or path.stop_reason != StopReason.BUDGET or path.gamma_reached == sub.target:
                continue
            last = path.points[-1]
            if (sub.at, last.gamma, sub.target) in begun:  # extended already
                continue
            self.subruns.append(SubRun("extension", a.name, sub.at, last.gamma, sub.target,
                                       [float(x) for x in last.vector(path.parameter_names)], s.rib_budget,
                                       sub_seed(s.seed, len(self.subruns)), round=round_))
            out.append(sub.at)
        return out

    def problem(self, sub: SubRun) -> Problem:
        """The 1-D problem a sub-run's method sees: the task's bounds and windows, its own axis."""
        from stepstone.evaluation import Candidate

        t, a, ev, robust = self.task, self.axis, self.evaluator, self.spec.robust
        if sub.along == "gamma":
            fields = a.candidate_fields(sub.at)

            def place(g):
                return g, fields

            delta, c0 = t.delta_gamma, t.c0
        else:
            def place(v):
                return sub.at, a.candidate_fields(v)

            delta, c0 = math.copysign(a.delta, sub.target - sub.start), a.c0
        scenarios = 1
        if robust is not None:  # each point on K scenarios of its step and unperturbed, all in one call
            from stepstone import robust as robust_evaluation

            batch_fn = robust_evaluation.batch_fn(t, ev, robust, sub.seed, place=place)
            scenarios = robust_evaluation.simulations(robust)
        else:
            margin = math.copysign(self.spec.gamma_margin, t.delta_gamma)

            def batch_fn(points, step):
                cands = [Candidate(gamma, tuple(th), **extra)
                         for gamma, extra, th in ((*place(g), th) for g, th in points)]
                if not margin:
                    return _outcomes(ev.evaluate(t, cands))
                results = ev.evaluate(t, cands + [dataclasses.replace(c, gamma=c.gamma + margin) for c in cands])
                return [_with_margin(here, ahead, margin) for here, ahead in zip(results[:len(cands)],
                                                                                  results[len(cands):], strict=True)]

            scenarios = 2 if margin else 1

        return Problem(name=t.name, gamma0=sub.start, delta_gamma=delta, gamma_target=sub.target,
                       theta0=np.asarray(sub.theta0, dtype=float), lower=t.lower(), upper=t.upper(),
                       window=t.window(), c0=c0, parameter_names=t.parameter_names, batch_fn=batch_fn,
                       scenarios=scenarios, step_keyed=robust is not None)

    # --- running

    @property
    def done(self) -> bool:
        return self.planned and all(s.path is not None for s in self.subruns) and self.refined

    def _current(self):
        index = next(i for i, s in enumerate(self.subruns) if s.path is None)
        if self._method is None or self._method[0] != index:
            sub = self.subruns[index]
            cls, problem = get_method(self.spec.method), self.problem(sub)
            method = (cls.restore(problem, sub.checkpoint) if sub.checkpoint is not None
                      else cls(problem, seed=sub.seed, budget=sub.budget, batch_size=self.spec.batch_size))
            self._method = (index, method)
        return self._method

    def step(self) -> None:
        """One continuation step of the running sub-run (planning the ribs when the spine ends)."""
        if self.done:
            return
        if self.planned and all(s.path is not None for s in self.subruns):
            self._refine()
            return
        index, method = self._current()
        sub = self.subruns[index]
        method.step()
        sub.checkpoint = method.checkpoint()
        if method.done:
            path = method.path()
            path.meta["parameters"] = [p.public() for p in self.task.parameters]
            if sub.role == "extension":  # its first point is the last of the path it carries on
                path.meta["extends"] = True
            sub.path, sub.checkpoint, self._method = path.to_json(), None, None
            if sub.role == "spine":
                if path.points:
                    self._plan_ribs(path)
                else:
                    self.planned = True

    def run(self, on_step=None) -> None:
        while not self.done:
            self.step()
            if on_step is not None:
                on_step(self)

    def _count(self, key: str) -> int:
        """Evaluations or simulations: the sub-runs' and the refinement probes' (one each)."""
        return sum(int(s.path[key]) if s.path is not None else
                   int(s.checkpoint["state"][key]) if s.checkpoint is not None else 0
                   for s in self.subruns) + sum(len(r["probed"]) for r in self.rounds)

    def evaluations(self) -> int:
        return self._count("evaluations")

    def simulations(self) -> int:
        return self._count("simulations")

    def budget(self) -> int:
        """Evaluations the family may spend as far as it is planned (the ribs are planned when
        the spine ends)."""
        s = self.spec
        ribs = 2 * (int(abs(s.gamma_target - self.task.gamma0) / s.rib_spacing) + 2)
        planned = sum(r.budget for r in self.subruns) if self.planned else s.spine_budget + ribs * s.rib_budget
        # each round left may at most probe every centre and add a rib pair in every gamma cell
        # (so the cells at most double), and never more lines than MAX_LINES
        left = 0 if self.refined else self.spec.refine - len(self.rounds)
        cells, axis_cells = ribs // 2, len(check_grid(s, self.task, self.axis)[1]) - 1
        extra = 0
        for _ in range(max(0, left)):
            extra += cells * axis_cells + 2 * min(cells, MAX_LINES) * s.rib_budget
            if s.extend_ribs:  # at most every rib of every line extended
                extra += 2 * min(2 * cells + 1, MAX_LINES) * s.rib_budget
            cells *= 2
        return planned + extra

    def wall_s(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    def checkpoint(self) -> dict:
        return {"schema": CHECKPOINT_SCHEMA, "spec": self.spec.model_dump(mode="json"), "planned": self.planned,
                "wall_s": self.wall_s(), "subruns": [s.to_json() for s in self.subruns], "rounds": self.rounds}

    def map_points(self) -> list[dict]:
        """Every controller the region holds so far, finished sub-runs and the running one's points
        alike: where it sits in the box (gamma, value), its f, its kind, the sub-run that made it
        (`sub`, `role`) and its place on that sub-run's path (`i`; a refined point keeps its place and
        changes its f); in a robust region `survived`, the share of its step's K scenarios it survived
        (`robust.survived`; else None). What a live map of the region draws."""
        from stepstone import robust as robust_evaluation

        out = []
        for k, sub in enumerate(self.subruns):
            for i, q in enumerate(sub.points()):
                g, v = (q["gamma"], sub.at) if sub.along == "gamma" else (sub.at, q["gamma"])
                survived = (None if self.spec.robust is None
                            else robust_evaluation.survived(q.get("terms"), self.spec.robust))
                out.append({"sub": k, "i": i, "role": sub.role, "gamma": float(g), "value": float(v), "f": q["f"],
                            "kind": q["kind"], "evaluations": q["evaluations"], "survived": survived})
        return out

    def subrun_summary(self) -> list[dict]:
        """Per sub-run: its role, line, ends, budget and how far it got (None: not started)."""
        out = []
        for sub in self.subruns:
            pts = sub.points()
            out.append({"role": sub.role, "along": sub.along, "at": sub.at, "start": sub.start,
                        "target": sub.target, "budget": sub.budget, "finished": sub.path is not None,
                        "reached": pts[-1]["gamma"] if pts else None, "round": sub.round,
                        "stop_reason": sub.path["stop_reason"] if sub.path is not None else None})
        return out

    def refinement_summary(self) -> list[dict]:
        """Per refinement round: centres probed, how many failed, the gammas of the ribs it added."""
        return [{"round": k + 1, "probed": len(r["probed"]), "failed": sum(not c["done"] for c in r["probed"]),
                 "added": r["added"], "extended": r.get("extended", [])} for k, r in enumerate(self.rounds)]

    def gamma_reached(self) -> float | None:
        """The farthest gamma any line or the spine holds a controller at."""
        gs = [p["gamma"] for p in self.map_points()]
        if not gs:
            return None
        return max(gs) if self.task.delta_gamma > 0 else min(gs)

    def family(self) -> Family:
        return Family.from_subruns(self.spec, [s for s in self.subruns if s.path is not None and s.role != "spine"],
                                   self.axis)

    def document(self, *, check: dict | None = None, model: dict | None = None) -> dict:
        """The region as a `stepstone.region/1` document; it names the model and controller its
        paths were adapted under (`physics`, `controller`: `model`, a `tasks.model_stamp` — a job's
        recorded one, by default this version's; a half that is None is left out), and
        `Family.from_document` refuses one of another (`tasks.model_mismatch`)."""
        from stepstone import continuation

        s, t, a = self.spec, self.task, self.axis
        spine = next((x.path for x in self.subruns if x.role == "spine"), None)
        fam = self.family()
        stamp = tasks.model_stamp(t.name, s.character) if model is None else model
        return {
            "schema": SCHEMA, "spec": s.model_dump(mode="json"), "task": t.name, "character": s.character,
            **{k: stamp[k] for k in ("physics", "controller") if stamp.get(k) is not None},
            "method": s.method, "strategy": s.strategy,
            "axes": [{"name": t.gamma_name, "unit": t.gamma_unit, "field": "gamma", "from": t.gamma0,
                      "to": s.gamma_target, "delta": t.delta_gamma},
                     {**a.public(), "field": "axis", "from": s.axis_range[0], "to": s.axis_range[1]}],
            "parameters": [p.public() for p in t.parameters],
            "lines_along": fam.along, "lines": [{"at": ln.at, "paths": [p.to_json() for p in ln.paths]}
                                                for ln in fam.lines],
            "splits": list(fam.splits), "refinement": self.refinement_summary(),
            "spine": spine, "evaluations": self.evaluations(), "simulations": self.simulations(),
            "wall_s": self.wall_s(), "reached": fam.reached_summary(), "check": check,
            "versions": continuation.versions(),
        }


def _outcomes(results) -> list[Outcome]:
    return [Outcome(f=r.f, failed=r.failed, terms=r.terms, reason=r.reason) for r in results]


def _with_margin(here, ahead, margin: float) -> Outcome:
    """A candidate's outcome under a gamma margin: its own, failed where it fails there or
    `margin` farther along gamma (f is its own gamma's: the margin only gates)."""
    if here.failed or not ahead.failed:
        return _outcomes([here])[0]
    return Outcome(f=math.nan, failed=True, terms={},
                   reason=f"does the task but not {margin:+g} farther along gamma: {ahead.reason}")


# --- the covering set and theta(gamma, value)

@dataclasses.dataclass(frozen=True)
class Line:
    at: float  # its fixed coordinate
    paths: tuple[Path, ...]  # along the other coordinate, from one start (ribs: one each way)

    def covers(self, p: float) -> bool:
        return any(_on(path, p) for path in self.paths)

    def theta(self, p: float) -> np.ndarray:
        for path in self.paths:
            if _on(path, p):
                return path.theta_at(p)
        raise InvalidInput(f"{p:g} is beyond the line at {self.at:g}")


def _on(path: Path, p: float) -> bool:
    if not path.points:
        return False
    g = [q.gamma for q in path.points]
    return min(g) - 1e-12 <= p <= max(g) + 1e-12


@dataclasses.dataclass(frozen=True)
class Family:
    """The covering set: lines at fixed `at` values, each with paths along `along`."""

    along: str  # "gamma" (lines) or the axis (ribs)
    lines: tuple[Line, ...]  # sorted by at
    splits: tuple[float, ...] = ()  # the lines added by refinement: they cut the check's cells
    # how theta(gamma, value) is made between two lines (`interpolation_for`): "linear", or the
    # controller of the line nearer gamma0, which a gamma margin made cover the point
    # ("line-before-up" where the task's gamma rises, "line-before-down" where it falls)
    interpolation: str = "linear"
    margin: float = 0.0  # a margin family's gamma_margin: how far past its line each controller does the task

    @classmethod
    def from_subruns(cls, spec: RegionSpec, subs: list[SubRun], axis) -> Family:
        groups: dict[float, list[Path]] = {}
        for s in subs:
            groups.setdefault(s.at, []).append(Path.from_json(s.path))
        along = axis.name if spec.strategy == "ribs" else "gamma"
        splits = tuple(sorted({s.at for s in subs if s.round > 0 and s.role == "rib"}))
        return cls(along, tuple(Line(at, tuple(ps)) for at, ps in sorted(groups.items())), splits,
                   interpolation_for(spec), float(spec.gamma_margin))

    @classmethod
    def from_document(cls, doc: dict) -> Family:
        if doc.get("schema") != SCHEMA:
            raise InvalidInput(f"not a Stepstone region (schema {doc.get('schema')!r}, expected {SCHEMA!r})")
        try:
            spec = RegionSpec.model_validate(doc["spec"])
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidInput(f"malformed region file: {err}") from None
        changed = tasks.model_mismatch(doc, spec.task, spec.character)
        if changed is not None:
            raise InvalidInput(changed.replace(" path ", " region ", 1))
        try:
            return cls(doc["lines_along"], tuple(Line(float(ln["at"]), tuple(Path.from_json(p) for p in ln["paths"]))
                                                 for ln in doc["lines"]),
                       tuple(sorted(float(x) for x in doc.get("splits", []))), interpolation_for(spec),
                       float(spec.gamma_margin))
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidInput(f"malformed region file: {err}") from None

    def _coords(self, gamma: float, value: float) -> tuple[float, float]:
        """(the lines' coordinate, the paths' coordinate) of a point."""
        return (value, gamma) if self.along == "gamma" else (gamma, value)

    def _bracket(self, u: float) -> tuple[Line, Line, float] | None:
        ats = [ln.at for ln in self.lines]
        for i, at in enumerate(ats):
            if u == at:
                return self.lines[i], self.lines[i], 0.0
        j = int(np.searchsorted(ats, u))
        if j == 0 or j == len(ats):
            return None
        a, b = self.lines[j - 1], self.lines[j]
        return a, b, (u - a.at) / (b.at - a.at)

    def bracketing(self, gamma: float, value: float) -> tuple[float, float]:
        """The `at` of the two lines around the point (one line twice on it), which the blend
        blends; only inside the lines' span."""
        a, b, _ = self._bracket(self._coords(gamma, value)[0])
        return a.at, b.at

    def bracketed(self, gamma: float, value: float) -> bool:
        """Both lines around the point reach it (where the blend is defined; what refinement probes)."""
        u, p = self._coords(gamma, value)
        br = self._bracket(u)
        return br is not None and br[0].covers(p) and br[1].covers(p)

    def covers(self, gamma: float, value: float) -> bool:
        """theta(gamma, value) is defined: both lines around reach the point, or (a margin family)
        a line before it does (`_line_before`)."""
        if self.interpolation == "linear":
            return self.bracketed(gamma, value)
        return self._line_before(gamma, value) is not None

    def _line_before(self, gamma: float, value: float) -> tuple[Line, float] | None:
        """A margin family's line for the point, with the point's place along it: the nearest line
        before the point (nearer gamma0) that reaches its axis value — the one right before it, or
        one farther back but within the margin, whose controllers also do the task that much
        farther along gamma. None outside the lines' span (a NaN included) or where no such line reaches."""
        u, p = self._coords(gamma, value)
        ats = [ln.at for ln in self.lines]
        if not ats or not ats[0] <= u <= ats[-1]:
            return None
        down = self.interpolation == "line-before-down"
        before = [ln for ln in self.lines if (ln.at >= u if down else ln.at <= u)]
        before.sort(key=lambda ln: ln.at, reverse=not down)  # nearest first
        for k, ln in enumerate(before):
            if k > 0 and abs(u - ln.at) > self.margin + 1e-12:
                return None
            if ln.covers(p):
                return ln, p
        return None

    def theta_at(self, gamma: float, value: float) -> np.ndarray:
        """theta(gamma, value), the family's own interpolation: linear between the lines around
        the point, or (`line-before-*`) the line nearer gamma0; each line's path interpolated along
        it; InvalidInput where the family does not reach (`covers`)."""
        if self.interpolation == "linear":
            return self.blend_theta(gamma, value)
        return self.line_before_theta(gamma, value)

    def _between(self, gamma: float, value: float) -> tuple[Line, Line, float, float]:
        if not (math.isfinite(gamma) and math.isfinite(value)):
            raise InvalidInput("gamma and the axis value must be finite numbers")
        u, p = self._coords(gamma, value)
        br = self._bracket(u)
        if br is None or not (br[0].covers(p) and br[1].covers(p)):
            raise InvalidInput(f"({gamma:g}, {value:g}) is outside the region this family reached")
        return (*br, p)

    def blend_theta(self, gamma: float, value: float) -> np.ndarray:
        """Linear between the two lines around the point (on a line: its controller)."""
        a, b, w, p = self._between(gamma, value)
        if w == 0.0:
            return a.theta(p)
        return (1 - w) * a.theta(p) + w * b.theta(p)

    def line_before_theta(self, gamma: float, value: float) -> np.ndarray:
        """The controller of the line before the point, nearer gamma0 (`interpolation`
        "line-before-up": a lower gamma's, "line-before-down": a higher's, as the task's gamma rises
        or falls; `_line_before`: the nearest that reaches the point's axis value, within the margin
        where it is not the one right before); a ribs family's only (its lines sit at gammas)."""
        if self.along == "gamma":
            raise InvalidInput("the line before a point is a ribs family's (lines at gammas), not a lines family's")
        if not (math.isfinite(gamma) and math.isfinite(value)):
            raise InvalidInput("gamma and the axis value must be finite numbers")
        found = self._line_before(gamma, value)
        if found is None:
            raise InvalidInput(f"({gamma:g}, {value:g}) is outside the region this family reached")
        line, p = found
        return line.theta(p)

    def nearest_line_theta(self, gamma: float, value: float) -> np.ndarray:
        """The nearer of the two lines' own controller (ties: the lower line), for comparison."""
        if not self.covers(gamma, value):
            raise InvalidInput(f"({gamma:g}, {value:g}) is outside the region this family reached")
        u, p = self._coords(gamma, value)
        a, b, w = self._bracket(u)
        return (a if w <= 0.5 else b).theta(p)

    def points(self) -> list[tuple[float, float, PathPoint]]:
        """Every stored controller as (gamma, value, point)."""
        out = []
        for ln in self.lines:
            for path in ln.paths:
                for q in path.points:
                    g, v = (q.gamma, ln.at) if self.along == "gamma" else (ln.at, q.gamma)
                    out.append((g, v, q))
        return out

    def reached_summary(self) -> list[dict]:
        """Per line, how far each of its paths got (a path an extension carried on: where the
        extension got, so a rib's line lists its two ends)."""
        out = []
        for ln in self.lines:
            ends = [p for p in ln.paths if not _continued(p, ln.paths)]
            out.append({"at": ln.at, "reached": [p.gamma_reached if p.points else None for p in ends],
                        "stop_reasons": [p.stop_reason for p in ends]})
        return out


def _continued(path: Path, paths: tuple[Path, ...]) -> bool:
    """Whether an extension among `paths` starts from `path`'s last point (its place and controller)."""
    if not path.points:
        return False
    last = path.points[-1]
    return any(q is not path and q.meta.get("extends") and q.points and q.points[0].gamma == last.gamma
               and q.points[0].theta == last.theta for q in paths)


def interpolation_for(spec: RegionSpec) -> str:
    """A family's theta(gamma, value) between two lines: linear, unless its ribs were run with a
    gamma margin — then every controller of the line nearer gamma0 also does the task `margin`
    farther along gamma, and that line's controller is the one used up to the next line."""
    if spec.gamma_margin and spec.strategy == "ribs":
        return "line-before-up" if spec.task_for().delta_gamma > 0 else "line-before-down"
    return "linear"


def check_grid(spec: RegionSpec, task, axis, *, splits=()) -> tuple[list[float], list[float]]:
    """The box's cell edges, the same for either strategy: gamma every rib_spacing, the axis
    every delta (both ends included); a refined family's added lines (`splits`) cut its gamma
    cells further, so its centres lie between the lines that now bracket them."""
    def edges(a, b, d):
        n = max(1, int(math.ceil(abs(b - a) / d - 1e-9)))
        return [a + (b - a) * i / n for i in range(n + 1)]

    lo, hi = spec.axis_range
    gs = edges(task.gamma0, spec.gamma_target, spec.rib_spacing)
    inner = [x for x in splits if min(gs[0], gs[-1]) < x < max(gs[0], gs[-1]) and x not in gs]
    gs = sorted([*gs, *inner], reverse=gs[-1] < gs[0])
    return gs, edges(lo, hi, axis.delta)


def centres_1d(edges: list[float]) -> list[float]:
    return [(a + b) / 2 for a, b in itertools.pairwise(edges)]


def centres(gs: list[float], vs: list[float]) -> list[tuple[float, float]]:
    return [(g, v) for g in centres_1d(gs) for v in centres_1d(vs)]


def _verdicts(family: Family, task, axis, points, evaluator, theta_at=None) -> list[dict]:
    """theta(gamma, value) simulated at each point (one batch): {gamma, value, done, reason}."""
    from stepstone.evaluation import Candidate

    theta_at = theta_at or family.theta_at
    if not points:
        return []
    results = evaluator.evaluate(task, [Candidate(g, tuple(theta_at(g, v)), **axis.candidate_fields(v))
                                        for g, v in points])
    return [{"gamma": g, "value": v, "done": not r.failed, "reason": r.reason}
            for (g, v), r in zip(points, results, strict=True)]


def _tally(cells: list[dict]) -> dict:
    n, reached = len(cells), [c for c in cells if c["reason"] != "not reached"]
    done = sum(c["done"] for c in cells)
    return {"reached": len(reached), "done": done, "share_done": done / n if n else 0.0,
            "share_done_of_reached": done / len(reached) if reached else 0.0}


INTERPOLATIONS = ("family", "linear", "nearest-line")
SPOT_SEED = 20_080_811  # the spot check's own draws, apart from every run's seed


def spot_points(spec: RegionSpec, task, n: int) -> list[tuple[float, float]]:
    """n points drawn uniformly over the box, the same for a spec whatever the family: where no
    line, rib or refinement probe was put on purpose."""
    rng = np.random.default_rng([SPOT_SEED, int(spec.seed)])
    lo, hi = spec.axis_range
    g = rng.uniform(min(task.gamma0, spec.gamma_target), max(task.gamma0, spec.gamma_target), n)
    v = rng.uniform(lo, hi, n)
    return [(float(a), float(b)) for a, b in zip(g, v, strict=True)]


def dense_check(family: Family, spec: RegionSpec, evaluator, *, interpolation: str = "family",
                spots: int | None = None) -> dict:
    """Does theta(gamma, value) do the task at every cell centre of the box? One batch (the
    centres and the spots below together). The share
    is over every centre (one the family does not reach counts as not done) and over the
    reached ones. `family` judges the family's own theta(gamma, value) (`Family.interpolation`);
    `linear` the blend between lines whatever the family's, and `nearest-line` the nearer line's
    own controller (no blend between lines): the alternatives it is measured against.

    `spots` (default: as many as the box's unrefined cells) points drawn at random over the box
    are judged too, apart (`spot`): a refined family chose where to add lines by its failing
    centres, the spots were never looked at."""
    if interpolation not in INTERPOLATIONS:
        raise InvalidInput(f"interpolation must be one of {', '.join(INTERPOLATIONS)}")
    theta_at = {"family": family.theta_at, "linear": family.blend_theta,
                "nearest-line": family.nearest_line_theta}[interpolation]
    spec = spec.check()
    task = spec.task_for()
    axis = task.axis(spec.axis)

    gs, vs = check_grid(spec, task, axis, splits=family.splits)
    base = check_grid(spec, task, axis)
    n_spots = (len(base[0]) - 1) * (len(base[1]) - 1) if spots is None else int(spots)
    points = centres(gs, vs)
    n_centres = len(points)
    points += spot_points(spec, task, n_spots)
    # the family's own theta is defined where it covers the point; the blend and the nearer line
    # where both lines around it reach (the same for a linear family)
    inside = family.covers if interpolation == "family" else family.bracketed
    reached = [c for c in points if inside(*c)]
    verdict = dict(zip(reached, _verdicts(family, task, axis, reached, evaluator, theta_at), strict=True))
    judged = [verdict.get((g, v)) or {"gamma": g, "value": v, "done": False, "reason": "not reached"}
              for g, v in points]

    def order(cs):
        return sorted(cs, key=lambda c: (c["gamma"], c["value"]))

    cells, spot = order(judged[:n_centres]), order(judged[n_centres:])
    return {"centres": len(cells), **_tally(cells), "cells": cells,
            "spot": {"points": len(spot), **_tally(spot), "cells": spot}}


def theta_document(doc: dict, gamma: float, value: float) -> dict:
    """The controller at (gamma, value) of a region document, by parameter name."""
    fam = Family.from_document(doc)
    names = [p["name"] for p in doc["parameters"]]
    theta = fam.theta_at(float(gamma), float(value))
    return {"task": doc["task"], "gamma": float(gamma), "axis": doc["axes"][1]["name"], "value": float(value),
            "theta": dict(zip(names, (float(x) for x in theta), strict=True))}
