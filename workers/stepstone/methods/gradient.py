"""GRAD and HYBRID (SPEC §4).

Both descend f at a fixed gamma by centred finite differences and an inner
line search, at most 5 outer iterations. Lengths are measured in units of each
parameter's window, so a radian and a second of dwell weigh alike.

GRAD advances gamma by a fixed delta_gamma from theta_i, and ends (the red x)
when no meaningful gradient can be computed: a finite-difference sample, or
the point itself, fails. HYBRID starts from the linear prediction through the
last two path points, picks the largest failure-free advance among regular
samples of delta in [0.2, 2] delta_gamma; if every sample fails it tries the
same advances from theta_i itself (ours: the prediction overshoots after a
refinement over a short advance), and if those fail too it advances
by 0.2 delta_gamma and searches theta stochastically for a point that does not
fail (the red circle): draws alternate between the prediction and the last good
theta, in a window that widens from one to four windows as draws fail.
"""

from __future__ import annotations

import math

import numpy as np

from stepstone.methods.base import Method, keyed_rng
from stepstone.methods.path import PointKind, StopReason
from stepstone.methods.problem import Outcome

FD_STEP = 0.25  # finite-difference half-step, in windows
LINE_STEPS = (2.0, 1.0, 0.5, 0.25, 0.125, 0.0625)  # line-search lengths, in windows
MAX_OUTER = 5
HYBRID_ADVANCES = tuple(0.2 * k for k in range(1, 11))  # 0.2, 0.4, ..., 2.0 delta_gamma
FALLBACK_ADVANCE = 0.2
FALLBACK_SAMPLES = 400
FALLBACK_WIDEN = 100  # fallback draws before its window doubles
MIN_IMPROVEMENT = 1e-9


def descend(method: Method, gamma: float, theta: np.ndarray, outcome: Outcome | None):
    """Gradient descent on f(gamma, .) from theta.

    Returns (theta, outcome, ok); ok is False when no meaningful gradient
    could be computed (a finite-difference sample or theta itself failed).
    When `outcome` is None, theta is evaluated with the first differences.
    """
    p = method.problem
    n = len(theta)
    h = FD_STEP * p.window
    for _ in range(MAX_OUTER):
        need = 2 * n + (outcome is None)
        if method.remaining() < need:
            method.stop(StopReason.BUDGET)
            return theta, outcome, True
        probes = [theta + h * e for e in np.eye(n)] + [theta - h * e for e in np.eye(n)]
        points = [(gamma, p.clip(q)) for q in probes]
        if outcome is None:
            points.append((gamma, theta))
        res = method.evaluate(points)
        if outcome is None:
            outcome = res.pop()
        if outcome.failed or any(r.failed for r in res):
            return theta, outcome, False
        # gradient in window units; the probes may have been clipped at a bound
        du = np.array([(points[k][1][k] - points[n + k][1][k]) for k in range(n)]) / p.window
        df = np.array([res[k].f - res[n + k].f for k in range(n)])
        grad = np.divide(df, du, out=np.zeros(n), where=du > 0)
        norm = math.sqrt(math.fsum(grad * grad))  # exactly rounded: the same on every CPU (BLAS's is not)
        if norm == 0.0:
            break
        direction = -grad / norm
        if method.remaining() < len(LINE_STEPS):
            method.stop(StopReason.BUDGET)
            break
        trials = [p.clip(theta + s * direction * p.window) for s in LINE_STEPS]
        res = method.evaluate([(gamma, t) for t in trials])
        best = min((k for k in range(len(trials)) if not res[k].failed), key=lambda k: res[k].f, default=None)
        if best is None or res[best].f >= outcome.f - MIN_IMPROVEMENT:
            break
        theta, outcome = trials[best], res[best]
    return theta, outcome, True


