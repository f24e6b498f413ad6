"""Region jobs (stepstone.region) in the service: what a region job holds, read back from its
checkpoint — the live map, the region document, the controller and its motion at a point
(gamma, value) of the box.

A region job is a job row whose `region` column holds its `RegionSpec`; the runner runs it
(`Runner._execute_region`) and stores, after every continuation step, the region's checkpoint
(every finished sub-run's path, the running one's method state). Everything here is built from
that checkpoint, so it is current while the job runs and needs no table of its own.
"""

from __future__ import annotations

import threading

from stepstone.region import Region, RegionSpec, interpolation_for
from stepstone_service import motion, paths
from stepstone_service.records import JobRecord


def budget_of(spec: RegionSpec) -> int:
    """The evaluations a region may spend at most (exact once its ribs are planned)."""
    return Region(spec, None).budget()


def _region(job: JobRecord, checkpoint: dict | None) -> Region:
    if job.region is None:
        raise ValueError(f"job {job.id} runs one path, not a region")
    return Region(job.region_spec, None, checkpoint=checkpoint)


def region_map(job: JobRecord, checkpoint: dict | None) -> dict:
    """What the dashboard's map draws: the box, every controller so far, the sub-runs, the
    refinement rounds run so far and, once the job has finished, the dense check at the cell
    centres and at random points."""
    r = _region(job, checkpoint)
    t, a, s = r.task, r.axis, r.spec
    return {"job_id": job.id, "state": job.state, "task": t.name, "character": s.character, "method": s.method,
            "strategy": s.strategy,
            "axes": [{"name": t.gamma_name, "unit": t.gamma_unit, "from": t.gamma0, "to": s.gamma_target},
                     {"name": a.name, "unit": a.unit, "title": a.title, "value0": a.value0,
                      "from": s.axis_range[0], "to": s.axis_range[1]}],
            "points": r.map_points(), "subruns": r.subrun_summary(), "refine": s.refine, "extend_ribs": s.extend_ribs,
            "gamma_margin": s.gamma_margin, "interpolation": interpolation_for(s),
            "robust": None if s.robust is None else s.robust.model_dump(mode="json"),
            "refinement": r.refinement_summary(), "evaluations": r.evaluations(),
            "budget": r.budget(), "check": (job.final or {}).get("check")}


def region_document(job: JobRecord, checkpoint: dict | None) -> dict:
    """The region as a `stepstone.region/1` document (the CLI's `stepstone region` writes the same),
    with the job it came from."""
    doc = _region(job, checkpoint).document(check=(job.final or {}).get("check"), model=job.model or {})
    doc["job"] = {"id": job.id, "state": job.state}
    return doc


def point(job: JobRecord, checkpoint: dict | None, gamma: float, value: float):
    """The region and theta(gamma, value) (an InvalidInput where the family does not reach; a
    `Conflict` for a job adapted on another model or controller, `paths.check_model`)."""
    paths.check_model(job)
    r = _region(job, checkpoint)
    theta = r.family().theta_at(float(gamma), float(value))  # InvalidInput where the family does not reach
    return r, theta


def controller_at(job: JobRecord, checkpoint: dict | None, gamma: float, value: float) -> dict:
    """theta(gamma, value), interpolated between the region's lines (on a line: its controller)."""
    r, theta = point(job, checkpoint, gamma, value)
    return {"job_id": job.id, "task": job.task, "gamma": float(gamma), "gamma_unit": r.task.gamma_unit,
            "axis": r.axis.name, "value": float(value), "axis_unit": r.axis.unit, "theta": r.task.named(theta),
            "units": {p.name: p.unit for p in r.task.parameters}}


def motion_at(job: JobRecord, checkpoint: dict | None, gamma: float, value: float, *,
              slots: threading.Semaphore | None = None) -> dict:
    """The motion of theta(gamma, value) in the scene at that point of the box."""
    r, theta = point(job, checkpoint, gamma, value)
    out = motion.simulated(job, gamma, theta, fields=r.axis.candidate_fields(value), slots=slots)
    out["axis"], out["value"] = r.axis.name, float(value)
    return out

