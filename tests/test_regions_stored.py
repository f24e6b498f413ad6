"""The stored regions of REPRODUCTION.md's "Multidimensional continuation" (docs/reproduction/regions/,
`stepstone reproduce --regions-only`), re-simulated: every stored controller does the task where it
was stored, the dense check's verdicts come out again, and the report says what regions.json holds."""

import json
from pathlib import Path

import pytest

from stepstone import region
from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone_service.reproduce import regions, report

ROOT = Path(__file__).resolve().parents[1] / "docs" / "reproduction"


def _doc(name: str) -> dict:
    return json.loads((ROOT / regions.FOLDER / f"{name}.json").read_text())


@pytest.mark.parametrize("name,every", [("hill-friction-ribs", 1), ("stepup-edge-ribs", 3), ("stepup-edge-refined", 7),
                                        ("stepup-edge-margin50ribs900", 6), ("ice-backpack-extended", 2)])
def test_every_stored_controller_of_a_region_does_the_task(name, every):
    """Where it was stored, and (a margin family) its margin farther along gamma too."""
    doc = _doc(name)
    spec = region.RegionSpec.model_validate(doc["spec"]).check()
    task, fam = spec.task_for(), region.Family.from_document(doc)
    axis = task.axis(spec.axis)
    points = [(g + dg, v, q) for g, v, q in fam.points()[::every] for dg in {0.0, spec.gamma_margin}]
    results = BatchedEvaluator(character=spec.character).evaluate(task, [
        Candidate(g, tuple(q.vector(task.parameter_names)), **axis.candidate_fields(v)) for g, v, q in points])
    assert [(g, v, r.reason) for (g, v, _), r in zip(points, results, strict=True) if r.failed] == []
    # the region is a region: its lines span the box along both axes
    gammas, values = {g for g, _, _ in points}, {v for _, v, _ in points}
    span = abs(spec.gamma_target - task.gamma0)  # gamma0 to the target, rising (STEPUP) or falling (ICE)
    assert task.gamma0 in gammas and min(abs(g - spec.gamma_target) for g in gammas) <= 0.1 * span
    assert min(values) <= spec.axis_range[0] + 0.1 * (spec.axis_range[1] - spec.axis_range[0])
    assert max(values) >= spec.axis_range[1] - 0.1 * (spec.axis_range[1] - spec.axis_range[0])


@pytest.mark.parametrize("name,every", [("hill-friction-ribs", 1), ("stepup-edge-refined", 4),
                                        ("stepup-edge-margin50ribs900", 3), ("ice-backpack-extended", 1)])
def test_the_dense_checks_verdicts_come_out_again(name, every):
    doc = _doc(name)
    spec = region.RegionSpec.model_validate(doc["spec"]).check()
    task, fam = spec.task_for(), region.Family.from_document(doc)
    axis = task.axis(spec.axis)
    # the cells are the grid's, cut at the refined family's added ribs; the spots are the spec's draws
    gs, vs = region.check_grid(spec, task, axis, splits=fam.splits)
    assert sorted((c["gamma"], c["value"]) for c in doc["check"]["cells"]) == sorted(region.centres(gs, vs))
    spots = doc["check"]["spot"]["cells"]
    assert sorted((c["gamma"], c["value"]) for c in spots) == sorted(region.spot_points(spec, task, len(spots)))
    cells = [c for c in doc["check"]["cells"] + spots if c["reason"] != "not reached"][::every]
    results = BatchedEvaluator(character=spec.character).evaluate(task, [
        Candidate(c["gamma"], tuple(fam.theta_at(c["gamma"], c["value"])), **axis.candidate_fields(c["value"]))
        for c in cells])
    assert [not r.failed for r in results] == [c["done"] for c in cells]
    assert [r.reason for r in results] == [c["reason"] for c in cells]


def test_the_report_says_what_regions_json_holds():
    doc = regions.load(ROOT)
    assert doc is not None
    assert set(doc["entries"]) == {f"{n}-{v}" for n in regions.REGIONS for v in regions.variants_for(n)}
    text = "\n".join(report.regions_section(doc, root=ROOT, out=ROOT.parent.parent / "REPRODUCTION.md"))
    for key, e in doc["entries"].items():
        ch = e["check"]
        assert f"| {regions.label(e['spec'])} | {e['lines']} | {e['evaluations']} |" in text
        assert f"{ch['done']} of {ch['centres']} ({100 * ch['share_done']:.0f} %" in text
        assert f"{report._region_cell(ch['share_done'], ch['done'], ch['centres'], ch['reached'])} | " \
               f"{ch['spot']['done']} of " in text
        assert "\n".join(e["map"]) in text and key in text
    # the stored documents are the ones summarised
    for key, e in doc["entries"].items():
        stored = _doc(key)
        assert stored["evaluations"] == e["evaluations"] and stored["check"]["done"] == e["check"]["done"]
    assert "## Multidimensional continuation" in (ROOT.parent.parent / "REPRODUCTION.md").read_text()
