"""Robust evaluation: every candidate scored on K scenarios of the declared perturbation
family (`stepstone.perturb`), with common random numbers.

`RunSpec.problem` uses this when `RunOptions.robust` is set. A batch of n (gamma, theta)
points of continuation step s becomes n × K candidates — point i on the K scenarios of step
s, the same K for every point of the step — sent to the evaluator in one call (so a Ray
evaluator spreads all of them), and each point's K results combine into one `Outcome`:

* the point fails when more than `max_fail_share` of its K scenarios fail;
* otherwise f is the mean f of the scenarios it survived plus `fail_penalty` × the share it
  failed (the penalty is the `scenario_failures` term, so f is still the sum of its terms).

The scenarios of step s depend only on (seed, s) and the options: scenario j is cell
(s·K + j) mod C of the chosen kinds × magnitudes (C cells, in `perturb.CELLS`' order), so
successive steps rotate through every cell, drawn from stream STREAM + s of the seed, which
no report uses (`robustness_report` draws stream 0, `family_robustness` stream 1). Nothing
depends on the batch, its size or the workers that run it, and a resumed run (its step is in
the checkpoint) draws the same scenarios again.
"""

from __future__ import annotations

import collections
import math

from stepstone import perturb
from stepstone.evaluation import Candidate
from stepstone.methods import Outcome

STREAM = 1 << 20  # robust evaluation's streams: STREAM + step
FAILURES_TERM = "scenario_failures"


def cells(options) -> tuple[tuple[str, str], ...]:
    """The (kind, magnitude) cells the options draw from, in `perturb.CELLS`' order."""
    kinds = set(options.kinds or perturb.KINDS)
    mags = set(perturb.MAGNITUDES) if options.magnitude == "mixed" else {options.magnitude}
    return tuple((k, m) for k, m in perturb.CELLS if k in kinds and m in mags)


def scenarios(task, options, *, seed: int, step: int) -> list[perturb.Perturbation]:
    """The K scenarios every candidate of continuation step `step` runs on."""
    chosen = cells(options)
    k, step = int(options.scenarios), int(step)
    out = []
    for j in range(k):
        i = step * k + j
        kind, magnitude = chosen[i % len(chosen)]
        out.append(perturb.draw(task, kind, magnitude, seed=int(seed), stream=STREAM + step, replicate=j))
    return out


def combine(results, scenario_list, options) -> Outcome:
    """One point's outcome from its K scenario results (see the module's docstring)."""
    k = len(results)
    failed = [(r, p) for r, p in zip(results, scenario_list, strict=True) if r.failed]
    share = len(failed) / k
    if share > options.max_fail_share + 1e-12:
        reasons = collections.Counter(f"{r.reason} ({p.kind} {p.magnitude})" for r, p in failed)
        worst, _ = reasons.most_common(1)[0]
        return Outcome(f=math.nan, failed=True, terms={},
                       reason=f"{len(failed)} of {k} scenarios failed (more than {options.max_fail_share:g}); "
                              f"most often: {worst}")
    ok = [r for r in results if not r.failed]
    names = list(dict.fromkeys(n for r in ok for n in r.terms))
    terms = {n: sum(r.terms.get(n, 0.0) for r in ok) / len(ok) for n in names}
    terms[FAILURES_TERM] = float(options.fail_penalty) * share
    f = sum(r.f for r in ok) / len(ok) + terms[FAILURES_TERM]
    return Outcome(f=float(f), failed=False, terms=terms, reason=None)


def survived(terms: dict, options) -> float | None:
    """The share of its step's K scenarios a stored point survived, read back from its
    `scenario_failures` term (penalty × share failed); None when the penalty is 0 (the term is then
    0 whatever failed) or the point has no such term (the start, θ0 before a step)."""
    penalty = float(options.fail_penalty)
    if penalty <= 0 or FAILURES_TERM not in (terms or {}):
        return None
    return max(0.0, min(1.0, 1.0 - float(terms[FAILURES_TERM]) / penalty))


def simulations(options) -> int:
    """Simulations per evaluated point: its K scenarios and the unperturbed scene."""
    return int(options.scenarios) + 1


def batch_fn(task, evaluator, options, seed: int, place=None):
    """The Problem's batch function for robust evaluation: n points × (K scenarios + the
    unperturbed scene), one call. `place(g)` gives a point's task gamma and its further Candidate
    fields (a region's sub-run walks along an axis: its points' "gamma" is the axis value);
    default: (g, {})."""
    place = place or (lambda g: (g, {}))

    def run(points, step):
        scen = scenarios(task, options, seed=seed, step=step)
        k, m = len(scen), len(scen) + 1
        cands = [Candidate(gamma, tuple(t), perturbation=p, **fields)
                 for gamma, fields, t in ((*place(g), t) for g, t in points) for p in [*scen, None]]
        results = evaluator.evaluate(task, cands)
        out = []
        for i in range(len(points)):
            mine = results[i * m:(i + 1) * m]
            if mine[k].failed:
                out.append(Outcome(f=math.nan, failed=True, terms={},
                                   reason=f"in the unperturbed scene: {mine[k].reason}"))
            else:
                out.append(combine(mine[:k], scen, options))
        return out

    return run
