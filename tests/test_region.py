"""Multidimensional continuation (stepstone.region): a small STEPUP region over height x the step
edge's distance, run for real in MuJoCo. Deterministic, resumable bit for bit, theta(gamma,
value) equal to the stored controller on its lines, every stored controller doing the task,
and bad input refused with its field."""

import dataclasses
import itertools
import json

import numpy as np
import pytest

from stepstone import region
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate, SerialEvaluator
from stepstone.methods import Path

SMALL = dict(task="STEPUP", axis="edge", axis_range=(-0.02, 0.04), gamma_target=0.06, rib_spacing=0.03,
             spine_budget=60, rib_budget=25, seed=3)


def _facts(doc: dict) -> list:
    """What a path family is, wall times aside."""
    return [(ln["at"], [[(p["gamma"], p["theta"], p["f"], p["kind"], p["evaluations"]) for p in path["points"]]
                        for path in ln["paths"]]) for ln in doc["lines"]]


@pytest.fixture(scope="module")
def whole():
    spec = region.RegionSpec.build(**SMALL).check()
    r = region.Region(spec, BatchedEvaluator(character="planar"))
    r.run()
    return spec, r


def test_a_region_is_covered_by_ribs_from_the_spine(whole):
    spec, r = whole
    doc = r.document()
    assert doc["schema"] == region.SCHEMA and doc["strategy"] == "ribs"
    assert [a["name"] for a in doc["axes"]] == ["height", "edge"]
    spine = doc["spine"]
    assert spine["gamma_reached"] == pytest.approx(0.06)
    # ribs at spine points about 0.03 apart, each running both ways from value0 to the box's ends
    ats = [ln["at"] for ln in doc["lines"]]
    assert ats[0] == 0.0 and ats[-1] == spine["gamma_reached"] and len(ats) >= 3
    spine_gammas = {p["gamma"] for p in spine["points"]}
    assert set(ats) <= spine_gammas
    for ln in doc["lines"]:
        ends = sorted(p["gamma_reached"] for p in ln["paths"])
        assert len(ln["paths"]) == 2 and ends[0] < 0 < ends[1]
    assert doc["evaluations"] == spine["evaluations"] + sum(p["evaluations"] for ln in doc["lines"]
                                                            for p in ln["paths"])


def test_every_stored_controller_does_the_task_where_it_was_stored(whole):
    spec, r = whole
    fam = r.family()
    axis = r.axis
    points = fam.points()
    results = BatchedEvaluator(character="planar").evaluate(r.task, [
        Candidate(g, tuple(q.vector(r.task.parameter_names)), **axis.candidate_fields(v)) for g, v, q in points])
    assert [x.reason for x in results if x.failed] == []
    # and the edge really moves: at the box's far edge the ribs' controllers are not the spine's
    far = [q for g, v, q in points if v == pytest.approx(0.04) and g > 0]
    assert far and all(q.kind != "start" for q in far)


def test_theta_on_a_line_is_the_stored_controller_and_between_lines_a_blend(whole):
    spec, r = whole
    fam = r.family()
    names = r.task.parameter_names
    for g, v, q in fam.points():
        assert np.array_equal(fam.theta_at(g, v), q.vector(names)), (g, v)
    a, b = fam.lines[1], fam.lines[2]
    g = 0.5 * (a.at + b.at)
    expected = 0.5 * a.theta(0.01) + 0.5 * b.theta(0.01)
    assert np.allclose(fam.theta_at(g, 0.01), expected, rtol=0, atol=1e-12)
    with pytest.raises(InvalidInput, match="outside the region"):
        fam.theta_at(0.2, 0.0)
    with pytest.raises(InvalidInput, match="outside the region"):
        fam.theta_at(0.03, 0.09)


