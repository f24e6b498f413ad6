"""What every continuation method shares: state, checkpoints, budget, the path.

A method advances by `step()`, one continuation step at a time. Its whole
state is a JSON-able dict (`checkpoint()`); `Method.restore(problem, state)`
carries on from it, and a resumed run gives the same path, bit for bit, as one
that never stopped (wall times aside). Randomness is drawn from generators
keyed by (seed, step, draw index), never from a stream that a batch size could
shift.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence

import numpy as np

from stepstone.methods.path import Path, PathPoint
from stepstone.methods.problem import Outcome, Problem


def keyed_rng(*key: int) -> np.random.Generator:
    """A generator that depends only on its key: the same draws in any process."""
    return np.random.default_rng([int(k) & 0xFFFFFFFF for k in key])


class Method:
    name = "?"

    def __init__(self, problem: Problem, *, seed: int = 0, budget: int = 1000, batch_size: int = 16,
                 **options):
        self.problem = problem
        self.seed = int(seed)
        self.budget = int(budget)
        self.batch_size = max(1, int(batch_size))
        self.options = options
        self.state: dict = {"step": 0, "gamma": None, "theta": None, "f": None, "prev": None,
                            "evaluations": 0, "simulations": 0, "points": [], "events": [], "stop_reason": None,
                            "wall_s": 0.0, "extra": {}}
        self._t0 = time.perf_counter()
        self._wall0 = 0.0

    # --- lifecycle

    @property
    def done(self) -> bool:
        return self.state["stop_reason"] is not None

    @property
    def evaluations(self) -> int:
        return self.state["evaluations"]

    @property
    def gamma(self) -> float | None:
        return self.state["gamma"]

    def remaining(self) -> int:
        return self.budget - self.state["evaluations"]

    def step(self) -> None:
        """One continuation step (the start counts as the first)."""
        if self.done:
            return
        if self.state["gamma"] is None:
            self._start()
        else:
            self._step()
            self.state["step"] += 1
        if not self.done and self.problem.reached(self.state["gamma"]):
            self.stop("reached target")
        if not self.done and self.remaining() <= 0:
            self.stop("budget spent")

    def run(self, on_step: Callable[[Method], None] | None = None,
            should_stop: Callable[[], bool] | None = None) -> Path:
        while not self.done:
            if should_stop is not None and should_stop():
                self.stop("cancelled")
                break
            self.step()
            if on_step is not None:
                on_step(self)
        return self.path()

    def stop(self, reason: str) -> None:
        if self.state["stop_reason"] is None:
            self.state["stop_reason"] = reason

    # --- checkpoints

    def checkpoint(self) -> dict:
        state = copy.deepcopy(self.state)
        state["wall_s"] = self.wall_s()
        return {"method": self.name, "seed": self.seed, "budget": self.budget,
                "batch_size": self.batch_size, "options": dict(self.options), "state": state}

    @classmethod
    def restore(cls, problem: Problem, checkpoint: dict) -> Method:
        method = cls(problem, seed=checkpoint["seed"], budget=checkpoint["budget"],
                     batch_size=checkpoint["batch_size"], **checkpoint["options"])
        method.state = copy.deepcopy(checkpoint["state"])
        method._wall0 = float(method.state["wall_s"])
        return method

    def wall_s(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    # --- helpers for the methods

    def evaluate(self, points: Sequence[tuple[float, np.ndarray]], *, count: bool = True) -> list[Outcome]:
        """Evaluate a batch. Every simulation counts as one evaluation, unless the
        caller counts them itself (STOC counts up to its accepted draw)."""
        out = self.problem.evaluate(points)
        self.state["simulations"] += len(points)
        if count:
            self.state["evaluations"] += len(points)
        return out

    def theta(self) -> np.ndarray:
        return np.asarray(self.state["theta"], dtype=float)

    def accept(self, gamma: float, theta: np.ndarray, outcome: Outcome, kind: str) -> None:
        """Move to (gamma, theta) and record it as a path point."""
        s = self.state
        if s["gamma"] is not None and gamma != s["gamma"]:
            s["prev"] = [s["gamma"], list(s["theta"])]
        s["gamma"], s["theta"], s["f"] = float(gamma), [float(x) for x in theta], float(outcome.f)
        s["points"].append({"gamma": float(gamma), "theta": s["theta"], "f": float(outcome.f),
                            "terms": dict(outcome.terms), "evaluations": s["evaluations"],
                            "simulations": s["simulations"], "wall_s": self.wall_s(), "kind": kind})

    def refine(self, theta: np.ndarray, outcome: Outcome) -> None:
        """Replace theta at the current gamma (the last point) after a descent."""
        s = self.state
        s["theta"], s["f"] = [float(x) for x in theta], float(outcome.f)
        last = s["points"][-1]
        last.update(theta=s["theta"], f=float(outcome.f), terms=dict(outcome.terms),
                    evaluations=s["evaluations"], simulations=s["simulations"], wall_s=self.wall_s())

    def event(self, kind: str, gamma: float) -> None:
        self.state["events"].append({"kind": kind, "gamma": float(gamma),
                                     "evaluations": self.state["evaluations"]})

    def predict(self, gamma: float) -> np.ndarray:
        """HYBRID's linear predictor through the last two path points (theta_i if only one)."""
        s = self.state
        theta = self.theta()
        if s["prev"] is None:
            return theta
        g_prev, th_prev = s["prev"]
        slope = (theta - np.asarray(th_prev)) / (s["gamma"] - g_prev)
        return self.problem.clip(theta + (gamma - s["gamma"]) * slope)

    def _start(self) -> None:
        p = self.problem
        (outcome,) = self.evaluate([(p.gamma0, p.theta0)])
        if outcome.failed:
            self.state["gamma"], self.state["theta"] = p.gamma0, list(p.theta0)
            self.stop("failed")
            self.event("start failed", p.gamma0)
            return
        self.accept(p.gamma0, p.theta0, outcome, "start")

    def _step(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- the result

    def path(self) -> Path:
        s = self.state
        names = self.problem.parameter_names
        return Path(task=self.problem.name, method=self.name, parameter_names=names,
                    theta0=tuple(float(x) for x in self.problem.theta0),
                    points=[PathPoint(gamma=q["gamma"], theta=tuple(q["theta"]), f=q["f"], terms=q["terms"],
                                      evaluations=q["evaluations"], simulations=q["simulations"],
                                      wall_s=q["wall_s"], kind=q["kind"]) for q in s["points"]],
                    events=list(s["events"]), evaluations=s["evaluations"],
                    simulations=s["simulations"], stop_reason=s["stop_reason"],
                    meta={"seed": self.seed, "budget": self.budget})
