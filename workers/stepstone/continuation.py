"""What the CLI, the service and the reproduction share around a run (a
`RunSpec` builds the method): the one path document, written with everything a
reader needs (the spec, every parameter with its unit, theta0, the points, the
counts, the stop reason, the final report and the software versions), and the
one final report: quality at the comparison gamma, robustness, walks on and
the dense interpolation check."""

from __future__ import annotations

import math
import platform

import numpy as np

from stepstone import __version__, completion, perturb
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.evaluation import Candidate, Evaluator
from stepstone.methods import Path
from stepstone.runspec import REPORT_MIN_RUNS, RunSpec
from stepstone.tasks import Task, check_path_model, model_stamp


def versions() -> dict:
    import mujoco

    return {"stepstone": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def read_path(doc: dict) -> Path:
    """A path document read for use against its task: its schema and fields (`Path.from_json`)
    and the model and controller it was adapted on (`tasks.check_path_model`)."""
    path = Path.from_json(doc)
    check_path_model(doc)
    return path


def path_document(path: Path, spec: RunSpec, *, final: dict | None = None, job: dict | None = None,
                  model: dict | None = None) -> dict:
    """The one path document (schema stepstone.path/2), from the CLI and the service alike:
    the path, its spec, every parameter with its unit, the resolved gammas, what it was adapted on
    besides θ (`physics`, the task's model settings, and `controller`, the control law's revision
    and constants: `model`, a `tasks.model_stamp` — a job's recorded one; by default this
    version's; `read_path` refuses a document whose model or controller is no longer the task's),
    the final report and the software versions. A half of `model` that is None (a job stored
    before it was recorded) is left out: the document does not claim a model it cannot vouch for."""
    task = spec.task_for()
    stamp = model_stamp(spec.task, spec.character) if model is None else model
    path.meta.update({
        "parameters": [p.public() for p in task.parameters], "character": spec.character,
        **{k: stamp[k] for k in ("physics", "controller") if stamp.get(k) is not None},
        "gamma_unit": task.gamma_unit, "gamma0": task.gamma0, "delta_gamma": spec.delta_gamma,
        "gamma_target": spec.gamma_target, "options": spec.options.model_dump(),
        "spec": spec.model_dump(mode="json"), "final": final, "versions": versions(),
        **({"job": job} if job is not None else {}),
    })
    return path.to_json()


def quality(task: Task, evaluator: Evaluator, gamma: float, theta: np.ndarray) -> float:
    """f at a fixed gamma, without the c_gamma term (nan if the controller fails there)."""
    return evaluator.evaluate(task, [Candidate(float(gamma), tuple(theta))])[0].f


def robustness(task: Task, evaluator: Evaluator, gamma: float, theta: np.ndarray, *, n: int = 16,
               seed: int = 0) -> dict:
    """The share of perturbed runs the controller survives: gamma within +-delta_gamma/2 (inside
    the task's range), starting speed +-10 %, the obstacle shifted +-5 cm."""
    rng = np.random.default_rng([seed, 77])
    lo, hi = sorted((task.gamma0, task.gamma_limit))
    cands = [Candidate(float(np.clip(gamma + rng.uniform(-0.5, 0.5) * abs(task.delta_gamma), lo, hi)),
                       tuple(theta), speed_scale=float(rng.uniform(0.9, 1.1)),
                       obstacle_shift_m=float(rng.uniform(-0.05, 0.05))) for _ in range(n)]
    results = evaluator.evaluate(task, cands)
    survived = sum(not r.failed for r in results)
    return {"share": survived / n, "survived": survived, "runs": n,
            "reasons": sorted({r.reason for r in results if r.failed})}




def _reason_head(result) -> str:
    """A failure's reason without its particulars: a run the simulation stopped by what stopped
    it ("a joint was overloaded", whichever joint), one that broke a task's rule by the rule
    ("slipped (a stance foot slid 0.069 m, step 2)" is "slipped")."""
    if result.status not in (kn.Status.DONE, kn.Status.RUNNING):
        return kn.STATUS_REASON[int(result.status)]
    return result.reason.split(" (", 1)[0]


def _share(results: list) -> dict:
    survived = sum(not r.failed for r in results)
    reasons: dict[str, int] = {}
    for r in results:
        if r.failed:
            reasons[_reason_head(r)] = reasons.get(_reason_head(r), 0) + 1
    return {"runs": len(results), "survived": survived, "share": survived / len(results) if results else None,
            "reasons": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0])))}