def test_a_margin_familys_theta_needs_only_a_line_before_it_within_the_margin(whole):
    """theta of a margin family is a line before the point's controller: defined where the line right
    before it reaches the point's value (whether or not the line after does), else a line farther
    back within the margin; the blend keeps needing both lines around the point."""
    spec, r = whole
    fam = r.family()
    a, b, c = fam.lines[0], fam.lines[1], fam.lines[2]
    v = 0.03  # past the middle line's cut-down reach, inside the others'
    cut = dataclasses.replace(b, paths=tuple(dataclasses.replace(p, points=[q for q in p.points if q.gamma < 0.01])
                                             for p in b.paths))
    assert a.covers(v) and c.covers(v) and not cut.covers(v)
    lines = (a, cut, *fam.lines[2:])
    margin = dataclasses.replace(fam, lines=lines, interpolation="line-before-up", margin=1.1 * (c.at - a.at))
    g = (a.at + cut.at) / 2  # between a and the cut line: a is right before it
    assert margin.covers(g, v) and not margin.bracketed(g, v)
    assert np.array_equal(margin.theta_at(g, v), a.theta(v))
    g = (cut.at + c.at) / 2  # right before it, the cut line does not reach v: a does, within the margin
    assert margin.covers(g, v) and np.array_equal(margin.theta_at(g, v), a.theta(v))
    narrow = dataclasses.replace(margin, margin=0.5 * (g - a.at))  # a is farther back than the margin
    assert not narrow.covers(g, v)
    with pytest.raises(InvalidInput, match="outside the region"):
        narrow.theta_at(g, v)
    with pytest.raises(InvalidInput, match="outside the region"):
        margin.blend_theta(g, v)
    # where both lines reach, the margin family's theta is the line right before's, as it always was
    assert np.array_equal(margin.theta_at((a.at + cut.at) / 2, 0.0), a.theta(0.0))
    assert not margin.covers(fam.lines[-1].at + 0.01, 0.0)  # past the last line: outside the family


def test_a_region_resumes_bit_for_bit_on_another_evaluator(whole):
    spec, r = whole
    cut = region.Region(spec, BatchedEvaluator(character="planar"))
    for _ in range(7):  # into the spine's end or its first ribs
        cut.step()
    saved = json.loads(json.dumps(cut.checkpoint()))
    resumed = region.Region(spec, SerialEvaluator(character="planar"), checkpoint=saved)
    resumed.run()
    assert _facts(resumed.document()) == _facts(r.document())
    assert resumed.evaluations() == r.evaluations()
    with pytest.raises(InvalidInput, match="another region spec"):
        region.Region(spec.model_copy(update={"seed": 4}), SerialEvaluator(character="planar"), checkpoint=saved)


def test_the_dense_check_counts_unreached_centres_as_not_done(whole):
    spec, r = whole
    check = region.dense_check(r.family(), spec, BatchedEvaluator(character="planar"))
    # 2 height cells x 3 edge cells, all reached by this family
    assert check["centres"] == 6 and check["reached"] == 6
    assert 0 <= check["done"] <= 6 and check["share_done"] == check["done"] / 6
    bigger = spec.model_copy(update={"gamma_target": 0.09})  # a box beyond what the family reached
    wider = region.dense_check(r.family(), bigger, BatchedEvaluator(character="planar"))
    assert wider["centres"] == 9 and wider["reached"] == 6
    assert sum(c["reason"] == "not reached" for c in wider["cells"]) == 3


REFINED = dict(task="STEPUP", axis="edge", axis_range=(-0.04, 0.04), gamma_target=0.2, rib_spacing=0.1,
               spine_budget=250, rib_budget=40, seed=1, refine=1)


@pytest.fixture(scope="module")
def refined():
    spec = region.RegionSpec.build(**REFINED).check()
    r = region.Region(spec, BatchedEvaluator(character="planar"))
    r.run()
    return spec, r


