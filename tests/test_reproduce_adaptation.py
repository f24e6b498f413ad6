"""The reproduction's robust adaptation step (`stepstone reproduce --robust-only`): what it keeps,
what robust.json holds, and what the report says of it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

from stepstone.runspec import RunSpec
from stepstone_service.reproduce import adaptation, report
from stepstone_service.reproduce.common import fmt
from stepstone_service.reproduce.run import DEFAULT_BUDGET

ROOT = Path(__file__).resolve().parents[1]
REPRO = ROOT / "docs" / "reproduction"


def test_the_robust_runs_spec():
    spec = adaptation.spec_for("HILL", "STOC2")
    assert spec.options.robust is not None and spec.options.robust.scenarios == 8
    assert spec.options.robust.max_fail_share == 0.0 and spec.options.robust.magnitude == "mixed"
    assert spec.options.robustness_report_runs == 40 and spec.budget == 2500 and spec.seed == 0
    assert RunSpec.model_validate(spec.model_dump(mode="json")) == spec
    tolerant = adaptation.spec_for("HILL", "STOC2", setting="tolerant")
    assert tolerant.options.robust.max_fail_share == 0.125 and tolerant.options.robust.scenarios == 8
    assert not adaptation.current(adaptation.path_file(REPRO, "HILL", "STOC2", robust=True), tolerant)
    assert adaptation.path_file(REPRO, "HILL", "STOC2", robust=True, setting="tolerant").name == \
        "hill-stoc2-seed0-tolerant.json"


def test_a_stored_path_counts_only_if_this_spec_made_it(tmp_path):
    f = tmp_path / "hill-stoc2-seed0.json"
    assert not adaptation.current(f, adaptation.spec_for("HILL", "STOC2"))
    doc = json.loads((REPRO / "paths" / "hill-stoc2-seed0.json").read_text())  # a non-robust run
    f.write_text(json.dumps(doc))
    assert not adaptation.current(f, adaptation.spec_for("HILL", "STOC2"))
    doc["spec"] = adaptation.spec_for("HILL", "STOC2").model_dump(mode="json")
    f.write_text(json.dumps(doc))
    assert adaptation.current(f, adaptation.spec_for("HILL", "STOC2"))
    assert not adaptation.current(f, adaptation.spec_for("HILL", "HYBRID"))
    # a run adapted on another model than the task runs now is run again, not kept
    f.write_text(json.dumps({**doc, "physics": {"timestep_s": 0.002, "foot_condim": 3}}))
    assert not adaptation.current(f, adaptation.spec_for("HILL", "STOC2"))


def test_robust_json_and_its_report_section(tmp_path):
    """measure() without running: a stored robust path (here a copy of the non-robust HILL STOC2
    path under the robust spec) beside its non-robust counterpart, both walking HILL's course."""
    root = tmp_path / "reproduction"
    shutil.copytree(REPRO / "paths", root / "paths", ignore=shutil.ignore_patterns("stepup*", "stepover*", "push*"))
    shutil.copy(REPRO / "summary.json", root / "summary.json")
    doc = json.loads((REPRO / "paths" / "hill-stoc2-seed0.json").read_text())
    doc["spec"] = adaptation.spec_for("HILL", "STOC2").model_dump(mode="json")
    (root / "robust" / "paths").mkdir(parents=True)
    (root / "robust" / "paths" / "hill-stoc2-seed0.json").write_text(json.dumps(doc))
    out = adaptation.measure(root, run_missing=False, videos=False, command="test")
    assert list(out["entries"]) == ["HILL/STOC2"]
    e = out["entries"]["HILL/STOC2"]
    assert list(e["robust"]) == ["strict"]  # no tolerant run stored here
    assert e["robust"]["strict"]["run"]["gamma_reached"] == 30 and e["baseline"]["evaluations"] == doc["evaluations"]
    assert e["robust"]["strict"]["courses"]["changing-slope"]["done"] is True
    assert e["baseline_courses"]["changing-slope"]["footfalls"] == 44
    assert adaptation.load(root) == json.loads(json.dumps(out))
    lines = report.adaptation_section(out, root=root, out=tmp_path / "REPRODUCTION.md")
    text = "\n".join(lines)
    assert "## Robust adaptation" in text and "| HILL | STOC2 | robust, strict | 30 deg |" in text
    assert "changing-slope: **done** (44 footfalls)" in text
    # the goal line names who met it: this copy has no robustness report, so nobody
    assert "met by none; not met by HILL STOC2 strict" in text
    assert report.adaptation_section(None, root=root)[2].startswith("Not measured yet")


