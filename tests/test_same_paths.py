"""The stored reproduction paths re-run to the identical points.

Every refactoring above the simulator must leave the science alone: each path
under docs/reproduction/ was made by the service (Ray actors, the runner), and
re-running its job in-process from its stored spec, with a small budget, must
give the same points, bit for bit, up to where the small budget cuts it short
(the last point of the short run may stop mid-descent, so it is left out).
Wall times and speculative simulations are how a run was executed, not what it
found, and are not compared."""

import json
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
        assert a.same_as(b), f"{name}: point {i} differs: {a} != {b}"