def test_refinement_adds_ribs_inside_the_cells_whose_centre_fails(refined):
    spec, r = refined
    (first,) = r.rounds  # refine=1: one round
    failed = [c for c in first["probed"] if not c["done"]]
    assert failed and first["added"], "this region's blend fails somewhere, so refinement has work"
    spine = {p["gamma"] for p in r.subruns[0].path["points"]}
    base, vs = region.check_grid(spec, r.task, r.axis)
    added = [s for s in r.subruns if s.round == 1]
    assert sorted({s.at for s in added}) == sorted(first["added"]) and len(added) == 2 * len(first["added"])
    for g in first["added"]:
        # a spine point, inside a gamma cell of the unrefined grid one of whose centres failed
        assert g in spine
        cell = next((a, b) for a, b in itertools.pairwise(base) if a < g < b)
        assert any(c["gamma"] == pytest.approx((cell[0] + cell[1]) / 2) for c in failed)
    # the refined family's check judges new points: its centres there sit between lines, on none
    fam = r.family()
    assert fam.splits == tuple(sorted(first["added"]))
    check = region.dense_check(fam, spec, BatchedEvaluator(character="planar"), spots=5)
    ats = {ln.at for ln in fam.lines}
    assert check["centres"] == (len(base) - 1 + len(first["added"])) * (len(vs) - 1)
    assert not any(c["gamma"] in ats for c in check["cells"])
    # the probes are counted: evaluations = the sub-runs' + one per probed centre
    assert r.evaluations() == sum(s.path["evaluations"] for s in r.subruns) + len(first["probed"])
    assert r.document()["refinement"] == [{"round": 1, "probed": len(first["probed"]), "failed": len(failed),
                                           "added": first["added"], "extended": []}]
    # the random points are the box's, the same whatever the family
    spots = [(c["gamma"], c["value"]) for c in check["spot"]["cells"]]
    assert sorted(spots) == sorted(region.spot_points(spec, r.task, 5)) and check["spot"]["points"] == 5
    assert all(0 <= g <= 0.2 and -0.04 <= v <= 0.04 for g, v in spots)


def test_a_refined_region_resumes_bit_for_bit_after_its_probe(refined):
    spec, r = refined
    cut = region.Region(spec, BatchedEvaluator(character="planar"))
    while not cut.rounds:
        cut.step()
    saved = json.loads(json.dumps(cut.checkpoint()))
    assert not cut.done and saved["rounds"] == r.rounds
    resumed = region.Region(spec, SerialEvaluator(character="planar"), checkpoint=saved)
    resumed.run()
    assert _facts(resumed.document()) == _facts(r.document())
    assert resumed.evaluations() == r.evaluations() and resumed.budget() == r.budget()


def test_a_robust_region_runs_every_candidate_on_its_scenarios_and_resumes_bit_for_bit():
    spec = region.RegionSpec.build(**{**SMALL, "spine_budget": 30, "rib_budget": 12},
                                   robust={"scenarios": 2, "magnitude": "small"}).check()
    whole = region.Region(spec, BatchedEvaluator(character="planar"))
    whole.run()
    assert whole.simulations() >= 3 * whole.evaluations() > 0  # K scenarios and the unperturbed scene
    plain = region.Region(spec.model_copy(update={"robust": None}), BatchedEvaluator(character="planar"))
    plain.run()
    assert _facts(plain.document()) != _facts(whole.document())  # the scenarios change what is chosen
    cut = region.Region(spec, BatchedEvaluator(character="planar"))
    for _ in range(4):
        cut.step()
    saved = json.loads(json.dumps(cut.checkpoint()))
    resumed = region.Region(spec, SerialEvaluator(character="planar"), checkpoint=saved)
    resumed.run()
    assert _facts(resumed.document()) == _facts(whole.document())
    # every stored controller still does the task in the nominal scene
    points = whole.family().points()
    results = BatchedEvaluator(character="planar").evaluate(whole.task, [
        Candidate(g, tuple(q.vector(whole.task.parameter_names)), **whole.axis.candidate_fields(v))
        for g, v, q in points])
    assert [r.reason for r in results if r.failed] == []