def test_walk_courses_says_when_a_path_does_not_cover_a_course():
    doc = json.loads((REPRO / "paths" / "stepup-stoc2-seed0.json").read_text())  # reached 0.575 m
    courses = adaptation.walk_courses(doc)
    assert courses["staircase"]["walked"] is False and "beyond what the path reached" in courses["staircase"]["why"]
    assert courses["low-staircase"]["walked"] is True
    assert set(courses) == {"staircase", "low-staircase"}


def test_every_stored_robust_path_point_does_the_plain_task():
    """A robust run's points passed perturbed scenarios; each must also do the task it is stored for,
    in the unperturbed scene (robust evaluation's first rule), re-simulated here."""
    from stepstone.evaluation import BatchedEvaluator, Candidate
    from stepstone.methods.path import Path as SolutionPath
    from stepstone.tasks import get_task

    files = sorted((REPRO / adaptation.FOLDER / "paths").glob("*.json"))
    assert len(files) >= 6
    files += sorted((REPRO / "3d" / adaptation.FOLDER / "paths").glob("*.json"))
    failed = []
    for f in files:
        doc = json.loads(f.read_text())
        path = SolutionPath.from_json(doc)
        task = get_task(path.task, doc["character"])
        results = BatchedEvaluator(character=doc["character"]).evaluate(
            task, [Candidate(q.gamma, tuple(q.vector(task.parameter_names))) for q in path.points])
        failed += [(f.name, q.gamma, r.reason) for q, r in zip(path.points, results, strict=True) if r.failed]
    assert failed == []


def test_a_3d_robust_run_is_measured_beside_the_3d_run_at_its_budget(tmp_path):
    """`--robust-only --character 3d`: the robust run spends the budget of the stored non-robust
    3D run it is compared with, lies in 3d/robust/paths/, and gets its own rows and goal line
    (twice the non-robust survival) in the report."""
    root = tmp_path / "reproduction"
    shutil.copytree(REPRO / "3d" / "paths", root / "3d" / "paths", ignore=shutil.ignore_patterns("step*", "push*"))
    base = json.loads((REPRO / "3d" / "paths" / "hill-stoc2-seed0.json").read_text())
    spec = adaptation.spec_for("HILL", "STOC2", character="3d", root=root)
    assert spec.character == "3d" and spec.budget == base["budget"]  # not the 3D default of the run table
    assert adaptation.spec_for("HILL", "STOC2", character="3d").budget == DEFAULT_BUDGET["HILL"]  # no stored run
    f = adaptation.path_file(root, "HILL", "STOC2", robust=True, character="3d")
    assert f == root / "3d" / "robust" / "paths" / "hill-stoc2-seed0.json"
    doc = dict(base, spec=spec.model_dump(mode="json"))
    f.parent.mkdir(parents=True)
    f.write_text(json.dumps(doc))
    out = adaptation.measure(root, run_missing=False, videos=False, command="test")
    assert list(out["entries"]) == ["3d/HILL/STOC2"] and out["characters"] == ["3d"]
    e = out["entries"]["3d/HILL/STOC2"]
    assert e["character"] == "3d" and e["baseline"]["evaluations"] == base["evaluations"]
    # the 3D changing-slope course climbs to 25°: walked where the path reaches that far, else why not
    walk = e["robust"]["strict"]["courses"]["changing-slope"]
    if base["gamma_reached"] >= 25:
        assert walk["walked"] and walk["done"] and walk["footfalls"] == walk["of"] >= 40, walk
    else:
        assert not walk["walked"] and "beyond what the path reached" in walk["why"]
    text = "\n".join(report.adaptation_section(out, root=root, out=tmp_path / "REPRODUCTION.md"))
    assert "| HILL (3d) | STOC2 | robust, strict |" in text and "| HILL (3d) | STOC2 | non-robust |" in text
    assert "The goal for the 3D character" in text and "not met by HILL (3d) STOC2 strict" in text


