"""A run, defined once: which task, character and method, the budget, the seed and
the options a user may set.

The API reads its request bodies as these (`RunSpec`, `ExperimentSpec`), the
CLI builds them from its flags, storage keeps their fields, the runner builds
the method from the stored spec, and a path document carries it. `check()` is
the one place a run is validated against its task: every problem at once, each
with its field; names come back canonical and the comparison gamma resolved.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from stepstone.errors import InvalidInput
from stepstone.methods import METHODS, Method, Outcome, Problem, get_method

MAX_BUDGET = 1_000_000  # evaluations; a server may set a lower cap (STEPSTONE_MAX_BUDGET)
MAX_SEED = 2**31 - 1
REPORT_MIN_RUNS = 32  # a robustness report's least runs (continuation.robustness_report)
MAX_REPORT_RUNS = 400

_FROZEN = ConfigDict(extra="forbid", frozen=True)
# Numbers are strict (strict=True on each field): a boolean or a string is never a number, so
# `"budget": true` or `"60"` is a 422, not 1 or 60; a float field takes an integer.


MAX_ROBUST_SCENARIOS = 32
PERTURBATION_KINDS = ("placement", "speed", "push", "friction", "mass")  # stepstone.perturb.KINDS


class RobustOptions(BaseModel):
    """Robust evaluation: every candidate runs on K scenarios of the declared perturbation
    family, the same K for every candidate of a continuation step (redrawn per step from the
    seed), and once unperturbed, which it must pass; its f combines the scenarios
    (stepstone.robust; docs/science.md#robust-evaluation)."""

    model_config = _FROZEN
    scenarios: int = Field(4, ge=1, le=MAX_ROBUST_SCENARIOS, strict=True,
                           description="K: scenarios each candidate runs on (a simulation each, and one unperturbed)")
    max_fail_share: float = Field(0.25, ge=0, lt=1, strict=True, allow_inf_nan=False,
                                  description="a candidate fails when more than this share of its scenarios fail")
    fail_penalty: float = Field(1.0, ge=0, le=1e6, strict=True, allow_inf_nan=False,
                                description="added to f per unit of the share of scenarios failed")
    magnitude: Literal["small", "large", "mixed"] = Field(
        "small", description="the family's magnitude drawn from (mixed: both)")
    kinds: tuple[Literal[PERTURBATION_KINDS], ...] | None = Field(  # type: ignore[valid-type]
        None, min_length=1, max_length=len(PERTURBATION_KINDS),
        description="the perturbation kinds drawn from (default: all five)")


class RunOptions(BaseModel):
    """Options of a run; unset ones keep the task's defaults."""

    model_config = _FROZEN
    delta_gamma: float | None = Field(None, strict=True, allow_inf_nan=False,
                                      description="continuation step (signed)")
    gamma_target: float | None = Field(None, strict=True, allow_inf_nan=False, description="where to stop")
    c0: float | None = Field(None, ge=0, le=1e6, strict=True, allow_inf_nan=False,
                             description="STOC's base reward per unit gamma")
    window_scale: float = Field(1.0, gt=0, le=10, strict=True, allow_inf_nan=False,
                                description="multiplies every parameter's window delta-theta")
    batch_size: int = Field(16, ge=1, le=256, strict=True, description="STOC draws evaluated per batch")
    robustness_runs: int = Field(16, ge=0, le=64, strict=True,
                                 description="perturbed runs scoring the final controller")
    compare_gamma: float | None = Field(None, strict=True, allow_inf_nan=False,
                                        description="gamma where final quality is compared (default: the task's)")
    robustness_report_runs: int = Field(
        0, ge=0, le=MAX_REPORT_RUNS, strict=True,
        description="runs of the per-kind robustness report of the final controller under the declared "
                    f"perturbation family (0: none; else at least {REPORT_MIN_RUNS})")
    robust: RobustOptions | None = Field(
        None, description="robust evaluation: each candidate on K perturbed scenarios (default: off)")

    @classmethod
    def from_stored(cls, options: dict[str, Any] | None) -> RunOptions:
        """From a stored job's or path's options (keys this version does not know are dropped)."""
        return cls(**{k: v for k, v in (options or {}).items() if k in cls.model_fields})


class InvalidRun(InvalidInput):
    """A run that does not check out; `problems` lists (field path, reason)."""

    def __init__(self, problems: list[tuple[tuple, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{'.'.join(str(x) for x in loc)}: {msg}" for loc, msg in problems))


class _Run(BaseModel):
    model_config = _FROZEN
    task: str = Field(..., min_length=1, max_length=32, examples=["STEPUP"])
    character: str = Field("planar", min_length=1, max_length=32)
    budget: int = Field(1000, ge=1, strict=True, json_schema_extra={"maximum": MAX_BUDGET},  # check() caps it
                        description=f"evaluations (at most {MAX_BUDGET}, or the server's lower cap)")
    seed: int = Field(0, ge=0, le=MAX_SEED, strict=True)
    options: RunOptions = Field(default_factory=RunOptions)

    @classmethod
    def build(cls, **fields):
        """As the constructor, but bad values raise InvalidRun (one line for the CLI)."""
        try:
            return cls(**fields)
        except ValidationError as err:
            raise InvalidRun([(tuple(e["loc"]), e["msg"]) for e in err.errors()]) from None

    def replace(self, **changes):
        return type(self).model_validate({**self.model_dump(), **changes})

    def _check_common(self, max_budget: int) -> tuple[list, dict]:
        """Problems with the task, character, budget and options; canonical values."""
        from stepstone.tasks import get_task

        problems: list[tuple[tuple, str]] = []
        fixed: dict[str, Any] = {}
        character, problem = canonical_character(self.character)
        if problem:
            problems.append((("character",), problem))
        else:
            fixed["character"] = character
        cap = min(int(max_budget), MAX_BUDGET)
        if self.budget > cap:
            problems.append((("budget",), f"must be at most {cap} evaluations"))
        try:
            task = get_task(self.task, fixed.get("character", "planar"))
        except InvalidInput as err:
            problems.append((("task",), str(err)))
            return problems, fixed
        fixed["task"] = task.name
        problems += [(("options", *f.split(".")), msg) for f, msg in _option_problems(task, self.options)]
        if self.options.compare_gamma is None:  # stored, so every job of an experiment compares at one gamma
            fixed["options"] = self.options.model_copy(update={"compare_gamma": task.compare_gamma})
        return problems, fixed


# --- the rules every spec shares (RunSpec, ExperimentSpec, stepstone.region.RegionSpec)

def canonical_character(name: str) -> tuple[str, str | None]:
    """(the character's canonical name, None), or ("planar", why it is unknown)."""
    from stepstone.characters import character_names

    character = str(name).lower()
    if character not in character_names():
        return "planar", f"unknown character {name!r}; known: {', '.join(character_names())}"
    return character, None


def canonical_method(name: str) -> tuple[str, str | None]:
    """(the method's canonical name, None), or (the name upper-cased, why it is unknown)."""
    key = str(name).upper()
    return key, None if key in METHODS else f"unknown method {name!r}; known: {', '.join(METHODS)}"


def gamma_problem(task, g: float) -> str | None:
    """Why g cannot be a gamma a run heads for (a target, a comparison gamma), or None."""
    lo, hi = sorted((task.gamma0, task.gamma_limit))
    if not lo <= g <= hi:
        return f"must lie in {task.name}'s range [{lo:g}, {hi:g}] {task.gamma_unit}"
    if task.advance(g) <= 0:
        return f"must lie beyond gamma0 = {task.gamma0:g}"
    return None


def _option_problems(task, o: RunOptions) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    if o.robust is not None and o.robust.kinds is not None and len(set(o.robust.kinds)) != len(o.robust.kinds):
        out.append(("robust.kinds", "must not list a kind twice"))
    if 0 < o.robustness_report_runs < REPORT_MIN_RUNS:
        out.append(("robustness_report_runs", f"must be 0 (no report) or at least {REPORT_MIN_RUNS}"))
    lo, hi = sorted((task.gamma0, task.gamma_limit))
    dg = o.delta_gamma
    if dg is not None:
        if dg == 0 or math.copysign(1, dg) != math.copysign(1, task.delta_gamma):
            out.append(("delta_gamma", f"must be nonzero with the sign of {task.name}'s ({task.delta_gamma:g})"))
        elif abs(dg) > hi - lo:
            out.append(("delta_gamma", f"is larger than {task.name}'s whole range [{lo:g}, {hi:g}]"))
    for field in ("gamma_target", "compare_gamma"):
        g = getattr(o, field)
        if g is not None and (problem := gamma_problem(task, g)):
            out.append((field, problem))
    return out


class RunSpec(_Run):
    """One continuation run: a method on a task for a character."""

    method: str = Field(..., min_length=1, max_length=16, examples=["HYBRID"])

    def check(self, *, max_budget: int = MAX_BUDGET) -> RunSpec:
        """The spec with canonical names and the comparison gamma resolved, or InvalidRun with
        every problem and its field."""
        problems, fixed = self._check_common(max_budget)
        key, problem = canonical_method(self.method)
        if problem:
            problems.append((("method",), problem))
        if problems:
            raise InvalidRun(problems)
        return self.model_copy(update={**fixed, "method": key})

    @classmethod
    def from_stored(cls, *, task: str, method: str, character: str, budget: int, seed: int,
                    options: dict | None) -> RunSpec:
        """A stored job's spec (storage keeps the fields; old rows may lack newer options)."""
        return cls(task=task, method=method, character=character, budget=budget, seed=seed,
                   options=RunOptions.from_stored(options))

    @classmethod
    def from_path_document(cls, doc: dict) -> RunSpec:
        """The spec a path document was made with."""
        if "spec" in doc:
            return cls.model_validate(doc["spec"])
        return cls.from_stored(task=doc["task"], method=doc["method"], character=doc.get("character", "planar"),
                               budget=doc["budget"], seed=doc["seed"], options=doc.get("options"))

    # --- what the spec builds

    def task_for(self):
        from stepstone.tasks import get_task

        return get_task(self.task, self.character)

    @property
    def compare_gamma(self) -> float:
        return self.task_for().compare_gamma if self.options.compare_gamma is None else self.options.compare_gamma

    @property
    def gamma_target(self) -> float:
        return self.task_for().gamma_target if self.options.gamma_target is None else self.options.gamma_target

    @property
    def delta_gamma(self) -> float:
        return self.task_for().delta_gamma if self.options.delta_gamma is None else self.options.delta_gamma

    def problem(self, evaluator) -> Problem:
        """What the method sees: the task's gammas, bounds and windows, and a batch function
        that runs candidates on `evaluator` (batched, serial or Ray)."""
        from stepstone.evaluation import Candidate

        task, o = self.task_for(), self.options

        def batch_fn(points, step):
            results = evaluator.evaluate(task, [Candidate(g, tuple(t)) for g, t in points])
            return [Outcome(f=r.f, failed=r.failed, terms=r.terms, reason=r.reason) for r in results]

        scenarios = 1
        if o.robust is not None:  # each point on K scenarios of its step and unperturbed, all in one call
            from stepstone import robust

            batch_fn, scenarios = robust.batch_fn(task, evaluator, o.robust, self.seed), robust.simulations(o.robust)
        return Problem(name=task.name, gamma0=task.gamma0, delta_gamma=self.delta_gamma,
                       gamma_target=task.check_gamma(self.gamma_target), theta0=task.theta0(), lower=task.lower(),
                       upper=task.upper(), window=task.window() * o.window_scale,
                       c0=task.c0 if o.c0 is None else float(o.c0), parameter_names=task.parameter_names,
                       batch_fn=batch_fn, scenarios=scenarios, step_keyed=o.robust is not None)

    def method_for(self, evaluator=None, *, checkpoint: dict | None = None) -> Method:
        """The method, new or restored from a checkpoint (default evaluator: an in-process
        batched one for the spec's character)."""
        if evaluator is None:
            from stepstone.evaluation import BatchedEvaluator

            evaluator = BatchedEvaluator(character=self.character)
        cls = get_method(self.method)
        problem = self.problem(evaluator)
        if checkpoint is not None:
            method = cls.restore(problem, checkpoint)
            if method.budget != self.budget:  # resumed with a new budget
                method.extend_budget(self.budget)
            return method
        return cls(problem, seed=self.seed, budget=self.budget, batch_size=self.options.batch_size)


class ExperimentSpec(_Run):
    """Several methods on one task, same budget, seed and options: one job each."""

    methods: list[str] = Field(..., min_length=1, max_length=len(METHODS), examples=[["GRAD", "HYBRID", "STOC2"]])

    def check(self, *, max_budget: int = MAX_BUDGET) -> ExperimentSpec:
        problems, fixed = self._check_common(max_budget)
        names = []
        for i, m in enumerate(self.methods):
            key, problem = canonical_method(m)
            if problem:
                problems.append((("methods", i), problem))
            elif key in names:
                problems.append((("methods", i), f"{key} is listed twice; methods must be distinct"))
            names.append(key)
        if problems:
            raise InvalidRun(problems)
        return self.model_copy(update={**fixed, "methods": names})

    def runs(self) -> list[RunSpec]:
        base = self.model_dump(exclude={"methods"})
        return [RunSpec.model_validate({**base, "method": m}) for m in self.methods]