def _tally(scenarios: list[perturb.Perturbation], results: list) -> dict:
    """Survival overall, per kind and magnitude, per kind and per magnitude, and every failed run."""
    by_cell = {k: {m: [] for m in perturb.MAGNITUDES} for k in perturb.KINDS}
    for p, r in zip(scenarios, results, strict=True):
        by_cell[p.kind][p.magnitude].append(r)
    return {**_share(results),
            "by_kind": {k: {"small": _share(ms["small"]), "large": _share(ms["large"]),
                            "both": _share(ms["small"] + ms["large"])} for k, ms in by_cell.items()},
            "by_magnitude": {m: _share([r for ms in by_cell.values() for r in ms[m]]) for m in perturb.MAGNITUDES},
            "failed": [{**p.public(), "reason": r.reason} for p, r in zip(scenarios, results, strict=True)
                       if r.failed]}


def robustness_report(task: Task, evaluator: Evaluator, gamma: float, theta, *, runs: int = 40,
                      seed: int = 0) -> dict:
    """The controller at gamma under `runs` scenarios of the declared perturbation family
    (`stepstone.perturb`), spread evenly over every kind and both magnitudes, in one batch:
    the share survived overall, per kind and magnitude, per magnitude, the reasons (counted by
    their first words) and each failed scenario. At least REPORT_MIN_RUNS runs."""
    if int(runs) < REPORT_MIN_RUNS:
        raise InvalidInput(f"a robustness report needs at least {REPORT_MIN_RUNS} runs, got {runs}")
    scenarios = perturb.scenarios(task, int(runs), seed=seed)
    theta = tuple(float(t) for t in theta)
    results = evaluator.evaluate(task, [Candidate(float(gamma), theta, perturbation=p) for p in scenarios])
    return {"gamma": float(gamma), "seed": int(seed), **_tally(scenarios, results), "family": perturb.public()}


def family_robustness(path: Path, task: Task, evaluator: Evaluator, *, runs_per_point: int = 10,
                      seed: int = 0) -> dict:
    """The interpolated controllers at every midpoint between consecutive path points (as the
    interpolation check picks them), each under `runs_per_point` scenarios of the family, all
    in one batch. The scenarios are one list drawn over the midpoints in turn (stream 1 of the
    seed, so none is a `robustness_report`'s), so every kind and magnitude gets its share
    across the path even when a midpoint gets fewer runs than there are kinds × magnitudes:
    the survival per midpoint, and overall, per kind and magnitude, over all of them."""
    if int(runs_per_point) < 1:
        raise InvalidInput(f"runs per midpoint must be at least 1, got {runs_per_point}")
    gammas = [p.gamma for p in path.points]
    mids = [0.5 * (a + b) for a, b in zip(gammas, gammas[1:], strict=False) if a != b]
    k = int(runs_per_point)
    scenarios = perturb.scenarios(task, k * len(mids), seed=seed, stream=1)
    cands = [Candidate(float(g), tuple(float(t) for t in path.theta_at(g)), perturbation=p)
             for i, g in enumerate(mids) for p in scenarios[i * k:(i + 1) * k]]
    results = evaluator.evaluate(task, cands) if cands else []
    points = [{"gamma": g, **_share(results[i * k:(i + 1) * k])} for i, g in enumerate(mids)]
    return {"midpoints": len(mids), "runs_per_point": k, "seed": int(seed), **_tally(scenarios, results),
            "points": points, "family": perturb.public()}


WALK_ON_FOOTFALLS = completion.WALK_ON_FOOTFALLS


