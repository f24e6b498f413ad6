"""The reproduction's multidimensional continuation step (`stepstone reproduce --regions-only`):
issue #16's regions, each covered several ways, measured.

* `REGIONS`: STEPUP over heights 0-0.5 m x the step edge 0.1 m nearer or farther, HILL over
  0-25 deg x every surface's friction 0.4-1.0 (the issue's two), and ICE over friction down to
  0.08 x a backpack of 0-10 kg (the paper's own example of a further axis), STOC2, seed 0.
* Each is covered three ways (`VARIANTS`): `ribs` (a spine along gamma, ribs along the axis
  from its points), `refined` (the same ribs, then refinement rounds adding ribs inside the
  gamma cells where a centre fails) and `lines` (separate 1-D paths along gamma, one per axis
  step: what separate 1-D jobs for the same coverage cost). A region document goes to
  `<out-dir>/regions/<name>-<variant>.json`; one already there whose spec is this one is kept,
  and a run cut off resumes from its checkpoint beside it.
* `<out-dir>/regions.json`: per region and variant, the evaluations, how far every line got,
  and the dense check at the cell centres and at random points of the box, with theta(gamma,
  value) blended between lines and, for comparison, the nearer line's own controller. The
  report's "Multidimensional continuation" section reads it.
"""

from __future__ import annotations

import collections
import json
import time
from collections.abc import Callable
from pathlib import Path

from stepstone import region
from stepstone.evaluation import BatchedEvaluator

SCHEMA = "stepstone.reproduction-regions/1"
FILE = "regions.json"
FOLDER = "regions"
GOAL = 0.95  # the share of cell centres where the interpolated controller does the task
REGIONS = {
    "stepup-edge": dict(task="STEPUP", axis="edge", axis_range=(-0.1, 0.1), gamma_target=0.5, rib_spacing=0.05),
    "hill-friction": dict(task="HILL", axis="friction", axis_range=(0.4, 1.0), gamma_target=25.0, rib_spacing=5.0),
    # the paper's own example beside friction: a load in a backpack (0-10 kg on the torso's back)
    "ice-backpack": dict(task="ICE", axis="backpack", axis_range=(0.0, 10.0), gamma_target=0.08, rib_spacing=0.03),
}
VARIANTS = {"ribs": dict(strategy="ribs"), "refined": dict(strategy="ribs", refine=2), "lines": dict(strategy="lines")}
# further variants of one region only: STEPUP's controllers are knife-edge along the height (a stored
# controller fails 6 mm higher a quarter of the time), so its ribs are also run with a gamma margin
EXTRA_VARIANTS = {"stepup-edge": {"margin25": dict(strategy="ribs", refine=2, gamma_margin=0.025),
                                  "margin50": dict(strategy="ribs", refine=2, gamma_margin=0.05),
                                  "margin50ribs900": dict(strategy="ribs", refine=2, gamma_margin=0.05,
                                                          rib_budget=900),
                                  # and a third round, every round also extending the ribs that ran out
                                  # of budget short of the box's edge (the top ribs of margin50ribs900)
                                  "margin50ribs900ext": dict(strategy="ribs", refine=3, gamma_margin=0.05,
                                                             rib_budget=900, extend_ribs=True)},
                 # ICE's ribs towards a heavy backpack run out of budget on the slippery end
                 "ice-backpack": {"extended": dict(strategy="ribs", refine=2, extend_ribs=True)}}
COMMON = dict(method="STOC2", seed=0, spine_budget=4000, rib_budget=300)


def variants_for(name: str) -> dict[str, dict]:
    return {**VARIANTS, **EXTRA_VARIANTS.get(name, {})}


def spec_for(name: str, variant: str) -> region.RegionSpec:
    return region.RegionSpec.build(**REGIONS[name], **{**COMMON, **variants_for(name)[variant]}).check()


def doc_file(root: Path, name: str, variant: str) -> Path:
    return root / FOLDER / f"{name}-{variant}.json"


def label(spec: dict) -> str:
    """A variant as the report names it: its strategy, its refinement rounds and robust scenarios if any."""
    robust = spec.get("robust")
    return (spec["strategy"] + (f", refined ×{spec['refine']}" if spec.get("refine") else "")
            + (f", margin {spec['gamma_margin']:g}" if spec.get("gamma_margin") else "")
            + (", short ribs extended" if spec.get("extend_ribs") else "")
            + (f", ribs {spec['rib_budget']}" if spec.get("rib_budget", COMMON["rib_budget"]) != COMMON["rib_budget"]
               else "")
            + (f", robust K={robust['scenarios']} {robust['magnitude']}" if robust else ""))


