"""What every continuation method shares: state, checkpoints, budget, the path.

A method advances by `step()`, one continuation step at a time. Its whole
state is a typed `MethodState` (a subclass adds a method's own fields), which
`checkpoint()` writes as plain JSON; `Method.restore(problem, checkpoint)`
carries on from it, and a resumed run gives the same path, bit for bit, as one
that never stopped (wall times aside). Randomness is drawn from generators
keyed by (seed, step, draw index), never from a stream that a batch size could
shift.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from stepstone.errors import InvalidInput
from stepstone.methods.path import Path, PathPoint, PointKind, StopReason
from stepstone.methods.problem import Outcome, Problem


def keyed_rng(*key: int) -> np.random.Generator:
    """A generator that depends only on its key: the same draws in any process."""
    return np.random.default_rng([int(k) & 0xFFFFFFFF for k in key])


@dataclasses.dataclass
class MethodState:
    """Where a run stands. Subclasses add a method's own fields; `to_json` keeps those under
    "extra", the checkpoint layout every stored checkpoint has."""

    step: int = 0
    gamma: float | None = None
    theta: list[float] | None = None
    f: float | None = None
    prev: tuple[float, list[float]] | None = None  # the point before, for HYBRID's predictor
    evaluations: int = 0
    simulations: int = 0
    points: list[PathPoint] = dataclasses.field(default_factory=list)
    events: list[dict] = dataclasses.field(default_factory=list)  # {"kind", "gamma", "evaluations"}
    stop_reason: StopReason | None = None
    wall_s: float = 0.0

    def to_json(self) -> dict:
        base = {f.name for f in dataclasses.fields(MethodState)}
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(MethodState)}
        out["theta"] = None if self.theta is None else list(self.theta)
        out["prev"] = None if self.prev is None else [self.prev[0], list(self.prev[1])]
        out["points"] = [p.to_json() for p in self.points]
        out["events"] = [dict(e) for e in self.events]
        out["stop_reason"] = None if self.stop_reason is None else str(self.stop_reason)
        out["extra"] = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in base}
        return out

    @classmethod
    def from_json(cls, obj: dict, names: Sequence[str]) -> MethodState:
        own = {f.name for f in dataclasses.fields(cls)} - {f.name for f in dataclasses.fields(MethodState)}
        prev = obj.get("prev")
        return cls(step=int(obj["step"]), gamma=obj["gamma"], theta=obj["theta"], f=obj["f"],
                   prev=None if prev is None else (prev[0], list(prev[1])),
                   evaluations=int(obj["evaluations"]), simulations=int(obj["simulations"]),
                   points=[PathPoint.from_json(p, names) for p in obj["points"]],
                   events=[dict(e) for e in obj["events"]],
                   stop_reason=None if obj["stop_reason"] is None else StopReason(obj["stop_reason"]),
                   wall_s=float(obj["wall_s"]),
                   **{k: v for k, v in obj.get("extra", {}).items() if k in own})


class Method:
    name = "?"
    description = ""  # one line, for the catalogue
    paper = False  # one of the paper's five
    colour = "#7f7f7f"  # the dashboard's colour for it
    state_type: type[MethodState] = MethodState

    def __init__(self, problem: Problem, *, seed: int = 0, budget: int = 1000, batch_size: int = 16,
                 **options):
        self.problem = problem
        self.seed = int(seed)
        self.budget = int(budget)
        self.batch_size = max(1, int(batch_size))
        self.options = options
        self.state = self.state_type()
        self._t0 = time.perf_counter()
        self._wall0 = 0.0

    # --- lifecycle

    @property
    def done(self) -> bool:
        return self.state.stop_reason is not None

    @property
    def evaluations(self) -> int:
        return self.state.evaluations

    @property
    def gamma(self) -> float | None:
        return self.state.gamma

    @property
    def points(self) -> list[PathPoint]:
        return self.state.points

    @property
    def stop_reason(self) -> StopReason | None:
        return self.state.stop_reason

    def remaining(self) -> int:
        return self.budget - self.state.evaluations

    def extend_budget(self, budget: int) -> None:
        """A new budget (a resumed job's); a run that stopped only because its budget was spent
        goes on if the new one leaves evaluations to spend."""
        budget = int(budget)
        if budget < self.state.evaluations:
            raise InvalidInput(f"budget {budget} is below the {self.state.evaluations} evaluations already spent")
        self.budget = budget
        if self.state.stop_reason == StopReason.BUDGET and self.remaining() > 0:
            self.state.stop_reason = None

    def step(self) -> None:
        """One continuation step (the start counts as the first)."""
        if self.done:
            return
        if self.state.gamma is None:
            self._start()
        else:
            self._step()
            self.state.step += 1
        if not self.done and self.problem.reached(self.state.gamma):
            self.stop(StopReason.REACHED)
        if not self.done and self.remaining() <= 0:
            self.stop(StopReason.BUDGET)

    def run(self, on_step: Callable[[Method], None] | None = None,
            should_stop: Callable[[], bool] | None = None) -> Path:
        while not self.done:
            if should_stop is not None and should_stop():
                self.stop(StopReason.CANCELLED)
                break
            self.step()
            if on_step is not None:
                on_step(self)
        return self.path()

    def stop(self, reason: StopReason) -> None:
        if self.state.stop_reason is None:
            self.state.stop_reason = StopReason(reason)

    # --- checkpoints

    def checkpoint(self) -> dict:
        state = self.state.to_json()
        state["wall_s"] = self.wall_s()
        return {"method": self.name, "seed": self.seed, "budget": self.budget,
                "batch_size": self.batch_size, "options": dict(self.options), "state": state}

    @classmethod
    def restore(cls, problem: Problem, checkpoint: dict) -> Method:
        method = cls(problem, seed=checkpoint["seed"], budget=checkpoint["budget"],
                     batch_size=checkpoint["batch_size"], **checkpoint["options"])
        method.state = cls.state_type.from_json(checkpoint["state"], problem.parameter_names)
        method._wall0 = float(method.state.wall_s)
        return method

    def wall_s(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    # --- helpers for the methods

    def evaluate(self, points: Sequence[tuple[float, np.ndarray]], *, count: bool = True) -> list[Outcome]:
        """Evaluate a batch, keyed by the current step. Every point counts as one evaluation,
        unless the caller counts them itself (STOC counts up to its accepted draw); every
        simulation it took (a point's `problem.scenarios`) counts as one simulation."""
        out = self.problem.evaluate(points, step=self.state.step)
        self.state.simulations += len(points) * self.problem.scenarios
        if count:
            self.state.evaluations += len(points)
        return out

    def theta(self) -> np.ndarray:
        return np.asarray(self.state.theta, dtype=float)

    def _point(self, gamma: float, theta: list[float], outcome: Outcome, kind: str) -> PathPoint:
        s = self.state
        return PathPoint(gamma=float(gamma), theta=dict(zip(self.problem.parameter_names, theta, strict=True)),
                         f=float(outcome.f), terms=dict(outcome.terms), evaluations=s.evaluations,
                         simulations=s.simulations, wall_s=self.wall_s(), kind=str(PointKind(kind)))

    def accept(self, gamma: float, theta: np.ndarray, outcome: Outcome, kind: str) -> None:
        """Move to (gamma, theta) and record it as a path point."""
        s = self.state
        if s.gamma is not None and gamma != s.gamma:
            s.prev = (s.gamma, list(s.theta))
        s.gamma, s.theta, s.f = float(gamma), [float(x) for x in theta], float(outcome.f)
        s.points.append(self._point(gamma, s.theta, outcome, kind))

    def refine(self, theta: np.ndarray, outcome: Outcome) -> None:
        """Replace theta at the current gamma (the last point) after a descent."""
        s = self.state
        s.theta, s.f = [float(x) for x in theta], float(outcome.f)
        last = s.points[-1]
        s.points[-1] = self._point(last.gamma, s.theta, outcome, last.kind)

    def event(self, kind: str, gamma: float) -> None:
        self.state.events.append({"kind": kind, "gamma": float(gamma), "evaluations": self.state.evaluations})

    def predict(self, gamma: float) -> np.ndarray:
        """HYBRID's linear predictor through the last two path points (theta_i if only one)."""
        s = self.state
        theta = self.theta()
        if s.prev is None:
            return theta
        g_prev, th_prev = s.prev
        slope = (theta - np.asarray(th_prev)) / (s.gamma - g_prev)
        return self.problem.clip(theta + (gamma - s.gamma) * slope)

    def _start(self) -> None:
        p = self.problem
        (outcome,) = self.evaluate([(p.gamma0, p.theta0)])
        if outcome.failed:
            self.state.gamma, self.state.theta = p.gamma0, list(p.theta0)
            self.stop(StopReason.FAILED)
            self.event("start failed", p.gamma0)
            return
        self.accept(p.gamma0, p.theta0, outcome, PointKind.START)

    def _step(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- the result

    def path(self) -> Path:
        s = self.state
        return Path(task=self.problem.name, method=self.name, parameter_names=self.problem.parameter_names,
                    theta0=tuple(float(x) for x in self.problem.theta0), points=list(s.points),
                    events=list(s.events), evaluations=s.evaluations, simulations=s.simulations,
                    stop_reason=s.stop_reason, meta={"seed": self.seed, "budget": self.budget})
