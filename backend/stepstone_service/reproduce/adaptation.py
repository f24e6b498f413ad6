"""The reproduction's robust adaptation step (`stepstone reproduce --robust-only`): issue #14's
goal, measured.

1. **Robust runs**: HYBRID and STOC2 on every task, seed 0 (another with `--seed`), for the planar
   character (and, with `--character 3d`, the 3D one), each at the budget of the non-robust run it is compared with
   (the reproduction's), with robust evaluation on and the final controller's 40-run robustness
   report (the same scenarios as robustness.json's, seed 0), in one or both `SETTINGS`: every
   candidate on K = 8 scenarios of the perturbation family, both magnitudes, a candidate failing
   when any of its 8 fails (`strict`) or when more than one does (`tolerant`: one failure of 8
   allowed, at a penalty of 0.125 on f). Each path goes to `<out-dir>/robust/paths/` (the 3D
   character's to `<out-dir>/3d/robust/paths/`; a tolerant one's name ends in `-tolerant`); a
   path already there whose spec is this one is kept (a run is minutes to an hour).
   Every stored run is measured, whatever its seed.
2. **Courses**: every robust path and its non-robust counterpart (`<out-dir>/paths/`, or
   `<out-dir>/3d/paths/`; the same task, method and seed) walks every built-in course of its
   task that it covers (`continuation.walk_course`).
3. `<out-dir>/robust.json`: per character, task, method and seed, the robust runs (per setting) and the non-robust
   run side by side — γ reached, evaluations, simulations, wall time, stop reason, survival per
   kind and magnitude — and the courses. The report's "Robust adaptation" section reads it.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import multiprocessing
import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from stepstone import continuation, course
from stepstone.runspec import RunSpec
from stepstone.tasks import model_mismatch
from stepstone_service.reproduce import robustness
from stepstone_service.reproduce.common import character_folder
from stepstone_service.reproduce.run import default_budget

SCHEMA = "stepstone.reproduction-robust/3"
FILE = "robust.json"
FOLDER = "robust"
METHODS = ("HYBRID", "STOC2")
TASKS = ("STEPUP", "STEPOVER", "PUSH", "HILL", "ICE")
RUN_ORDER = ("ICE", "HILL", "PUSH", "STEPUP", "STEPOVER")  # the quickest first: partial results early
METHOD_ORDER = ("STOC2", "HYBRID")  # STOC2's runs take a fraction of HYBRID's
CHARACTER = "planar"  # the character every robust run is for unless asked otherwise
CHARACTERS = ("planar", "3d")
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


def key(task: str, method: str, character: str = CHARACTER, seed: int = SEED) -> str:
    """An entry's name in robust.json: TASK/METHOD for the planar character, 3d/TASK/METHOD for
    another; /seedN after it for a seed other than `SEED`."""
    name = f"{task}/{method}" if character == CHARACTER else f"{character}/{task}/{method}"
    return name if seed == SEED else f"{name}/seed{seed}"


def budget_for(root: Path | None, task: str, method: str, character: str = CHARACTER) -> int:
    """The budget of the stored non-robust run a robust run is compared with (so both spend the
    same), else the reproduction's default for the task and character."""
    base = path_file(root, task, method, robust=False, character=character) if root is not None else None
    if base is not None and base.exists():
        return int(json.loads(base.read_text())["budget"])
    return default_budget(task, character)


def spec_for(task: str, method: str, *, seed: int = SEED, setting: str = STRICT, character: str = CHARACTER,
             root: Path | None = None) -> RunSpec:
    """The robust run's spec; its budget is `budget_for(root, ...)` (the default without a root)."""
    return RunSpec.build(task=task, method=method, character=character,
                         budget=budget_for(root, task, method, character), seed=seed,
                         options={"robust": dict(SETTINGS[setting]), "robustness_report_runs": REPORT_RUNS}).check()