class Grad(Method):
    name = "GRAD"
    description = "fixed advance, then centred finite-difference gradient descent with a line search"
    paper = True
    colour = "#1f77b4"

    def _step(self) -> None:
        p = self.problem
        gamma = p.clamp_gamma(self.state.gamma + p.delta_gamma)
        theta, outcome, ok = descend(self, gamma, self.theta(), None)
        if outcome is None:  # the budget ran out before anything was evaluated
            return
        if not ok:
            if not outcome.failed:
                self.accept(gamma, theta, outcome, PointKind.GRADIENT_FAILURE)
            self.event("gradient failure", gamma)
            self.stop(StopReason.FAILED)
            return
        self.accept(gamma, theta, outcome, PointKind.ADVANCE)


class Hybrid(Method):
    name = "HYBRID"
    description = ("linear predictor, largest failure-free advance in [0.2, 2] delta_gamma, then GRAD's descent; "
                   "stochastic fallback when every advance fails")
    paper = True
    colour = "#2ca02c"

    def _step(self) -> None:
        p = self.problem
        g_i = self.state.gamma
        gammas = [p.clamp_gamma(g_i + a * p.delta_gamma) for a in HYBRID_ADVANCES]
        gammas = sorted(set(gammas), key=p.advance)  # at the target several samples coincide
        if self.remaining() < len(gammas):
            self.stop(StopReason.BUDGET)
            return
        preds = [self.predict(g) for g in gammas]
        res = self.evaluate(list(zip(gammas, preds, strict=True)))
        ok = [k for k in range(len(gammas)) if not res[k].failed]
        if not ok and self.state.prev is not None:
            # The prediction overshoots when the last descent moved theta far over a short
            # advance (after a fallback the slope is a refinement divided by 0.2 delta_gamma):
            # before the stochastic search, the same advances from theta_i itself.
            if self.remaining() < len(gammas):
                self.stop(StopReason.BUDGET)
                return
            preds = [self.theta()] * len(gammas)
            res = self.evaluate([(g, self.theta()) for g in gammas])
            ok = [k for k in range(len(gammas)) if not res[k].failed]
        if ok:
            k = ok[-1]  # the largest failure-free advance
            gamma, theta, outcome, kind = gammas[k], preds[k], res[k], PointKind.ADVANCE
        else:
            gamma = p.clamp_gamma(g_i + FALLBACK_ADVANCE * p.delta_gamma)
            self.event("stochastic fallback", gamma)
            found = self._stochastic_search(gamma, self.predict(gamma), self.theta())
            if found is None:
                return
            theta, outcome = found
            kind = PointKind.STOCHASTIC_FALLBACK
        self.accept(gamma, theta, outcome, kind)
        theta, outcome, _ = descend(self, gamma, theta, outcome)
        self.refine(theta, outcome)

    def _fallback_draw(self, step: int, k: int, predicted: np.ndarray, last: np.ndarray) -> np.ndarray:
        """Draw k of the fallback: around the prediction and the last good theta in turn,
        in a window that doubles every FALLBACK_WIDEN draws (up to 4 windows)."""
        p = self.problem
        centre = predicted if k % 2 == 0 else last
        scale = min(4.0, 2.0 ** (k // FALLBACK_WIDEN))
        return p.clip(centre + keyed_rng(self.seed, step, k).uniform(-1, 1, len(centre)) * p.window * scale)

    def _stochastic_search(self, gamma: float, predicted: np.ndarray, last: np.ndarray):
        """The first failure-free theta, in draw order, near the prediction or the last good theta."""
        step = self.state.step
        drawn = 0
        while drawn < FALLBACK_SAMPLES:
            k = min(self.batch_size, FALLBACK_SAMPLES - drawn, self.remaining())
            if k <= 0:
                self.stop(StopReason.BUDGET)
                return None
            cands = [self._fallback_draw(step, drawn + j, predicted, last) for j in range(k)]
            res = self.evaluate([(gamma, c) for c in cands], count=False)
            for j, r in enumerate(res):
                if not r.failed:
                    self.state.evaluations += j + 1
                    return cands[j], r
            self.state.evaluations += k
            drawn += k
        self.stop(StopReason.STALLED)
        return None