def test_a_robust_run_whose_theta0_fails_at_gamma0_is_a_row_saying_so(tmp_path):
    """The stored 3D ICE HYBRID robust run ended at its first evaluation (theta0 at mu 0.34, the
    least the nominal 3D walk holds, slips in the scenarios of lower friction): it is a finished
    run, kept rather than run again, and the report says why it has no gamma instead of leaving
    the task out."""
    root = tmp_path / "reproduction"
    (root / "3d" / "paths").mkdir(parents=True)
    shutil.copy(REPRO / "3d" / "paths" / "ice-hybrid-seed0.json", root / "3d" / "paths")
    f = adaptation.path_file(root, "ICE", "HYBRID", robust=True, character="3d")
    f.parent.mkdir(parents=True)
    stored = REPRO / "3d" / "robust" / "paths" / "ice-hybrid-seed0.json"
    shutil.copy(stored, f)
    doc = json.loads(f.read_text())
    assert doc["points"] == [] and doc["final"] is None and adaptation.failed_at_start(doc)
    assert adaptation.current(f, adaptation.spec_for("ICE", "HYBRID", character="3d", root=root))
    out = adaptation.measure(root, run_missing=False, videos=False, command="test")
    run = out["entries"]["3d/ICE/HYBRID"]["robust"]["strict"]
    assert run["run"]["failed_at_start"] and run["run"]["gamma_reached"] is None and run["courses"] == {}
    text = "\n".join(report.adaptation_section(out, root=root, out=tmp_path / "REPRODUCTION.md"))
    assert "| ICE (3d) | HYBRID | robust, strict | none: θ0 fails the robust check at γ0 | failed | 1 |" in text
    assert "not met by ICE (3d) HYBRID strict (none: θ0 fails the robust check at γ0)" in text
    # beside it, the stored non-robust run's own gamma (whatever a re-run made it)
    base = json.loads((root / "3d" / "paths" / "ice-hybrid-seed0.json").read_text())
    assert f"| ICE (3d) | HYBRID | non-robust | {fmt(base['gamma_reached'])} friction coefficient |" in text


def test_the_runner_says_when_theta0_fails_the_robust_check_and_keeps_that_run(tmp_path):
    """`--robust-only` on 3D ICE, for real: the run ends at its first evaluation, the runner says
    so (it used to crash formatting the missing gamma), writes the path, and the next call keeps it."""
    root = tmp_path / "reproduction"
    (root / "3d" / "paths").mkdir(parents=True)
    shutil.copy(REPRO / "3d" / "paths" / "ice-hybrid-seed0.json", root / "3d" / "paths")
    said: list[str] = []
    files = adaptation.run_all(root, tasks=["ICE"], methods=["HYBRID"], character="3d", jobs=1, log=said.append)
    assert said == ["ice-hybrid-seed0.json: theta0 failed the robust check at gamma0, no path to report"]
    doc = json.loads(files[0].read_text())
    assert adaptation.failed_at_start(doc) and doc["evaluations"] == 1
    said.clear()
    adaptation.run_all(root, tasks=["ICE"], methods=["HYBRID"], character="3d", jobs=1, log=said.append)
    assert said == ["ice-hybrid-seed0.json: stored, kept"]


def test_the_stored_3d_robust_hill_controller_survives_at_least_twice_as_often():
    """#14's 3D goal, re-simulated: the robust 3D HILL HYBRID run's final controller against the
    non-robust 3D run's, each under the report's 40 perturbed runs (every kind, both magnitudes,
    seed 0), at the same budget (the planar 2500 evaluations, #15 item 3), on the 3D HILL's model
    (2 ms, legs colliding). Measured: the non-robust one survives 2 of 40 at 20.4 deg, the robust
    one 34 at 24.6 deg: robustness did not cost it the slope. (The robust HILL STOC2 run, re-run
    with the legs colliding, survives 26 of 40 against the non-robust 14: not twice, and
    REPRODUCTION.md's goal line says so.)"""
    from stepstone import continuation
    from stepstone.evaluation import BatchedEvaluator
    from stepstone.methods.path import Path as SolutionPath
    from stepstone.tasks import get_task

    task = get_task("HILL", "3d")
    ev = BatchedEvaluator(character="3d")
    survived = {}
    for label, f in (("robust", REPRO / "3d" / "robust" / "paths" / "hill-hybrid-seed0.json"),
                     ("plain", REPRO / "3d" / "paths" / "hill-hybrid-seed0.json")):
        doc = json.loads(f.read_text())
        assert doc["budget"] == 2500
        path = SolutionPath.from_json(doc)
        theta = path.points[-1].vector(task.parameter_names)
        r = continuation.robustness_report(task, ev, path.gamma_reached, theta, runs=40, seed=0)
        survived[label] = (r["survived"], path.gamma_reached)
    assert survived["robust"][0] >= max(2 * survived["plain"][0], 32), survived
    assert survived["robust"][1] >= survived["plain"][1]  # degrees: no lower than the non-robust run's