def path_file(root: Path, task: str, method: str, *, robust: bool, seed: int = SEED, setting: str = STRICT,
              character: str = CHARACTER) -> Path:
    folder = character_folder(root, character)
    folder = folder / FOLDER / "paths" if robust else folder / "paths"
    suffix = "" if not robust or setting == STRICT else f"-{setting}"
    return folder / f"{task.lower()}-{method.lower()}-seed{seed}{suffix}.json"


def stored_seeds(root: Path, task: str, method: str, character: str = CHARACTER) -> list[int]:
    """The seeds of the robust runs stored for a task and method (any setting), in order."""
    folder = path_file(root, task, method, robust=True, character=character).parent
    pattern = re.compile(rf"{task.lower()}-{method.lower()}-seed(\d+)(-[a-z]+)?\.json")
    found = (pattern.fullmatch(f.name) for f in folder.glob("*.json")) if folder.is_dir() else ()
    return sorted({int(m.group(1)) for m in found if m})


def failed_at_start(doc: dict) -> bool:
    """A run that ended at its first evaluation: theta0 itself failed the (robust) check at gamma0,
    so the path has no point and no final controller to report."""
    return not doc.get("points") and doc.get("stop_reason") == "failed"


def current(f: Path, spec: RunSpec) -> bool:
    """A stored robust path made by this spec on the task's model as it is now (`model_mismatch`):
    a finished run with its final report, or one that failed at its start (`failed_at_start`;
    running it again fails the same way)."""
    if not f.exists():
        return False
    doc = json.loads(f.read_text())
    if model_mismatch(doc, spec.task, spec.character) is not None:
        return False
    return doc.get("spec") == spec.model_dump(mode="json") and (doc.get("final") is not None or failed_at_start(doc))


def run_one(task: str, method: str, out: str, setting: str = STRICT, character: str = CHARACTER,
            root: str | None = None, seed: int = SEED) -> dict:
    """One robust run to its end, its path document written to `out` (as `stepstone continue`);
    `root`: the reproduction folder whose non-robust run sets the budget."""
    from stepstone.evaluation import BatchedEvaluator

    spec = spec_for(task, method, seed=seed, setting=setting, character=character,
                    root=None if root is None else Path(root))
    evaluator = BatchedEvaluator(character=spec.character)
    t0 = time.perf_counter()
    path = spec.method_for(evaluator).run()
    wall = time.perf_counter() - t0
    final = continuation.final_report(path, spec, evaluator) if path.points else None
    doc = continuation.path_document(path, spec, final=final)
    Path(out).write_text(json.dumps(doc, indent=1) + "\n")
    return {"task": task, "method": method, "setting": setting, "character": character, "seed": seed,
            "wall_s": wall, "gamma_reached": doc["gamma_reached"]}


def run_all(root: Path, *, tasks: Sequence[str] = TASKS, methods: Sequence[str] = METHODS,
            settings: Sequence[str] = (STRICT,), character: str = CHARACTER, seeds: Sequence[int] = (SEED,),
            jobs: int = 2, log: Callable[[str], None] = lambda _: None) -> list[Path]:
    """Every robust run of `character` not stored yet, `jobs` at once (each in its own process, one core)."""
    todo, files = [], []
    for task in sorted(tasks, key=lambda t: RUN_ORDER.index(t) if t in RUN_ORDER else len(RUN_ORDER)):
        for method in sorted(methods, key=lambda m: METHOD_ORDER.index(m) if m in METHOD_ORDER else len(METHOD_ORDER)):
            for setting in settings:
                for seed in seeds:
                    f = path_file(root, task, method, robust=True, seed=seed, setting=setting, character=character)
                    files.append(f)
                    if current(f, spec_for(task, method, seed=seed, setting=setting, character=character, root=root)):
                        log(f"{f.name}: stored, kept")
                    else:
                        todo.append((task, method, setting, seed, f))
    if todo:
        todo[0][-1].parent.mkdir(parents=True, exist_ok=True)
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
            futures = {pool.submit(run_one, t, m, str(f), st, character, str(root), sd): f
                       for t, m, st, sd, f in todo}
            for fut in concurrent.futures.as_completed(futures):
                r = fut.result()
                if r["gamma_reached"] is None:  # no point: theta0 itself failed the robust check at gamma0
                    log(f"{futures[fut].name}: theta0 failed the robust check at gamma0, no path to report")
                else:
                    log(f"{futures[fut].name}: γ {r['gamma_reached']:g} in {r['wall_s'] / 60:.1f} min")
    return files


