"""A continuation problem: what the methods see of a task, and its evaluator.

The methods never touch the simulator: they ask a `Problem` to evaluate
(gamma, theta) pairs, in order, as one batch, keyed by the continuation step they belong
to (`MethodState.step`: deterministic and in every checkpoint, so a batch function may
draw per-step randomness from it, as robust evaluation's common scenarios do). `RunSpec.problem`
(stepstone/runspec.py) adapts a task and any evaluator (batched, serial, Ray);
tests build a `Problem` around an analytic function instead.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from stepstone.errors import InvalidInput


@dataclasses.dataclass(frozen=True)
class Outcome:
    """One evaluation as the methods need it: f without any c_gamma term."""

    f: float  # nan when failed
    failed: bool
    terms: dict[str, float]
    reason: str | None = None


# batch_fn(points, step): the outcomes of the points, in order; `step` is the continuation step
# the batch belongs to (the same for every batch of a step, whatever its size)
BatchFn = Callable[[Sequence[tuple[float, np.ndarray]], int], list[Outcome]]


@dataclasses.dataclass
class Problem:
    name: str
    gamma0: float
    delta_gamma: float  # signed: negative when gamma falls towards the target
    gamma_target: float
    theta0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    window: np.ndarray  # STOC's delta-theta, and the methods' unit of length per parameter
    c0: float
    parameter_names: tuple[str, ...]
    batch_fn: BatchFn
    scenarios: int = 1  # simulations per evaluated point (robust evaluation runs each on K scenarios)
    # True when f depends on the step (robust evaluation redraws its scenarios per step): an f
    # measured in an earlier step is then no fair comparison for this step's candidates
    step_keyed: bool = False
    simulations: int = 0  # every simulation run, speculative ones included

    def __post_init__(self):
        if self.delta_gamma == 0:
            raise InvalidInput("delta_gamma must not be zero")
        if (self.gamma_target - self.gamma0) * self.delta_gamma <= 0:
            raise InvalidInput(
                f"gamma_target {self.gamma_target} is not ahead of gamma0 {self.gamma0} "
                f"in the direction of delta_gamma {self.delta_gamma}")

    @property
    def direction(self) -> float:
        return 1.0 if self.delta_gamma > 0 else -1.0

    def advance(self, gamma: float) -> float:
        """Distance from gamma0 towards the target."""
        return (gamma - self.gamma0) * self.direction

    def clamp_gamma(self, gamma: float) -> float:
        """Never past the target."""
        return min(gamma, self.gamma_target) if self.direction > 0 else max(gamma, self.gamma_target)

    def reached(self, gamma: float) -> bool:
        return self.advance(gamma) >= self.advance(self.gamma_target) - 1e-12

    def clip(self, theta: np.ndarray) -> np.ndarray:
        return np.clip(theta, self.lower, self.upper)

    def evaluate(self, points: Sequence[tuple[float, np.ndarray]], *, step: int = 0) -> list[Outcome]:
        if not points:
            return []
        out = self.batch_fn([(float(g), np.asarray(t, dtype=float)) for g, t in points], int(step))
        self.simulations += len(points) * self.scenarios
        return out
