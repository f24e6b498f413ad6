"""The reproduction folder, shared by running and reporting: each character's subfolder,
its summary.json, and how the tables order tasks and methods (the registries' order)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from stepstone.characters import character_names
from stepstone.methods import METHODS, PAPER_METHODS
from stepstone.tasks import TASK_NAMES

SUBFOLDER = {"planar": ""}  # the planar character's runs lie in the folder itself, any other's in <name>/


def character_folder(root: Path, character: str) -> Path:
    return root / SUBFOLDER.get(character, character)


def write_summary(root: Path, character: str, doc: dict) -> Path:
    f = character_folder(root, character) / "summary.json"
    f.write_text(json.dumps(doc, indent=1) + "\n")
    return f


def task_runs(summary: dict) -> dict[str, dict]:
    """Which command made each task of a character's summary and how long it ran ({"command",
    "wall_s"}, the wall time of the whole command); a summary written before it said so was made
    by its one command."""
    runs = dict(summary.get("runs") or {})
    for task in summary.get("tasks", {}):
        runs.setdefault(task, {"command": summary.get("command", "stepstone reproduce"),
                               "wall_s": summary.get("wall_s", 0.0)})
    return runs


def load_summaries(root: Path) -> dict[str, dict]:
    """Every character's stored summary under the reproduction folder, by character."""
    out = {}
    for character in character_names():
        f = character_folder(root, character) / "summary.json"
        if f.exists():
            doc = json.loads(f.read_text())
            doc["tasks"] = {task: {int(seed): rows for seed, rows in runs.items()}
                            for task, runs in doc["tasks"].items()}
            out[character] = doc
    return out


def ordered_tasks(names) -> list[str]:
    """`names` in the task registry's order; any it does not know after them, as given."""
    names = list(names)
    return [t for t in TASK_NAMES if t in names] + [t for t in names if t not in TASK_NAMES]


def ordered_methods(names) -> list[str]:
    """`names` in the method registry's order, the paper's methods first."""
    order = [*PAPER_METHODS, *(m for m in METHODS if m not in PAPER_METHODS)]
    return [m for m in order if m in names]


def fmt(x, digits=3):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)
