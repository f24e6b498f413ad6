"""Running a reproduction: plan the experiments, run them through the service's own
storage and an in-process `Runner` (the code `stepstone serve` runs), export the paths as
JSON and summarise them into the character's summary.json, which the report reads."""

from __future__ import annotations

import json
import time
from pathlib import Path

from stepstone.runspec import ExperimentSpec
from stepstone.tasks import get_task
from stepstone_service import paths as path_docs
from stepstone_service.reproduce.common import character_folder, load_summaries, task_runs, write_summary
from stepstone_service.reproduce.paper import landmarks
from stepstone_service.runner import Runner, make_evaluator
from stepstone_service.settings import Settings
from stepstone_service.storage import Storage

# Evaluations per run, per task (every character); a task not listed gets the fallback.
# STEPOVER "about twice as slow" as STEPUP (the paper): 1.5 times the budget.
# The 3D character runs the same budgets (issue #15 item 3: the paper's results on its kind of
# character need the paper's effort, not a tenth of it); measured: 29.3 min here for the whole 3D
# reproduction (see docs/measurements.md#3d-budgets).
DEFAULT_BUDGET = {"STEPUP": 8000, "STEPOVER": 12000, "PUSH": 2500, "HILL": 2500, "ICE": 2000}
FALLBACK_BUDGET = 2500
SEEDED_TASKS = ("STEPUP",)  # the tasks run with several seeds (--seeds)
STEPUP_SEEDS = 3


def default_budget(task: str, character: str = "planar") -> int:
    """The reproduction's budget for `task`; the same for every character (`character` is kept so
    callers need not know that)."""
    return DEFAULT_BUDGET.get(task, FALLBACK_BUDGET)


def plan(tasks, methods, budget, seed, seeds_stepup, character: str = "planar") -> list[dict]:
    runs = []
    for name in tasks:
        seeds = [seed + k for k in range(seeds_stepup)] if name in SEEDED_TASKS else [seed]
        for s in seeds:
            runs.append({"task": name, "methods": list(methods), "budget": budget or default_budget(name, character),
                         "seed": s, "character": character})
    return runs


def run_experiments(storage: Storage, runs: list[dict], evaluator, *, jobs: int, progress=None) -> list[int]:
    specs = [ExperimentSpec(task=r["task"], methods=r["methods"], budget=r["budget"], seed=r["seed"],
                            character=r.get("character", "planar"), options={"robustness_runs": 16}).check()
             for r in runs]
    ids = [storage.create_experiment(spec).id for spec in specs]
    runner = Runner(storage, evaluator, max_jobs=jobs, lease_s=120, poll_s=0.2).start()
    try:
        while True:
            all_jobs = [storage.get_job(j) for e in ids for j in storage.get_experiment(e).job_ids]
            if progress is not None:
                progress(all_jobs)
            if all(j.state in ("finished", "failed", "cancelled") for j in all_jobs):
                break
            time.sleep(1.0)
    finally:
        runner.stop()
    return ids


def export(storage: Storage, experiment_ids: list[int], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for e in experiment_ids:
        exp = storage.get_experiment(e)
        for j in exp.job_ids:
            job = storage.get_job(j)
            doc = path_docs.job_path_json(job, storage.points(j))
            doc["experiment"] = {"task": exp.task, "seed": exp.seed, "methods": exp.methods}
            f = folder / f"{job.task.lower()}-{job.method.lower()}-seed{job.seed}.json"
            f.write_text(json.dumps(doc, indent=1) + "\n")
            files.append(f)
    return files


def landmark_evaluations(doc: dict, landmark: float) -> int | None:
    task = get_task(doc["task"], doc.get("character", "planar"))
    for p in doc["points"]:
        if task.advance(p["gamma"]) >= task.advance(landmark) - 1e-9:
            return p["evaluations"]
    return None


def summarise(files: list[Path]) -> dict:
    """Per task, per seed, per method: what the stored paths say."""
    out: dict = {}
    for f in files:
        doc = json.loads(f.read_text())
        task = doc["task"]
        character = doc.get("character", "planar")
        final = doc.get("final") or {}
        row = {
            "file": f.name, "character": character, "seed": doc["seed"],
            "method": doc["method"], "gamma_reached": doc["gamma_reached"],
            "evaluations": doc["evaluations"], "simulations": doc["simulations"], "stop_reason": doc["stop_reason"],
            "wall_s": doc["points"][-1]["wall_s"] if doc["points"] else 0.0,
            "f_compare": final.get("f_compare"), "compare_gamma": final.get("compare_gamma"),
            "robustness": (final.get("robustness") or {}).get("share"),
            "landmarks": {str(g): landmark_evaluations(doc, g) for g in landmarks(task, character)},
            "interpolation": final.get("interpolation") or {"share": None, "samples": 0},
            "walks_on": final.get("walks_on") or {}, "walks_on_compare": final.get("walks_on_compare") or {},
            "points": [(p["evaluations"], p["gamma"], p["kind"]) for p in doc["points"]],
        }
        out.setdefault(task, {}).setdefault(doc["seed"], {})[doc["method"]] = row
    for runs in out.values():
        for methods in runs.values():
            ref = (methods.get("HYBRID") or {}).get("f_compare")
            for row in methods.values():
                f = row["f_compare"]
                row["ratio_to_hybrid"] = (f / ref) if (f is not None and ref) else None
    return out


def run(root: Path, runs: list[dict], *, character: str = "planar", jobs: int = 2, evaluator: str = "ray",
        command: str = "stepstone reproduce", progress=None) -> tuple[list[Path], float]:
    """Run the planned experiments (`plan`) for one character into its folder under `root`, export
    their paths and write its summary.json. The tasks run replace their stored paths (and the
    database is made anew); the character's other tasks keep theirs, so a reproduction can be
    brought up task by task, and the summary says which command made each task (`runs`).
    Returns the path files written and the wall time (s); `progress(jobs)` is called about every
    second."""
    out_dir = character_folder(root, character)
    db, paths = out_dir / "runs.db", out_dir / "paths"
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = {r["task"] for r in runs}
    if db.exists():
        db.unlink()
    for f in paths.glob("*.json") if paths.is_dir() else ():
        if f.name.split("-", 1)[0] in {t.lower() for t in tasks}:
            f.unlink()
    before = load_summaries(root).get(character) or {}
    evaluator_ = make_evaluator(Settings(evaluator=evaluator))
    storage = Storage(f"sqlite:///{db.resolve()}")
    try:
        t0 = time.perf_counter()
        ids = run_experiments(storage, runs, evaluator_, jobs=jobs, progress=progress)
        files = export(storage, ids, paths)
        wall = time.perf_counter() - t0
        made_by = {task: r for task, r in task_runs(before).items()
                   if task not in tasks and task in before.get("tasks", {})}
        made_by.update({task: {"command": command, "wall_s": wall} for task in tasks})
        write_summary(root, character, {"character": character, "command": command, "wall_s": wall,
                                        "runs": made_by, "tasks": summarise(sorted(paths.glob("*.json")))})
    finally:
        storage.close()
    return files, wall

