"""Example experiments: the reproduction's stored paths, loaded into an empty
database so a new user sees the paper's figures without waiting."""

from __future__ import annotations

import json
import logging
import math
from collections import defaultdict
from pathlib import Path

from stepstone_service.storage import Storage

log = logging.getLogger("stepstone.examples")
EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "paths"


def _no_nan(obj):
    """JSON without NaN (PostgreSQL's json type refuses it): NaN becomes null."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: _no_nan(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_no_nan(v) for v in obj]
    return obj


def load_examples(storage: Storage, folder: Path = EXAMPLES) -> int:
    """Import every (task, seed) group of path files as one finished experiment, once:
    only into a database that has no experiments yet. Returns how many were made."""
    if not folder.is_dir() or storage.list_experiments(limit=1)[1] > 0:
        return 0
    groups: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for f in sorted(folder.glob("*.json")):
        doc = _no_nan(json.loads(f.read_text()))
        groups[(doc["task"], doc["seed"])].append(doc)
    made = 0
    for (task, seed), docs in sorted(groups.items()):
        first = docs[0]
        storage.import_experiment(
            task=task, seed=seed, budget=first["budget"], character=first.get("character", "planar"),
            options={**first.get("options", {}), "example": True},
            compare_gamma=(first.get("options") or {}).get("compare_gamma"),
            jobs=[{"method": d["method"], "points": [{**p, "theta": p["theta"]} for p in d["points"]],
                   "evaluations": d["evaluations"], "simulations": d["simulations"],
                   "stop_reason": d["stop_reason"], "final": d.get("final")} for d in docs])
        made += 1
    log.info("loaded %d example experiments from %s", made, folder)
    return made