def walks_on(task: Task, evaluator: Evaluator, gamma: float, theta: np.ndarray) -> dict:
    """The controller at gamma, run WALK_ON_FOOTFALLS footfalls past its scored window in
    the new condition (on the step top, up the slope, on the ice, behind the box): does it
    complete the task, how many of those footfalls does it keep walking, and what its body
    did (worst joint torque with stops, non-foot contact, deepest penetration)."""
    r = evaluator.evaluate(task, [Candidate(float(gamma), tuple(float(t) for t in theta),
                                            extra_footfalls=WALK_ON_FOOTFALLS)])[0]
    return {"gamma": float(gamma), "done": not r.failed, "reason": r.reason,
            "walked_on": r.walked_on if not r.failed else 0, "of": WALK_ON_FOOTFALLS, "measures": r.measures}


def interpolation_check(path: Path, task: Task, evaluator: Evaluator) -> dict:
    """The interpolated controller at every midpoint between consecutive path points and at
    both end points: the share that completes the task, and where it does not."""
    gammas = [p.gamma for p in path.points]
    if not gammas:
        return {"share": None, "samples": 0, "failed_at": []}
    mids = [0.5 * (a + b) for a, b in zip(gammas, gammas[1:], strict=False) if a != b]
    picks = [gammas[0], *mids, gammas[-1]]
    results = evaluator.evaluate(task, [Candidate(g, tuple(path.theta_at(g))) for g in picks])
    done = sum(not r.failed for r in results)
    return {"share": done / len(picks), "done": done, "samples": len(picks),
            "failed_at": [{"gamma": g, "reason": r.reason} for g, r in zip(picks, results, strict=True) if r.failed]}


def final_report(path: Path, spec: RunSpec, evaluator: Evaluator) -> dict:
    """The post-run checks, not counted in the method's evaluations, the same from the CLI and
    the service: f at the comparison gamma (the interpolated controller, no c_gamma term), the
    robustness of the final controller (and, when `robustness_report_runs` asks for it, its
    per-kind robustness report), the final controller and the one at the comparison gamma
    walking on, and the dense interpolation check."""
    task = spec.task_for()
    final_theta = np.asarray(path.points[-1].vector(path.parameter_names))
    compare = spec.compare_gamma
    out: dict = {"gamma": path.gamma_reached, "f": path.points[-1].f, "compare_gamma": compare}
    reached = task.advance(path.gamma_reached) >= task.advance(compare) - 1e-12
    f_compare = quality(task, evaluator, compare, path.theta_at(compare)) if reached else None
    out["f_compare"] = None if f_compare is None or math.isnan(f_compare) else f_compare  # nan: it fails there
    out["fails_at_compare"] = reached and out["f_compare"] is None
    if spec.options.robustness_runs > 0:
        out["robustness"] = robustness(task, evaluator, path.gamma_reached, final_theta,
                                       n=spec.options.robustness_runs, seed=spec.seed)
    if spec.options.robustness_report_runs > 0:
        out["robustness_report"] = robustness_report(task, evaluator, path.gamma_reached, final_theta,
                                                     runs=spec.options.robustness_report_runs, seed=spec.seed)
    out["walks_on"] = walks_on(task, evaluator, path.gamma_reached, final_theta)
    out["interpolation"] = interpolation_check(path, task, evaluator)
    if reached:
        out["walks_on_compare"] = walks_on(task, evaluator, compare, path.theta_at(compare))
    return out


def walk_course(path: Path, course_obj, *, character: str = "planar", record: bool = False):
    """A path used online: `course_obj` (a `course.Course` of the path's task) walked with θ(γ)
    interpolated from the path's points (`Path.theta_at`), the nominal controller on plain
    ground. A course that asks for γ beyond the path, or of another task, is an InvalidInput."""
    from stepstone import course

    if course_obj.task != path.task:
        raise InvalidInput(f"course {course_obj.name!r} is a {course_obj.task} course, and this is a {path.task} path")
    if not path.points:
        raise InvalidInput("the path has no points")
    return course.run(course_obj, path.theta_at, character=character, gamma_reached=path.gamma_reached,
                      record=record)