def _run_summary(doc: dict) -> dict:
    """A run's facts; its wall time is the method's at its last path point (as summary.json's)."""
    final = doc.get("final") or {}
    points = doc.get("points") or []
    return {"gamma_reached": doc.get("gamma_reached"), "evaluations": doc.get("evaluations"),
            "simulations": doc.get("simulations"), "stop_reason": doc.get("stop_reason"),
            "wall_s": points[-1].get("wall_s") if points else None, "robustness": final.get("robustness_report"),
            "failed_at_start": failed_at_start(doc)}


def walk_courses(doc: dict) -> dict:
    """Every built-in course of the path's task, for its character: walked, or why not (the path
    does not cover it)."""
    path = continuation.read_path(doc)
    character = doc.get("character") or CHARACTER
    out = {}
    for name, c_doc in course.COURSES.items():
        if c_doc["task"] != path.task:
            continue
        c = course.named(name, character)
        try:
            r = continuation.walk_course(path, c, character=character)
        except course.InvalidInput as err:
            out[name] = {"walked": False, "why": str(err)}
            continue
        out[name] = {"walked": True, "done": r.done, "reason": r.reason, "footfalls": r.footfalls,
                     "of": c.footfalls, "passed": sum(o["passed"] for o in r.obstacles),
                     "obstacles": len(r.obstacles)}
    return out


COURSE_VIDEO_SECONDS = 20.0  # a course video's length at most (its caption names the verdict on every frame)


def render_courses(root: Path, entries: dict, *, stored: dict | None = None,
                   log: Callable[[str], None] = lambda _: None) -> dict:
    """A video of each course, per character, that a robust path walked to its end (the first such
    path, in the entries' order; else the one that got farthest), in
    `<root>/videos/course-<name>.mp4` (`course-<name>-<character>.mp4` for a character not planar;
    keyed `<character>/<name>` then). A course whose `stored` entry (robust.json's
    `course_videos`) names the same path file with the same bytes (`path_sha256`), and whose video
    is there, keeps that video and entry: only what changed is rendered again."""
    from stepstone import render

    stored = stored or {}
    best: dict[str, tuple] = {}
    for e in entries.values():
        character = e.get("character", CHARACTER)
        for setting, r in e["robust"].items():
            for name, c in (r.get("courses") or {}).items():
                if not c.get("walked"):
                    continue
                k = name if character == CHARACTER else f"{character}/{name}"
                score = (c["done"], c["passed"], c["footfalls"])
                if k not in best or score > best[k][0]:
                    best[k] = (score, name, e, setting, r["path"])
    out = {}
    for k, (_, name, e, setting, rel) in best.items():
        text = (root / rel).read_bytes()
        digest = hashlib.sha256(text).hexdigest()
        character = e.get("character", CHARACTER)
        video = root / "videos" / (f"course-{name}.mp4" if character == CHARACTER else f"course-{name}-{character}.mp4")
        before = stored.get(k) or {}
        if before.get("path") == rel and before.get("path_sha256") == digest and (root / before["video"]).exists():
            out[k] = before
            log(f"{video.name}: its path is unchanged, kept")
            continue
        render.check_available()
        path = continuation.read_path(json.loads(text))
        walk = continuation.walk_course(path, course.named(name, character), character=character, record=True)
        video.parent.mkdir(parents=True, exist_ok=True)
        info = render.render_course(walk, video, max_seconds=COURSE_VIDEO_SECONDS)
        out[k] = {"video": str(video.relative_to(root)), "task": e["task"], "method": e["method"],
                  "character": character, "seed": e.get("seed", SEED), "setting": setting, "path": rel,
                  "path_sha256": digest, "done": walk.done, "reason": walk.reason,
                  "seconds": info.seconds, "bytes": info.bytes}
        log(f"{video.name}: {e['method']} {setting} {'done' if walk.done else walk.reason} ({info.seconds:.1f} s)")
    return out


