"""Example experiments: the reproduction's stored paths, loaded into an empty
database so a new user sees the paper's figures without waiting."""

from __future__ import annotations

import json
import logging
import math
from collections import defaultdict
from pathlib import Path

from stepstone.characters import character_names
from stepstone.methods.path import SCHEMA as PATH_SCHEMA
from stepstone_service import bundled
from stepstone_service.reproduce.common import character_folder
from stepstone_service.storage import Storage

log = logging.getLogger("stepstone.examples")
_REPRODUCTION = bundled.folder("reproduction", "docs/reproduction")  # the wheel's copy, or the repository's


def example_folders() -> tuple[Path, ...]:
    """Every registered character's reproduced paths (the reproduction's folder layout)."""
    return tuple(character_folder(_REPRODUCTION, c) / "paths" for c in character_names())


def _no_nan(obj):
    """JSON without NaN (PostgreSQL's json type refuses it): NaN becomes null."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: _no_nan(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_no_nan(v) for v in obj]
    return obj


def _model(doc: dict) -> dict | None:
    """The model a path document names (`tasks.model_stamp`'s halves it has), for its job to record."""
    model = {k: doc[k] for k in ("physics", "controller") if doc.get(k) is not None}
    return model or None


def load_examples(storage: Storage, folder: Path | tuple[Path, ...] | None = None) -> int:
    """Import every (character, task, seed) group of path files as one finished experiment,
    once: only into a database that has no experiments yet. Returns how many were made."""
    folders = [folder] if isinstance(folder, Path) else list(folder or example_folders())
    if not any(f.is_dir() for f in folders) or storage.list_experiments(limit=1)[1] > 0:
        return 0
    groups: dict[tuple[str, str, int], list[dict]] = defaultdict(list)
    for f in sorted(p for d in folders if d.is_dir() for p in d.glob("*.json")):
        doc = _no_nan(json.loads(f.read_text()))
        if doc.get("schema") != PATH_SCHEMA:  # scored under other rules: never shown as if it were current
            log.warning("skipping %s: schema %r, not %r", f, doc.get("schema"), PATH_SCHEMA)
            continue
        groups[(doc.get("character", "planar"), doc["task"], doc["seed"])].append(doc)
    made = 0
    for (character, task, seed), docs in sorted(groups.items()):
        first = docs[0]
        storage.import_experiment(
            task=task, seed=seed, budget=first["budget"], character=character,
            options={**first.get("options", {}), "example": True},
            compare_gamma=(first.get("options") or {}).get("compare_gamma"),
            jobs=[{"method": d["method"], "points": [{**p, "theta": p["theta"]} for p in d["points"]],
                   "evaluations": d["evaluations"], "simulations": d["simulations"],
                   "stop_reason": d["stop_reason"], "final": d.get("final"), "model": _model(d)} for d in docs])
        made += 1
    log.info("loaded %d example experiments from %s", made, ", ".join(str(f) for f in folders))
    return made
