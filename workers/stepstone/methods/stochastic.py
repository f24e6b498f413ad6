"""STOC1, STOC2, STOC3 (SPEC §4): greedy windowed stochastic search over
(gamma, theta) with a reward c_gamma per unit of gamma advanced.

Each iteration draws samples uniformly from gamma in [gamma_i, gamma_i +
delta_gamma / 2] (never past the target) and theta in theta_i -+ delta_theta,
and accepts the first that improves f - c_gamma * advance. Samples are
evaluated in batches; the accepted one is the first improving sample in draw
order, and the count of evaluations is the draws up to and including it, so
neither depends on the batch size. Speculative simulations beyond it are
counted apart, as `simulations`.

When f depends on the step (`Problem.step_keyed`: robust evaluation's scenarios are redrawn
per step), each step first re-scores the incumbent on this step's scenarios (one evaluation),
so candidates are compared with it on common random numbers; an incumbent that fails them is
beaten by any candidate that survives. Without it nothing changes (the paper's STOC).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stepstone.methods.base import Method, MethodState, keyed_rng
from stepstone.methods.path import PointKind, StopReason

STALL_SAMPLES = 1500  # draws without an improvement before the search is called stalled


@dataclasses.dataclass
class StocState(MethodState):
    last_draws: int | None = None  # draws the last accepted step needed: the next batch's size


class Stoc(Method):
    name = "STOC"
    multiplier = 1.0
    paper = True
    state_type = StocState

    @property
    def c_gamma(self) -> float:
        return self.problem.c0 * self.multiplier

    def objective(self, gamma: float, f: float) -> float:
        return f - self.c_gamma * self.problem.advance(gamma)

    def draw(self, step: int, k: int) -> tuple[float, np.ndarray]:
        p = self.problem
        rng = keyed_rng(self.seed, step, k)
        u = rng.uniform(0.0, 0.5)
        gamma = p.clamp_gamma(self.state.gamma + u * p.delta_gamma)
        theta = p.clip(self.theta() + rng.uniform(-1.0, 1.0, len(p.theta0)) * p.window)
        return gamma, theta

    def _step(self) -> None:
        step = self.state.step
        current = self.objective(self.state.gamma, self.state.f)
        if self.problem.step_keyed:
            if self.remaining() <= 0:
                self.stop(StopReason.BUDGET)
                return
            (again,) = self.evaluate([(self.state.gamma, self.theta())])
            current = np.inf if again.failed else self.objective(self.state.gamma, again.f)
        stall = int(self.options.get("stall_samples", STALL_SAMPLES))
        drawn = 0
        # batches start at the draws the last step needed and double: few wasted
        # simulations when samples are accepted early, full batches when they are not
        k = max(1, min(self.batch_size, int(self.state.last_draws or self.batch_size)))
        while drawn < stall:
            k = min(k, stall - drawn, self.remaining())
            if k <= 0:
                self.stop(StopReason.BUDGET)
                return
            samples = [self.draw(step, drawn + j) for j in range(k)]
            res = self.evaluate(samples, count=False)
            for j, r in enumerate(res):
                if not r.failed and self.objective(samples[j][0], r.f) < current:
                    self.state.evaluations += j + 1
                    self.state.last_draws = drawn + j + 1
                    gamma, theta = samples[j]
                    kind = PointKind.ADVANCE if gamma != self.state.gamma else PointKind.REFINEMENT
                    self.accept(gamma, theta, r, kind)
                    return
            self.state.evaluations += k
            drawn += k
            k = min(2 * k, self.batch_size)
        self.stop(StopReason.STALLED)


class Stoc1(Stoc):
    name = "STOC1"
    multiplier = 1.0
    description = "greedy windowed stochastic search rewarding the advance with c_gamma = c0"
    colour = "#ff7f0e"


class Stoc2(Stoc):
    name = "STOC2"
    multiplier = 10.0
    description = "as STOC1 with c_gamma = 10 c0"
    colour = "#9467bd"


class Stoc3(Stoc):
    name = "STOC3"
    multiplier = 100.0
    description = "as STOC1 with c_gamma = 100 c0"
    colour = "#8c564b"
