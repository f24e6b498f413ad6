"""CMA: continuation with CMA-ES (the `cma` package) as the inner optimiser.

Beyond the paper. Each continuation step tries an advance delta (adaptive:
it grows by half after a success, up to 2 delta_gamma, and halves after a
failure, down to 0.2 delta_gamma), starts from HYBRID's linear prediction, and
runs a few generations of CMA-ES on theta at that gamma, in window units with
sigma0 = 0.5 windows. Failed samples get a penalty above every successful f, so
the ranking pushes the population out of the failure region. The step is
accepted if any sample (or the prediction) did not fail; otherwise delta
halves and the step is retried. Every generation is one batch; CMA-ES is
created afresh each step with a seed keyed by (seed, step, try), so nothing
but plain numbers sits in a checkpoint.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

with warnings.catch_warnings():  # cma warns that matplotlib (for its plots) is missing
    warnings.simplefilter("ignore")
    import cma

from stepstone.methods.base import Method, MethodState
from stepstone.methods.path import PointKind, StopReason

GENERATIONS = 3
SIGMA0 = 0.5  # in windows
MIN_ADVANCE, MAX_ADVANCE = 0.2, 2.0  # in delta_gamma
FAILURE_PENALTY = 1e3


@dataclasses.dataclass
class CmaState(MethodState):
    advance: float = 1.0  # the next advance, in delta_gamma


class Cma(Method):
    name = "CMA"
    description = "beyond the paper: adaptive advance, CMA-ES on theta at each gamma"
    colour = "#17becf"
    state_type = CmaState

    def _step(self) -> None:
        p = self.problem
        advance = float(self.state.advance)
        tries = 0
        while True:
            gamma = p.clamp_gamma(self.state.gamma + advance * p.delta_gamma)
            found = self._optimise(gamma, self.predict(gamma), tries)
            if self.done:
                return
            if found is not None:
                theta, outcome = found
                self.accept(gamma, theta, outcome, PointKind.ADVANCE)
                self.state.advance = min(MAX_ADVANCE, advance * 1.5)
                return
            advance /= 2
            tries += 1
            if advance < MIN_ADVANCE - 1e-12:
                self.stop(StopReason.STALLED)
                return

    def _optimise(self, gamma: float, start: np.ndarray, attempt: int):
        p = self.problem
        n = len(start)
        scale = p.window
        lower, upper = (p.lower - start) / scale, (p.upper - start) / scale
        popsize = 4 + int(3 * np.log(n))
        key = np.random.SeedSequence([self.seed, self.state.step, attempt])
        seed = int(key.generate_state(1)[0]) % (2**31 - 2) + 1
        es = cma.CMAEvolutionStrategy(np.zeros(n), SIGMA0, {
            "seed": seed, "popsize": popsize, "bounds": [list(lower), list(upper)], "verbose": -9,
            "CMA_stds": None, "tolfun": 0, "tolx": 0})
        if self.remaining() < 1 + popsize:
            self.stop(StopReason.BUDGET)
            return None
        (first,) = self.evaluate([(gamma, start)])
        best = None if first.failed else (start, first)
        for _ in range(GENERATIONS):
            if self.remaining() < popsize:
                if best is None:
                    self.stop(StopReason.BUDGET)
                break
            xs = es.ask()
            thetas = [p.clip(start + np.asarray(x) * scale) for x in xs]
            res = self.evaluate([(gamma, t) for t in thetas])
            worst = max((r.f for r in res if not r.failed), default=0.0)
            fitness = [r.f if not r.failed else worst + FAILURE_PENALTY + float(np.sum(np.square(x)))
                       for r, x in zip(res, xs, strict=True)]
            es.tell(xs, fitness)
            for t, r in zip(thetas, res, strict=True):
                if not r.failed and (best is None or r.f < best[1].f):
                    best = (t, r)
        return best
