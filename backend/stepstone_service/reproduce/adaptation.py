"""The reproduction's robust adaptation step (`stepstone reproduce --robust-only`): issue #14's
goal, measured.

1. **Robust runs**: HYBRID and STOC2 on every planar task, seed 0, at the reproduction's
   budgets, with robust evaluation on and the final controller's 40-run robustness report (the
   same scenarios as robustness.json's, seed 0), in one or both `SETTINGS`: every candidate on
   K = 8 scenarios of the perturbation family, both magnitudes, a candidate failing when any of
   its 8 fails (`strict`) or when more than one does (`tolerant`: one failure of 8 allowed, at a
   penalty of 0.125 on f). Each path goes to `<out-dir>/robust/paths/` (a tolerant one's name
   ends in `-tolerant`); a path already there whose spec is this one is kept (a run is minutes
   to an hour).
2. **Courses**: every robust path and its non-robust counterpart (`<out-dir>/paths/`, the
   same task, method and seed) walks every built-in course of its task that it covers
   (`continuation.walk_course`).
3. `<out-dir>/robust.json`: per task and method, the robust runs (per setting) and the non-robust
   run side by side — γ reached, evaluations, simulations, wall time, stop reason, survival per
   kind and magnitude — and the courses. The report's "Robust adaptation" section reads it.
"""

from __future__ import annotations

import concurrent.futures
import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from stepstone import continuation, course
from stepstone.methods.path import Path as SolutionPath
from stepstone.runspec import RunSpec
from stepstone_service.reproduce import robustness
from stepstone_service.reproduce.run import default_budget

SCHEMA = "stepstone.reproduction-robust/2"
FILE = "robust.json"
FOLDER = "robust"
METHODS = ("HYBRID", "STOC2")
TASKS = ("STEPUP", "STEPOVER", "PUSH", "HILL", "ICE")
RUN_ORDER = ("ICE", "HILL", "PUSH", "STEPUP", "STEPOVER")  # the quickest first: partial results early
METHOD_ORDER = ("STOC2", "HYBRID")  # STOC2's runs take a fraction of HYBRID's
CHARACTER = "planar"
SEED = 0
SETTINGS = {  # the robust evaluations compared, by name; the first is the one every task runs
    "strict": {"scenarios": 8, "magnitude": "mixed", "max_fail_share": 0.0, "fail_penalty": 1.0},
    "tolerant": {"scenarios": 8, "magnitude": "mixed", "max_fail_share": 0.125, "fail_penalty": 1.0},
}
STRICT = "strict"
REPORT_RUNS = robustness.RUNS


def file_path(root: Path) -> Path:
    return root / FILE


def load(root: Path) -> dict | None:
    f = file_path(root)
    return json.loads(f.read_text()) if f.exists() else None


def spec_for(task: str, method: str, *, seed: int = SEED, setting: str = STRICT) -> RunSpec:
    return RunSpec.build(task=task, method=method, character=CHARACTER, budget=default_budget(task, CHARACTER),
                         seed=seed, options={"robust": dict(SETTINGS[setting]),
                                             "robustness_report_runs": REPORT_RUNS}).check()


def path_file(root: Path, task: str, method: str, *, robust: bool, seed: int = SEED, setting: str = STRICT) -> Path:
    folder = root / FOLDER / "paths" if robust else root / "paths"
    suffix = "" if not robust or setting == STRICT else f"-{setting}"
    return folder / f"{task.lower()}-{method.lower()}-seed{seed}{suffix}.json"


def current(f: Path, spec: RunSpec) -> bool:
    """A stored robust path made by this spec (a finished run with its final report)."""
    if not f.exists():
        return False
    doc = json.loads(f.read_text())
    return doc.get("spec") == spec.model_dump(mode="json") and doc.get("final") is not None


def run_one(task: str, method: str, out: str, setting: str = STRICT) -> dict:
    """One robust run to its end, its path document written to `out` (as `stepstone continue`)."""
    from stepstone.evaluation import BatchedEvaluator

    spec = spec_for(task, method, setting=setting)
    evaluator = BatchedEvaluator(character=spec.character)
    t0 = time.perf_counter()
    path = spec.method_for(evaluator).run()
    wall = time.perf_counter() - t0
    final = continuation.final_report(path, spec, evaluator) if path.points else None
    doc = continuation.path_document(path, spec, final=final)
    Path(out).write_text(json.dumps(doc, indent=1) + "\n")
    return {"task": task, "method": method, "setting": setting, "wall_s": wall, "gamma_reached": doc["gamma_reached"]}


def run_all(root: Path, *, tasks: Sequence[str] = TASKS, methods: Sequence[str] = METHODS,
            settings: Sequence[str] = (STRICT,), jobs: int = 2,
            log: Callable[[str], None] = lambda _: None) -> list[Path]:
    """Every robust run not stored yet, `jobs` at once (each in its own process, one core)."""
    todo, files = [], []
    for task in sorted(tasks, key=lambda t: RUN_ORDER.index(t) if t in RUN_ORDER else len(RUN_ORDER)):
        for method in sorted(methods, key=lambda m: METHOD_ORDER.index(m) if m in METHOD_ORDER else len(METHOD_ORDER)):
            for setting in settings:
                f = path_file(root, task, method, robust=True, setting=setting)
                files.append(f)
                if current(f, spec_for(task, method, setting=setting)):
                    log(f"{f.name}: stored, kept")
                else:
                    todo.append((task, method, setting, f))
    if todo:
        (root / FOLDER / "paths").mkdir(parents=True, exist_ok=True)
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
            futures = {pool.submit(run_one, t, m, str(f), st): f for t, m, st, f in todo}
            for fut in concurrent.futures.as_completed(futures):
                r = fut.result()
                log(f"{futures[fut].name}: γ {r['gamma_reached']:g} in {r['wall_s'] / 60:.1f} min")
    return files