def test_a_robust_run_of_another_seed_is_its_own_entry_beside_that_seeds_run(tmp_path):
    """`--robust-only --seed 1`: the run is stored as ...-seed1.json, measured as the entry
    STEPUP/STOC2/seed1 beside the non-robust seed-1 run (not seed 0's), and the report's rows say
    the seed."""
    root = tmp_path / "reproduction"
    (root / "paths").mkdir(parents=True)
    for seed in (0, 1):
        shutil.copy(REPRO / "paths" / f"stepup-stoc2-seed{seed}.json", root / "paths")
    base = json.loads((REPRO / "paths" / "stepup-stoc2-seed1.json").read_text())
    spec = adaptation.spec_for("STEPUP", "STOC2", seed=1, root=root)
    assert spec.seed == 1 and spec.budget == base["budget"]
    f = adaptation.path_file(root, "STEPUP", "STOC2", robust=True, seed=1)
    assert f.name == "stepup-stoc2-seed1.json"
    f.parent.mkdir(parents=True)
    f.write_text(json.dumps(dict(base, spec=spec.model_dump(mode="json"))))
    (f.parent / "stepup-stoc2-seed1-tolerant.json").write_text("{}")  # another setting of the same seed
    assert adaptation.stored_seeds(root, "STEPUP", "STOC2") == [1]
    out = adaptation.measure(root, run_missing=False, videos=False, command="test")
    assert list(out["entries"]) == ["STEPUP/STOC2/seed1"]
    e = out["entries"]["STEPUP/STOC2/seed1"]
    assert e["seed"] == 1 and list(e["robust"]) == ["strict"]  # the tolerant file is not this spec's run
    assert e["baseline"]["gamma_reached"] == base["gamma_reached"]
    text = "\n".join(report.adaptation_section(out, root=root, out=tmp_path / "REPRODUCTION.md"))
    assert "| STEPUP, seed 1 | STOC2 | robust, strict |" in text and "| STEPUP, seed 1 | STOC2 | non-robust |" in text
    assert "STEPUP STOC2" in text.split("Not run (no stored robust path): ")[1].split(".")[0]  # seed 0's is not run


def test_a_course_video_is_rendered_again_only_when_its_path_changed(tmp_path, monkeypatch):
    """Re-measuring the robust step keeps the video of a course whose path file is byte for byte
    the one it was rendered from (robust.json's `path_sha256`), and renders the one whose path
    changed."""
    import hashlib

    from stepstone import render

    root = tmp_path / "reproduction"
    rel = "robust/paths/hill-stoc2-seed0.json"
    (root / "robust" / "paths").mkdir(parents=True)
    doc = json.loads((REPRO / "paths" / "hill-stoc2-seed0.json").read_text())
    (root / rel).write_text(json.dumps(doc))
    (root / "videos").mkdir()
    (root / "videos" / "course-changing-slope.mp4").write_bytes(b"an earlier render")
    entries = {"HILL/STOC2": {"task": "HILL", "method": "STOC2", "character": "planar", "seed": 0, "robust": {
        "strict": {"path": rel, "courses": {"changing-slope": {"walked": True, "done": True, "passed": 3,
                                                               "footfalls": 44}}}}}}
    stored = {"changing-slope": {"video": "videos/course-changing-slope.mp4", "path": rel, "done": True,
                                 "path_sha256": hashlib.sha256((root / rel).read_bytes()).hexdigest(),
                                 "seconds": 14.8, "bytes": 17}}
    rendered = []

    def fake_render(walk, video, max_seconds=None):  # records what would be rendered, renders nothing
        assert max_seconds == adaptation.COURSE_VIDEO_SECONDS  # a long course is cut to the clip length
        rendered.append((video, walk.done))
        return SimpleNamespace(seconds=1.0, bytes=1)

    monkeypatch.setattr(render, "render_course", fake_render)
    monkeypatch.setattr(render, "check_available", lambda: None)
    assert adaptation.render_courses(root, entries, stored=stored) == stored
    assert rendered == []
    # the path file changed: the course is walked and its video rendered again
    (root / rel).write_text(json.dumps({**doc, "evaluations": doc["evaluations"] + 1}))
    again = adaptation.render_courses(root, entries, stored=stored)
    assert rendered == [(root / "videos" / "course-changing-slope.mp4", True)]
    assert again["changing-slope"]["path_sha256"] == hashlib.sha256((root / rel).read_bytes()).hexdigest()
