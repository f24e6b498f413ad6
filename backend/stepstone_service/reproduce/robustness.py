"""The reproduction's robustness step (`stepstone reproduce --robustness-only`, or
`--robustness` after the runs): every stored path of every character (every method and
seed) under the declared perturbation family (`stepstone.perturb`), and robustness.json,
which the report reads.

* the final controller (the last point's, at the path's γ reached, as the final report
  takes it): `continuation.robustness_report`, `RUNS` runs spread evenly over every kind
  and magnitude, seed `SEED` for every path, so every controller of a task meets the same
  scenarios;
* the interpolated controllers at every midpoint between consecutive path points:
  `continuation.family_robustness`, `RUNS_PER_MIDPOINT` runs each (every midpoint, none
  left out; the scenarios are drawn over the midpoints in turn, so every kind and
  magnitude gets its share along the path).

Each entry keeps a digest of its path file's points: the report shows an entry only while
its path file still holds those points, and calls it stale otherwise. The report runs
nothing; this step runs the simulations (a few minutes for both characters' stored paths
on two cores, the in-process `BatchedEvaluator`).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from stepstone import continuation, perturb
from stepstone.characters import character_names
from stepstone.evaluation import BatchedEvaluator
from stepstone.tasks import TASK_NAMES, get_task
from stepstone_service.reproduce.common import character_folder, ordered_tasks

FILE = "robustness.json"  # in the reproduction folder, every character's entries together
SCHEMA = "stepstone.reproduction-robustness/1"
RUNS = 40  # the final controller's perturbed runs: 4 per kind and magnitude
RUNS_PER_MIDPOINT = 2  # each interpolated controller's; over a path's midpoints every cell gets its share
SEED = 0
GOAL = 0.8  # issue #14: the robust continuation's survival on every planar task ...
GOAL_METHODS = ("HYBRID", "STOC2")  # ... for these methods
GOAL_CHARACTER = "planar"


def file_path(root: Path) -> Path:
    return root / FILE


def load(root: Path) -> dict | None:
    f = file_path(root)
    return json.loads(f.read_text()) if f.exists() else None


def digest(doc: dict) -> str:
    """What an entry was measured from: the path file's points (γ, θ and the rest), hashed."""
    return hashlib.sha256(json.dumps(doc["points"], sort_keys=True).encode()).hexdigest()[:16]


def key(character: str, file_name: str) -> str:
    return f"{character}/{file_name}"


def current(entry: dict, root: Path) -> bool:
    """Whether an entry still measures a stored path: its file holds the points it was measured from."""
    f = character_folder(root, entry["character"]) / "paths" / entry["file"]
    return f.exists() and digest(json.loads(f.read_text())) == entry["digest"]


def _trim(report: dict) -> dict:
    """A report without the family's description (stored once, at the top)."""
    return {k: v for k, v in report.items() if k != "family"}


def measure_path(f: Path, character: str, evaluator, *, runs: int = RUNS, runs_per_midpoint: int = RUNS_PER_MIDPOINT,
                 seed: int = SEED) -> dict:
    """One stored path's entry: its final controller's robustness report and its family robustness."""
    doc = json.loads(f.read_text())
    path = continuation.read_path(doc)
    task = get_task(doc["task"], character)
    t0 = time.perf_counter()
    entry = {"character": character, "task": task.name, "method": doc["method"], "seed": doc["seed"],
             "file": f.name, "digest": digest(doc), "points": len(path.points), "gamma": None,
             "robustness": None, "family": None}
    if path.points:
        theta = np.asarray(path.points[-1].vector(path.parameter_names))
        entry["gamma"] = path.gamma_reached
        entry["robustness"] = _trim(continuation.robustness_report(task, evaluator, path.gamma_reached, theta,
                                                                   runs=runs, seed=seed))
        family = _trim(continuation.family_robustness(path, task, evaluator, runs_per_point=runs_per_midpoint,
                                                      seed=seed))
        family.pop("failed")  # hundreds of scenarios; the counts and reasons stay
        family["points"] = [{"gamma": p["gamma"], "survived": p["survived"], "runs": p["runs"]}
                            for p in family["points"]]
        entry["family"] = family
    entry["wall_s"] = time.perf_counter() - t0
    return entry


def stored_paths(root: Path, characters: Sequence[str] | None = None,
                 tasks: Sequence[str] | None = None) -> list[tuple[str, Path]]:
    """(character, path file) of every stored path, characters in the registry's order, tasks in theirs."""
    out = []
    for character in characters or character_names():
        folder = character_folder(root, character) / "paths"
        if not folder.is_dir():
            continue
        files = sorted(folder.glob("*.json"))
        names = ordered_tasks({f.name.split("-", 1)[0].upper() for f in files})
        for name in names:
            if tasks is not None and name not in tasks:
                continue
            out += [(character, f) for f in files if f.name.split("-", 1)[0].upper() == name]
    return out


def measure(root: Path, *, characters: Sequence[str] | None = None, tasks: Sequence[str] | None = None,
            runs: int = RUNS, runs_per_midpoint: int = RUNS_PER_MIDPOINT, seed: int = SEED,
            command: str = "stepstone reproduce --robustness-only",
            evaluator_for: Callable[[str], object] = lambda character: BatchedEvaluator(character=character),
            log: Callable[[str], None] = lambda _: None) -> dict:
    """Measure every stored path (of `characters`, `tasks`; all by default) and write robustness.json:
    the settings, the command, the wall time, the software versions, the family and one entry per
    path. Entries of paths not measured this time are kept from the last file while their path is
    still stored."""
    old = load(root) or {}
    entries = {k: e for k, e in old.get("entries", {}).items()
               if (character_folder(root, e["character"]) / "paths" / e["file"]).exists()}
    settings = {"runs": int(runs), "runs_per_midpoint": int(runs_per_midpoint), "seed": int(seed),
                "midpoints": "all", "evaluator": "BatchedEvaluator (in-process)"}
    if old.get("settings") not in (None, settings) or old.get("family") not in (None, perturb.public()):
        entries = {}  # measured otherwise: nothing of it is comparable with what is measured now
    evaluators: dict[str, object] = {}
    t0 = time.perf_counter()
    for character, f in stored_paths(root, characters, tasks):
        evaluator = evaluators.setdefault(character, evaluator_for(character))
        e = measure_path(f, character, evaluator, runs=runs, runs_per_midpoint=runs_per_midpoint, seed=seed)
        entries[key(character, f.name)] = e
        fam = e["family"] or {}
        log(f"{character}/{f.name}: {_pct(e['robustness'])} of {runs}, family {_pct(fam)} of {fam.get('runs', 0)} "
            f"({e['wall_s']:.1f} s)")
    wall = time.perf_counter() - t0
    doc = {"schema": SCHEMA, "command": command, "settings": settings, "wall_s": wall,
           "versions": continuation.versions(), "family": perturb.public(), "family_text": perturb.describe(),
           "entries": dict(sorted(entries.items(), key=lambda kv: _order(kv[1])))}
    f = file_path(root)
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    return doc


def _order(e: dict) -> tuple:
    names = list(character_names())
    return (names.index(e["character"]) if e["character"] in names else len(names),
            TASK_NAMES.index(e["task"]) if e["task"] in TASK_NAMES else len(TASK_NAMES), e["task"], e["method"],
            e["seed"])


def _pct(report: dict | None) -> str:
    share = (report or {}).get("share")
    return "–" if share is None else f"{100 * share:.0f} %"
