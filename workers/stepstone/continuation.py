"""Running a method on a task: the glue the CLI, the service and the
reproduction share. Builds the problem from a task and options, runs or
resumes the method, and writes the path with everything a reader needs: the
task, the method, every parameter with its unit, theta0, the points, the
counts, the stop reason and the software versions."""

from __future__ import annotations

import dataclasses
import platform

import numpy as np

from stepstone import __version__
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


def final_report(path: Path, task: Task, evaluator: Evaluator) -> dict:
    theta = np.asarray(path.points[-1].theta)
    return {"gamma": path.gamma_reached,
            "f": quality(task, evaluator, path.gamma_reached, theta),
            "robustness": robustness(task, evaluator, path.gamma_reached, theta)}