def measure(root: Path, *, tasks: Sequence[str] = TASKS, methods: Sequence[str] = METHODS,
            settings: Sequence[str] = (STRICT,), character: str = CHARACTER, seeds: Sequence[int] = (SEED,),
            jobs: int = 2, command: str = "stepstone reproduce --robust-only", run_missing: bool = True,
            videos: bool = True,
            log: Callable[[str], None] = lambda _: None) -> dict:
    """Run what is missing of `tasks` × `methods` × `settings` × `seeds` for `character` (unless not
    `run_missing`), then measure every stored run of every character, task, method, seed and setting (a
    run stored earlier stays in robust.json whatever this call ran): walk the courses, render each
    course's best robust walk (`videos`), and write robust.json."""
    t0 = time.perf_counter()
    if run_missing:
        run_all(root, tasks=tasks, methods=methods, settings=settings, character=character, seeds=seeds, jobs=jobs,
                log=log)
    baseline_robustness = (robustness.load(root) or {}).get("entries", {})
    entries = {}
    for char in CHARACTERS:
        for task in TASKS:
            for method in METHODS:
                for seed in stored_seeds(root, task, method, char):
                    entry = _entry(root, char, task, method, seed, baseline_robustness)
                    if entry is None:
                        continue
                    entries[key(task, method, char, seed)] = entry
                    for setting, r in entry["robust"].items():
                        g = r["run"]["gamma_reached"]
                        log(f"{char} {task} {method} seed {seed} {setting}: " + (
                            "theta0 failed the robust check at gamma0" if g is None else
                            f"robust γ {g:g}, {_pct(r['run']['robustness'])} survived"))
    course_videos = render_courses(root, entries, stored=(load(root) or {}).get("course_videos"), log=log) \
        if videos else {}
    doc = {"schema": SCHEMA, "command": command, "settings": SETTINGS, "report_runs": REPORT_RUNS, "seed": SEED,
           "characters": [c for c in CHARACTERS if any(e["character"] == c for e in entries.values())],
           "wall_s": time.perf_counter() - t0, "versions": continuation.versions(),
           "entries": entries, "course_videos": course_videos}
    file_path(root).write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    return doc


def _entry(root: Path, character: str, task: str, method: str, seed: int, baseline_robustness: dict) -> dict | None:
    """One task, method and seed of a character: its stored robust runs (per setting) beside the
    non-robust run of that seed; None without a stored robust run."""
    runs = {}
    for setting in SETTINGS:
        f = path_file(root, task, method, robust=True, seed=seed, setting=setting, character=character)
        if current(f, spec_for(task, method, seed=seed, setting=setting, character=character, root=root)):
            doc = json.loads(f.read_text())
            runs[setting] = {"run": _run_summary(doc), "courses": {} if failed_at_start(doc) else walk_courses(doc),
                             "path": str(f.relative_to(root))}
    if not runs:
        return None
    entry = {"task": task, "method": method, "character": character, "seed": seed, "robust": runs,
             "baseline": None, "baseline_courses": None}
    base = path_file(root, task, method, robust=False, seed=seed, character=character)
    if base.exists():
        bdoc = json.loads(base.read_text())
        b = _run_summary(bdoc)
        stored = baseline_robustness.get(robustness.key(character, base.name))
        b["robustness"] = (stored or {}).get("robustness") if stored and robustness.current(stored, root) else None
        entry["baseline"], entry["baseline_courses"] = b, walk_courses(bdoc)
    return entry


def _pct(report: dict | None) -> str:
    share = (report or {}).get("share")
    return "–" if share is None else f"{100 * share:.0f} %"