def test_a_margin_region_stores_controllers_that_also_do_the_task_farther_along_gamma():
    """gamma_margin: every stored controller also does the task `margin` higher, same theta and edge;
    without the margin some of the same small region's controllers do not."""
    margin = 0.03
    spec = region.RegionSpec.build(**{**SMALL, "rib_budget": 15}, gamma_margin=margin).check()
    r = region.Region(spec, BatchedEvaluator(character="planar"))
    r.run()
    assert r.simulations() >= 2 * r.evaluations() > 0  # each candidate here and farther along
    # a candidate that does the task where it is but not the margin farther is a failed one, and says so
    wide = region.Region(spec.model_copy(update={"gamma_margin": 0.3}), BatchedEvaluator(character="planar"))
    (here,) = wide.problem(wide.subruns[0]).batch_fn([(0.0, r.task.theta0())], 0)
    assert here.failed and here.reason.startswith("does the task but not +0.3 farther along gamma: "), here.reason

    def failing_ahead(run):
        points = [(g, v, q) for g, v, q in run.family().points() if q.kind != "start"]
        assert points
        results = BatchedEvaluator(character="planar").evaluate(run.task, [
            Candidate(g + dg, tuple(q.vector(run.task.parameter_names)), **run.axis.candidate_fields(v))
            for g, v, q in points for dg in (0.0, margin)])
        return [(x.failed, y.failed) for x, y in zip(results[::2], results[1::2], strict=True)]

    assert all(not here and not ahead for here, ahead in failing_ahead(r))
    # theta between two ribs is the controller of the rib nearer gamma0 (which the margin made cover it)
    fam = r.family()
    assert fam.interpolation == "line-before-up"
    assert region.Family.from_document(r.document()).interpolation == "line-before-up"
    a, b = fam.lines[0], fam.lines[1]
    mid = (a.at + b.at) / 2
    assert np.array_equal(fam.theta_at(mid, 0.01), a.theta(0.01))
    assert not np.allclose(fam.theta_at(mid, 0.01), fam.blend_theta(mid, 0.01))
    plain = region.Region(spec.model_copy(update={"gamma_margin": 0.0}), BatchedEvaluator(character="planar"))
    plain.run()
    assert any(ahead for _, ahead in failing_ahead(plain))


def test_extend_ribs_continues_the_ribs_that_ran_out_of_budget_and_resumes_bit_for_bit():
    """extend_ribs: a refinement round continues every rib that spent its budget short of the box's
    edge, from its last controller towards the same end; the line then reaches farther."""
    spec = region.RegionSpec.build(**{**SMALL, "rib_budget": 6}, refine=1, extend_ribs=True).check()
    r = region.Region(spec, BatchedEvaluator(character="planar"))
    while not r.rounds:
        r.step()
    short = [s for s in r.subruns if s.role == "rib" and s.path["stop_reason"] == "budget spent"
             and s.path["points"][-1]["gamma"] != s.target]
    assert short, "ribs of 6 evaluations stop short of the box's edge"
    ext = [s for s in r.subruns if s.role == "extension"]
    assert r.rounds[0]["extended"] == [s.at for s in short] and len(ext) == len(short)
    names = r.task.parameter_names
    for parent, e in zip(short, ext, strict=True):
        last = Path.from_json(parent.path).points[-1]
        assert (e.at, e.start, e.target, e.theta0, e.budget, e.round) == (
            parent.at, last.gamma, parent.target, list(last.vector(names)), 6, 1)
    saved = json.loads(json.dumps(r.checkpoint()))
    r.run()
    resumed = region.Region(spec, SerialEvaluator(character="planar"), checkpoint=saved)
    resumed.run()
    assert _facts(resumed.document()) == _facts(r.document()) and resumed.evaluations() == r.evaluations()
    fam = r.family()
    assert not set(fam.splits) & {s.at for s in ext} - set(r.rounds[0]["added"])  # an extension cuts no cell
    assert r.evaluations() == sum(s.path["evaluations"] for s in r.subruns) + len(r.rounds[0]["probed"])
    for parent, e in zip(short, ext, strict=True):
        line = next(ln for ln in fam.lines if ln.at == parent.at)
        end = Path.from_json(e.path).points[-1]
        assert len(e.path["points"]) > 1 and line.covers(end.gamma) and not _covers(parent, end.gamma)
        assert np.array_equal(line.theta(end.gamma), end.vector(names))
    # the line's summary lists its two ends, an extended rib by where its extension got
    for ln in r.document()["reached"]:
        assert len(ln["reached"]) == 2
    for parent, e in zip(short, ext, strict=True):
        summary = next(ln for ln in fam.reached_summary() if ln["at"] == parent.at)
        assert e.path["points"][-1]["gamma"] in summary["reached"]
        assert parent.path["points"][-1]["gamma"] not in summary["reached"]
    # the extensions' controllers do the task where they were stored
    points = [(e.at, q) for e in ext for q in Path.from_json(e.path).points[1:]]
    results = BatchedEvaluator(character="planar").evaluate(r.task, [
        Candidate(g, tuple(q.vector(names)), **r.axis.candidate_fields(q.gamma)) for g, q in points])
    assert [x.reason for x in results if x.failed] == []
    plain = region.Region(spec.model_copy(update={"extend_ribs": False}), None)
    assert plain.budget() < region.Region(spec, None).budget()  # the extensions are budgeted


