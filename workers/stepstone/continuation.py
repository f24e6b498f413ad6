"""Running a method on a task: the glue the CLI, the service and the
reproduction share. Builds the problem from a task and options, runs or
resumes the method, and writes the path with everything a reader needs: the
task, the method, every parameter with its unit, theta0, the points, the
counts, the stop reason and the software versions."""

from __future__ import annotations

import dataclasses
import platform

import numpy as np

from stepstone import __version__, completion
from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate, Evaluator
from stepstone.methods import Method, Path, Problem, get_method
from stepstone.tasks import Task, get_task

MAX_BUDGET = 1_000_000


@dataclasses.dataclass(frozen=True)
class Options:
    """What a user may set for a run; None keeps the task's default."""

    budget: int = 1000
    seed: int = 0
    delta_gamma: float | None = None
    gamma_target: float | None = None
    c0: float | None = None
    window_scale: float = 1.0
    batch_size: int = 16

    def check(self, task: Task) -> Options:
        if not 1 <= self.budget <= MAX_BUDGET:
            raise InvalidInput(f"budget must be between 1 and {MAX_BUDGET}, got {self.budget}")
        if self.delta_gamma is not None and (not np.isfinite(self.delta_gamma) or self.delta_gamma == 0
                                             or np.sign(self.delta_gamma) != np.sign(task.delta_gamma)):
            raise InvalidInput(f"delta_gamma must be a nonzero number with the sign of {task.name}'s "
                               f"({task.delta_gamma:g})")
        if self.delta_gamma is not None and abs(self.delta_gamma) > abs(task.gamma_limit - task.gamma0):
            raise InvalidInput(f"delta_gamma {self.delta_gamma} is larger than {task.name}'s whole range")
        if self.gamma_target is not None:
            task.check_gamma(self.gamma_target)
            if task.advance(self.gamma_target) <= 0:
                raise InvalidInput(f"gamma_target must lie beyond gamma0 = {task.gamma0:g}")
        if self.c0 is not None and (not np.isfinite(self.c0) or self.c0 < 0):
            raise InvalidInput("c0 must be a finite number >= 0")
        if not (np.isfinite(self.window_scale) and 0 < self.window_scale <= 10):
            raise InvalidInput("window_scale must be in (0, 10]")
        if not 1 <= self.batch_size <= 256:
            raise InvalidInput("batch_size must be between 1 and 256")
        return self


def versions() -> dict:
    import mujoco

    return {"stepstone": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def make_problem(task: Task, evaluator: Evaluator, options: Options) -> Problem:
    return Problem.from_task(task, evaluator, delta_gamma=options.delta_gamma,
                             gamma_target=options.gamma_target, c0=options.c0,
                             window_scale=options.window_scale)


def make_method(task_name: str, method_name: str, options: Options, evaluator: Evaluator | None = None,
                checkpoint: dict | None = None, character: str | None = None) -> Method:
    """The method on `character`'s version of the task (default: the evaluator's character)."""
    character = character or getattr(evaluator, "character", "planar")
    task = get_task(task_name, character)
    options.check(task)
    cls = get_method(method_name)
    problem = make_problem(task, evaluator or BatchedEvaluator(character=character), options)
    if checkpoint is not None:
        return cls.restore(problem, checkpoint)
    return cls(problem, seed=options.seed, budget=options.budget, batch_size=options.batch_size)


def path_json(method: Method, task_name: str, options: Options, character: str = "planar") -> dict:
    task = get_task(task_name, character)
    path = method.path()
    path.meta.update({
        "parameters": [p.public() for p in task.parameters],
        "character": character,
        "gamma_unit": task.gamma_unit, "gamma0": task.gamma0,
        "delta_gamma": method.problem.delta_gamma, "gamma_target": method.problem.gamma_target,
        "c0": method.problem.c0, "options": dataclasses.asdict(options), "versions": versions(),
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


def honest_report(path: Path, task: Task, evaluator: Evaluator, compare_gamma: float | None) -> dict:
    """What the final report adds under the completion rules: the final controller and the
    interpolated one at the comparison gamma walking on, and the dense interpolation check."""
    out = {"walks_on": walks_on(task, evaluator, path.gamma_reached, np.asarray(path.points[-1].theta)),
           "interpolation": interpolation_check(path, task, evaluator)}
    if compare_gamma is not None and task.advance(path.gamma_reached) >= task.advance(compare_gamma) - 1e-12:
        out["walks_on_compare"] = walks_on(task, evaluator, compare_gamma, path.theta_at(compare_gamma))
    return out


def final_report(path: Path, task: Task, evaluator: Evaluator) -> dict:
    theta = np.asarray(path.points[-1].theta)
    return {"gamma": path.gamma_reached,
            "f": quality(task, evaluator, path.gamma_reached, theta),
            "robustness": robustness(task, evaluator, path.gamma_reached, theta),
            **honest_report(path, task, evaluator, task.compare_gamma)}
