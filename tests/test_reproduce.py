"""The reproduction command end to end, small: one task, two methods, a small budget."""

import json
import re

from stepstone_service.examples import load_examples
from stepstone_service.storage import Storage


def test_reproduce_writes_a_report_that_matches_its_paths(run_cli, tmp_path):
    out = tmp_path / "repro"
    report = tmp_path / "REPRODUCTION.md"
    res = run_cli("reproduce", "--task", "hill", "--methods", "hybrid", "stoc2", "--budget", "40",
                  "--evaluator", "local", "--jobs", "1", "--out-dir", str(out), "--report", str(report), "--quiet",
                  timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    text = report.read_text()
    assert text.startswith("# Reproduction") and "## HILL" in text
    assert (out / "figures" / "hill.png").stat().st_size > 10_000
    assert (out / "figures" / "hill.html").exists() and (out / "figures" / "plotly.min.js").exists()
    docs = {json.loads(f.read_text())["method"]: json.loads(f.read_text()) for f in (out / "paths").glob("*.json")}
    assert set(docs) == {"HYBRID", "STOC2"}
    for method, doc in docs.items():
        row = next(line for line in text.splitlines() if line.startswith(f"| {method} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[2]) == float(f"{doc['gamma_reached']:.3g}")  # gamma reached, as the path says
        assert cells[3] == doc["stop_reason"] and int(cells[4]) == doc["evaluations"] <= 40
        # the completion columns, as the path's final report says
        final = doc["final"]
        done = cells[9]
        assert done == "yes" if final["walks_on"]["done"] else done.startswith("no: ")
        interp = final["interpolation"]
        gs = [p["gamma"] for p in doc["points"]]
        # every midpoint between consecutive points, and both ends
        assert interp["samples"] == 2 + sum(x != y for x, y in zip(gs, gs[1:], strict=False))
        assert cells[13].endswith(f"({interp['samples']})")
    assert "## The targets, under the completion rules" in text and "| planar | HILL | 30 deg |" in text
    assert re.search(r"planar: `stepstone reproduce .*`, \d+\.\d minutes", text)

    # the 3D character's runs go beside, and the report keeps the planar tables
    res = run_cli("reproduce", "--character", "3d", "--task", "hill", "--methods", "hybrid", "stoc2",
                  "--budget", "24", "--evaluator", "local", "--jobs", "1", "--out-dir", str(out),
                  "--report", str(report), "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    both = report.read_text()
    planar_hill = text.split("## HILL")[1].split("\n## ")[0]
    assert planar_hill in both.split("## The 3d character")[0]  # the planar table, untouched
    assert "## HILL" in both and "## The 3d character" in both and "### HILL" in both
    assert re.search(r"3d: `stepstone reproduce --character 3d .*`, \d+\.\d minutes", both)
    docs3d = [json.loads(f.read_text()) for f in (out / "3d" / "paths").glob("*.json")]
    assert {d["character"] for d in docs3d} == {"3d"} and len(docs3d[0]["parameters"]) == 12
    assert (out / "3d" / "figures" / "hill.png").exists() and len(list((out / "paths").glob("*.json"))) == 2
    section = both.split("## The 3d character")[1]
    for doc in docs3d:
        row = next(line for line in section.splitlines() if line.startswith(f"| {doc['method']} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        planar_doc = docs[doc["method"]]
        assert float(cells[2]) == float(f"{planar_doc['gamma_reached']:.3g}")  # the planar result beside
        assert float(cells[3]) == float(f"{doc['gamma_reached']:.3g}") and int(cells[5]) == doc["evaluations"]

    # a reproduction is brought up task by task: another 3D task keeps the stored HILL runs
    hill3d = {f.name: f.read_bytes() for f in (out / "3d" / "paths").glob("*.json")}
    res = run_cli("reproduce", "--character", "3d", "--task", "ice", "--methods", "hybrid", "stoc2",
                  "--budget", "12", "--evaluator", "local", "--jobs", "1", "--out-dir", str(out),
                  "--report", str(report), "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    now = {f.name: f.read_bytes() for f in (out / "3d" / "paths").glob("*.json")}
    assert {n: now[n] for n in hill3d} == hill3d and {n for n in now if n.startswith("ice-")} == {
        "ice-hybrid-seed0.json", "ice-stoc2-seed0.json"}
    summary = json.loads((out / "3d" / "summary.json").read_text())
    assert set(summary["tasks"]) == {"HILL", "ICE"}
    assert "--task hill" in summary["runs"]["HILL"]["command"] and "--task ice" in summary["runs"]["ICE"]["command"]
    header = report.read_text().split("## The targets")[0]
    assert re.search(r"\* HILL: `stepstone reproduce --character 3d --task hill .*`, \d+\.\d minutes", header)
    assert re.search(r"\* ICE: `stepstone reproduce --character 3d --task ice .*`, \d+\.\d minutes", header)
    assert "### HILL" in report.read_text() and "### ICE" in report.read_text()


def test_stored_paths_load_as_example_experiments(tmp_path, database_url):
    folder = tmp_path / "paths"
    folder.mkdir()
    doc = {"schema": "stepstone.path/2", "task": "HILL", "method": "STOC2", "seed": 0, "budget": 10,
           "parameters": [{"name": "a"}], "theta0": {"a": 0.0}, "evaluations": 3, "simulations": 4,
           "stop_reason": "budget spent", "options": {"compare_gamma": 1.0}, "final": {"f_compare": float("nan")},
           "points": [{"gamma": g, "theta": {"a": g}, "f": 0.1, "terms": {}, "evaluations": i, "simulations": i,
                       "wall_s": 0.0, "kind": "advance"} for i, g in enumerate((0.0, 0.5, 1.0))]}
    physics = {"timestep_s": None, "foot_condim": None}  # the model it names: its job records it
    (folder / "hill-stoc2-seed0.json").write_text(json.dumps({**doc, "physics": physics}))
    (folder / "hill-hybrid-seed0.json").write_text(json.dumps({**doc, "method": "HYBRID"}))
    # a path scored under the old success test is never shown as an example
    (folder / "hill-stoc3-seed0.json").write_text(json.dumps({**doc, "method": "STOC3", "schema": "stepstone.path/1"}))
    storage = Storage(database_url)
    assert load_examples(storage, folder) == 1
    assert load_examples(storage, folder) == 0  # only into an empty database
    exp = storage.list_experiments()[0][0]
    jobs = [storage.get_job(i) for i in exp.job_ids]
    assert {j.method for j in jobs} == {"STOC2", "HYBRID"} and all(j.state == "finished" for j in jobs)
    assert [p.gamma for p in storage.points(jobs[0].id)] == [0.0, 0.5, 1.0]
    assert jobs[0].final == {"f_compare": None}  # NaN is not JSON: PostgreSQL refuses it
    models = {j.method: j.model for j in jobs}  # a document naming no model gives a job claiming none
    assert models == {"STOC2": {"physics": physics}, "HYBRID": None}
    storage.close()


def test_a_task_short_of_its_target_says_how_far_and_why_each_run_stopped():
    """The targets section, from the stored 3D summary: for each task whose target is not met, the
    closest run whose final controller does the task, and every target method's γ and stop reason."""
    from pathlib import Path

    from stepstone.tasks import get_task
    from stepstone_service.reproduce import report
    from stepstone_service.reproduce.common import fmt
    from stepstone_service.reproduce.paper import TARGET_METHODS

    summary = json.loads((Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "3d" / "summary.json")
                         .read_text())
    lines = report.targets_section({"3d": summary})
    for name, runs in summary["tasks"].items():
        task = get_task(name, "3d")
        rows = [(seed, m, runs[seed][m]) for seed in sorted(runs) for m in TARGET_METHODS if m in runs[seed]]
        met = all(report._reached(task, r) for _, _, r in rows)
        line = [x for x in lines if x.startswith(f"* 3d {name}: ")]
        assert len(line) == (0 if met else 1), (name, line)
        if met:
            continue
        done = [(seed, m, r) for seed, m, r in rows if r["walks_on"].get("done")]
        seed, m, best = max(done, key=lambda x: task.advance(x[2]["gamma_reached"]))
        assert f"closest with the task done: {m}" in line[0] and fmt(best["gamma_reached"]) in line[0]
        for seed, m, r in rows:  # every run, with its γ and why it stopped
            who = f"{m} seed {seed}" if len(runs) > 1 else m
            assert f"{who} {fmt(r['gamma_reached'])} ({r['stop_reason']}" in line[0], (who, line[0])


def test_the_report_names_the_lighter_3d_model_and_what_a_planted_foot_does_on_it():
    """The 3D results come from a lighter model than the character's own; the targets section says
    which tasks ran it and, from the stored model-options bench, how far a planted foot turns on it
    against the own model, so nobody reads the 3D numbers as the own model's."""
    from pathlib import Path

    from stepstone import bench
    from stepstone.tasks import TASK_NAMES, get_task
    from stepstone.tasks.base import Physics
    from stepstone_service.reproduce import report

    bench_dir = Path(__file__).resolve().parents[1] / "docs" / "bench"
    walks = {json.dumps(v["options"], sort_keys=True): v["walk"]
             for v in json.loads((bench_dir / "model-options-3d.json").read_text())["variants"]}
    (line,) = report.model_lines(["planar", "3d"], bench_dir)  # the planar tasks all run the own model
    models = {get_task(t, "3d").physics for t in TASK_NAMES} - {Physics()}
    assert models and line.startswith(f"* 3d: {bench.lighter_tasks_text('3d')} (")
    for p in models:  # every lighter model the tasks run, with its planted foot from the bench
        walk = walks[json.dumps(bench.physics_options(p), sort_keys=True)]
        assert f"on {p} a planted foot turns a median {walk['foot_turn_median_deg']:.0f}° per stance" in line
        assert f"(at most {walk['foot_turn_max_deg']:.0f}°)" in line
    assert f"own model {walks['{}']['foot_turn_median_deg']:.0f}°" in line
    assert report.model_lines(["3d"], None) == [line.split("; on ")[0] + "."]  # no bench stored: only which