def _run_summary(doc: dict) -> dict:
    """A run's facts; its wall time is the method's at its last path point (as summary.json's)."""
    final = doc.get("final") or {}
    points = doc.get("points") or []
    return {"gamma_reached": doc.get("gamma_reached"), "evaluations": doc.get("evaluations"),
            "simulations": doc.get("simulations"), "stop_reason": doc.get("stop_reason"),
            "wall_s": points[-1].get("wall_s") if points else None, "robustness": final.get("robustness_report")}


def walk_courses(doc: dict) -> dict:
    """Every built-in course of the path's task: walked, or why not (the path does not cover it)."""
    path = SolutionPath.from_json(doc)
    out = {}
    for name, c_doc in course.COURSES.items():
        if c_doc["task"] != path.task:
            continue
        c = course.named(name, CHARACTER)
        try:
            r = continuation.walk_course(path, c, character=CHARACTER)
        except course.InvalidInput as err:
            out[name] = {"walked": False, "why": str(err)}
            continue
        out[name] = {"walked": True, "done": r.done, "reason": r.reason, "footfalls": r.footfalls,
                     "of": c.footfalls, "passed": sum(o["passed"] for o in r.obstacles),
                     "obstacles": len(r.obstacles)}
    return out


def render_courses(root: Path, entries: dict, *, log: Callable[[str], None] = lambda _: None) -> dict:
    """A video of each course that a robust path walked to its end (the first such path, in the
    entries' order; else the one that got farthest), in `<root>/videos/course-<name>.mp4`."""
    from stepstone import render

    render.check_available()
    best: dict[str, tuple] = {}
    for e in entries.values():
        for setting, r in e["robust"].items():
            for name, c in (r.get("courses") or {}).items():
                if not c.get("walked"):
                    continue
                score = (c["done"], c["passed"], c["footfalls"])
                if name not in best or score > best[name][0]:
                    best[name] = (score, e, setting, r["path"])
    out = {}
    for name, (_, e, setting, rel) in best.items():
        path = SolutionPath.from_json(json.loads((root / rel).read_text()))
        walk = continuation.walk_course(path, course.named(name, CHARACTER), character=CHARACTER, record=True)
        video = root / "videos" / f"course-{name}.mp4"
        video.parent.mkdir(parents=True, exist_ok=True)
        info = render.render_course(walk, video)
        out[name] = {"video": str(video.relative_to(root)), "task": e["task"], "method": e["method"],
                     "setting": setting, "path": rel, "done": walk.done, "reason": walk.reason,
                     "seconds": info.seconds, "bytes": info.bytes}
        log(f"{video.name}: {e['method']} {setting} {'done' if walk.done else walk.reason} ({info.seconds:.1f} s)")
    return out


def measure(root: Path, *, tasks: Sequence[str] = TASKS, methods: Sequence[str] = METHODS,
            settings: Sequence[str] = (STRICT,), jobs: int = 2, command: str = "stepstone reproduce --robust-only",
            run_missing: bool = True, videos: bool = True, log: Callable[[str], None] = lambda _: None) -> dict:
    """Run what is missing of `tasks` × `methods` × `settings` (unless not `run_missing`), then
    measure every stored run of every task, method and setting (a run stored earlier stays in
    robust.json whatever this call ran): walk the courses, render each course's best robust walk
    (`videos`), and write robust.json."""
    t0 = time.perf_counter()
    if run_missing:
        run_all(root, tasks=tasks, methods=methods, settings=settings, jobs=jobs, log=log)
    baseline_robustness = (robustness.load(root) or {}).get("entries", {})
    entries = {}
    for task in TASKS:
        for method in METHODS:
            runs = {}
            for setting in SETTINGS:
                f = path_file(root, task, method, robust=True, setting=setting)
                if current(f, spec_for(task, method, setting=setting)):
                    doc = json.loads(f.read_text())
                    runs[setting] = {"run": _run_summary(doc), "courses": walk_courses(doc),
                                     "path": str(f.relative_to(root))}
            if not runs:
                continue
            entry = {"task": task, "method": method, "seed": SEED, "robust": runs,
                     "baseline": None, "baseline_courses": None}
            base = path_file(root, task, method, robust=False)
            if base.exists():
                bdoc = json.loads(base.read_text())
                b = _run_summary(bdoc)
                stored = baseline_robustness.get(robustness.key(CHARACTER, base.name))
                b["robustness"] = (stored or {}).get("robustness") if stored and robustness.current(stored, root) \
                    else None
                entry["baseline"], entry["baseline_courses"] = b, walk_courses(bdoc)
            entries[f"{task}/{method}"] = entry
            for setting, r in runs.items():
                log(f"{task} {method} {setting}: robust γ {r['run']['gamma_reached']:g}, "
                    f"{_pct(r['run']['robustness'])} survived")
    course_videos = render_courses(root, entries, log=log) if videos else {}
    doc = {"schema": SCHEMA, "command": command, "settings": SETTINGS, "report_runs": REPORT_RUNS, "seed": SEED,
           "character": CHARACTER, "wall_s": time.perf_counter() - t0, "versions": continuation.versions(),
           "entries": entries, "course_videos": course_videos}
    file_path(root).write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    return doc


def _pct(report: dict | None) -> str:
    share = (report or {}).get("share")
    return "–" if share is None else f"{100 * share:.0f} %"