def _covers(sub, value: float) -> bool:
    gs = [p["gamma"] for p in sub.path["points"]]
    return min(gs) <= value <= max(gs)


@pytest.mark.parametrize("fields,where,needle", [
    (dict(axis="height"), "axis", "no axis 'height'"),
    (dict(task="ICE", axis="edge"), "axis", "ICE has no axis"),
    (dict(axis_range=(0.02, 0.04)), "axis_range", "value0"),
    (dict(axis_range=(-0.5, 0.04)), "axis_range", "[-0.15, 0.15]"),
    (dict(gamma_target=-0.1), "gamma_target", "STEPUP's range"),
    (dict(method="nope"), "method", "unknown method"),
    (dict(rib_spacing=0.0005), "rib_spacing", "at most 64"),
    (dict(strategy="lines", refine=1), "refine", "refines ribs only"),
    (dict(refine=9), "refine", "less than or equal to 3"),
    (dict(robust={"scenarios": 0}), "robust", "greater than or equal to 1"),
    (dict(gamma_margin=-0.01), "gamma_margin", "greater than or equal to 0"),
    (dict(extend_ribs=True), "extend_ribs", "refine of 1 or more"),
    (dict(gamma_target=0.6, gamma_margin=0.25), "gamma_margin", "past STEPUP's range [0, 0.8]"),
    (dict(gamma_margin=0.02, robust={"scenarios": 2}), "gamma_margin", "cannot be combined with robust"),
])
def test_bad_region_specs_name_their_field(fields, where, needle):
    with pytest.raises(region.InvalidRun) as err:
        region.RegionSpec.build(**{**SMALL, **fields}).check()
    locs = [loc for loc, _ in err.value.problems]
    assert any(loc[:1] == (where,) for loc in locs) and needle in str(err.value)


def test_region_cli_refuses_bad_input_in_one_line(run_cli, tmp_path):
    out = run_cli("region", "--task", "HILL", "--axis", "friction", "--range", "0.9", "1.0", "--out",
                  str(tmp_path / "r.json"))
    assert out.returncode == 2 and "Traceback" not in out.stderr and "axis_range" in out.stderr
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "stepstone.path/2"}))
    out = run_cli("region-controller", "--region", str(bad), "--gamma", "0.1", "--value", "0")
    assert out.returncode == 2 and "not a Stepstone region" in out.stderr


def test_region_controller_from_a_written_file(run_cli, tmp_path, whole):
    spec, r = whole
    path = tmp_path / "region.json"
    path.write_text(json.dumps(r.document()))
    g, v, q = r.family().points()[-1]
    out = run_cli("region-controller", "--region", str(path), "--gamma", repr(g), "--value", repr(v), "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["theta"] == q.theta
    out = run_cli("region-controller", "--region", str(path), "--gamma", "0.5", "--value", "0")
    assert out.returncode == 2 and "outside the region" in out.stderr