def load(root: Path) -> dict | None:
    f = root / FILE
    return json.loads(f.read_text()) if f.exists() else None


def run_one(root: Path, name: str, variant: str, *, log: Callable[[str], None]) -> dict:
    """The region document, run (or resumed) unless one with this spec is stored."""
    spec, f = spec_for(name, variant), doc_file(root, name, variant)
    if f.exists():
        doc = json.loads(f.read_text())
        if region.RegionSpec.model_validate(doc["spec"]).check() == spec and doc.get("check"):
            return doc
    f.parent.mkdir(parents=True, exist_ok=True)
    ck = f.with_suffix(".checkpoint.json")
    evaluator = BatchedEvaluator(character=spec.character)
    run = region.Region(spec, evaluator, checkpoint=json.loads(ck.read_text()) if ck.exists() else None)
    t0 = time.perf_counter()

    def save(r):
        tmp = ck.with_suffix(".tmp")
        tmp.write_text(json.dumps(r.checkpoint()))
        tmp.replace(ck)

    log(f"{name} {variant}: running ({run.evaluations()} evaluations already spent)")
    run.run(on_step=save)
    doc = run.document(check=region.dense_check(run.family(), spec, evaluator))
    f.write_text(json.dumps(doc) + "\n")
    ck.unlink(missing_ok=True)
    log(f"{name} {variant}: {doc['evaluations']} evaluations, {time.perf_counter() - t0:.0f} s")
    return doc


def _map(check: dict) -> list[str]:
    """The dense check as rows of '#' (done) and '.' (not), one row per gamma, value rising."""
    gs = sorted({c["gamma"] for c in check["cells"]})
    vs = sorted({c["value"] for c in check["cells"]})
    done = {(c["gamma"], c["value"]): c["done"] for c in check["cells"]}
    return ["".join("#" if done[(g, v)] else "." for v in vs) for g in gs]


def _counts(check: dict) -> dict:
    """A dense check without its cells (the spot check's likewise)."""
    out = {k: v for k, v in check.items() if k not in ("cells", "spot")}
    if "spot" in check:
        out["spot"] = {k: v for k, v in check["spot"].items() if k != "cells"}
    return out


def summary(doc: dict, family: region.Family, alt: dict, blend: dict | None = None) -> dict:
    check = doc["check"]
    reasons = collections.Counter((c["reason"] or "").split(" (")[0].split(":")[0] for c in check["cells"]
                                  if not c["done"])
    spine = doc.get("spine")
    return {"spec": doc["spec"], "evaluations": doc["evaluations"], "simulations": doc["simulations"],
            "wall_s": doc["wall_s"], "lines": len(doc["lines"]), "lines_along": doc["lines_along"],
            "spine": None if spine is None else {"gamma_reached": spine["gamma_reached"],
                                                  "evaluations": spine["evaluations"]},
            "reached": doc["reached"], "axes": doc["axes"],
            "refinement": doc.get("refinement", []),
            "check": _counts(check), "map": _map(check), "reasons": dict(reasons.most_common()),
            "interpolation": family.interpolation,
            "nearest_line": _counts(alt), "blend": None if blend is None else _counts(blend)}


def measure(root: Path, *, names=tuple(REGIONS), variants=None, command: str = "stepstone reproduce",
            log: Callable[[str], None] = lambda _: None) -> dict:
    """Runs (or reads back) every variant of every named region (`variants`: only these, where the
    region has them) and writes regions.json."""
    t0 = time.perf_counter()
    out = {"schema": SCHEMA, "command": command, "goal": GOAL, "common": COMMON, "entries": {}}
    old = load(root) or {}
    out["entries"].update(old.get("entries", {}))
    for name in names:
        for variant in variants_for(name):
            if variants is not None and variant not in variants:
                continue
            doc = run_one(root, name, variant, log=log)
            spec = region.RegionSpec.model_validate(doc["spec"]).check()
            fam, ev = region.Family.from_document(doc), BatchedEvaluator(character=spec.character)
            alt = region.dense_check(fam, spec, ev, interpolation="nearest-line")
            # a family whose own theta is not the blend (a margin's: the line before) is measured against it too
            blend = None if fam.interpolation == "linear" else region.dense_check(fam, spec, ev, interpolation="linear")
            out["entries"][f"{name}-{variant}"] = summary(doc, fam, alt, blend)
    out["wall_s"] = time.perf_counter() - t0
    (root / FILE).write_text(json.dumps(out, indent=1) + "\n")
    return out
