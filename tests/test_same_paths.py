"""The stored reproduction paths re-run to the identical points.

Every refactoring above the simulator must leave the science alone: each path
under docs/reproduction/ was made by the service (Ray actors, the runner), and
re-running its job in-process from its stored spec, with a small budget, must
give the same points, bit for bit, up to where the small budget cuts it short
(the last point of the short run may stop mid-descent, so it is left out).
Wall times and speculative simulations are how a run was executed, not what it
found, and are not compared.

Bit for bit holds on one machine (the serial-equals-batched, worker-count and resume tests). Across
machines the stored files were made with another CPU's BLAS, whose dot products (f's
delta-theta term and GRAD's gradient norm, before they became exactly rounded sums) differ in
the last bit, so here every discrete fact of a point (its kind, its evaluations, the terms it
has) must be equal and every number equal to 1e-12: a real change to the science moves them by
far more, and a last-bit difference that flipped a decision would change the kinds and counts."""

import dataclasses
import json
import math
from pathlib import Path

import pytest

from stepstone.evaluation import BatchedEvaluator
from stepstone.methods import Path as SolutionPath
from stepstone.runspec import RunSpec

ROOT = Path(__file__).resolve().parents[1] / "docs" / "reproduction"
# one task per method, both characters; small budgets keep this under a minute or two
# (None: the whole run, with its stored budget, to the same end)
CASES = [("paths/hill-grad-seed0.json", None), ("paths/hill-hybrid-seed0.json", 300),
         ("paths/ice-stoc1-seed0.json", 60), ("paths/push-stoc2-seed0.json", 60),
         ("paths/stepup-stoc3-seed1.json", 60), ("3d/paths/hill-stoc2-seed0.json", 40)]


@pytest.mark.parametrize(("name", "budget"), CASES, ids=[c[0] for c in CASES])
def test_a_stored_path_reruns_to_the_same_points(name, budget):
    doc = json.loads((ROOT / name).read_text())
    stored = SolutionPath.from_json(doc)
    spec = RunSpec.from_path_document(doc)
    if budget is not None:
        spec = spec.replace(budget=budget)
    method = spec.method_for(BatchedEvaluator(character=spec.character))
    path = method.run()
    if budget is None:
        assert (path.stop_reason, path.evaluations, len(path.points)) == (
            stored.stop_reason, stored.evaluations, len(stored.points))
    rerun = path.points if budget is None else path.points[:-1]
    assert len(rerun) >= 2, f"{name}: the short run made too few points to compare"
    for i, (a, b) in enumerate(zip(rerun, stored.points, strict=False)):
        assert _same(a, b), f"{name}: point {i} differs: {a} != {b}"


def _close(x: float, y: float) -> bool:
    return (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-12)


def _same(a, b) -> bool:
    """The same point but for the last bits of its numbers (and how it was run)."""
    if (a.kind, a.evaluations, sorted(a.theta), sorted(a.terms)) != (b.kind, b.evaluations, sorted(b.theta),
                                                                     sorted(b.terms)):
        return False
    numbers = [(a.gamma, b.gamma), (a.f, b.f), *((a.theta[k], b.theta[k]) for k in a.theta),
               *((a.terms[k], b.terms[k]) for k in a.terms)]
    rest = {f.name for f in dataclasses.fields(a)} - {"kind", "evaluations", "theta", "terms", "gamma", "f",
                                                       "wall_s", "simulations"}
    return all(_close(x, y) for x, y in numbers) and all(getattr(a, k) == getattr(b, k) for k in rest)
