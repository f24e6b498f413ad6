"""The `stepstone` command line.

Every error a user can cause (an unknown task, a NaN, a value out of bounds, a
missing file) is one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from stepstone.completion import WALK_ON_FOOTFALLS
from stepstone.tasks import InvalidInput, get_task, tasks_for


class UsageError(Exception):
    pass


def _gamma(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= value <= 40:
        raise argparse.ArgumentTypeError(f"must be between 0 and 40, got {value}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _read_json(path: str):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"no such file: {path}") from None
    except json.JSONDecodeError as err:
        raise UsageError(f"{path} is not valid JSON: {err}") from None


def _emit(obj, as_json: bool, text: str) -> None:
    print(json.dumps(obj, indent=2) if as_json else text)


# --- commands

def cmd_tasks(args) -> int:
    tasks = tasks_for(args.character)
    rows = [t.public() for t in tasks.values()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for t in tasks.values():
        print(f"{t.name:9s} {t.title}: gamma in {t.gamma_unit}, gamma0 {t.gamma0:g}, "
              f"delta {t.delta_gamma:g}, target {t.gamma_target:g}, {len(t.parameters)} parameters")
        for p in t.parameters:
            print(f"    {p.name:18s} {p.nominal:8.3f} {p.unit:6s} [{p.lower:.3f}, {p.upper:.3f}] "
                  f"window ±{p.window:g}")
    return 0


def cmd_walk(args) -> int:
    from stepstone import evaluation, simulation

    if args.task is None:
        if args.gamma is not None:
            raise UsageError("--gamma needs --task")
        ep = simulation.walk_flat(character_name=args.character, steps=args.steps)
        from stepstone.characters import kernel as kn

        steps = int(ep.steps[0])
        status = int(ep.status[0])
        reason = kn.STATUS_REASON.get(status) if status != kn.RUNNING else "stalled"
        lengths = [float(x) for x in ep.records[0, : min(steps, kn.MAX_STEPS), kn.R_LEN]]
        report = {"task": None, "gamma": None, "steps": steps, "failed": status != kn.DONE,
                  "fell": status == kn.FELL, "reason": reason,
                  "distance_m": float(ep.distance_m[0]), "sim_time_s": float(ep.end_time_s[0])}
    else:
        from stepstone.characters import kernel as kn

        task = get_task(args.task, args.character)
        gamma = task.check_gamma(task.gamma0 if args.gamma is None else args.gamma)
        result = evaluation.BatchedEvaluator(character=args.character).evaluate(
            task, [evaluation.Candidate(gamma, tuple(task.theta0()))])[0]
        lengths = list(result.step_lengths_m)
        report = {"task": task.name, "gamma": gamma, "steps": result.steps,
                  "failed": result.failed,
                  "fell": result.status == kn.Status.FELL,
                  "reason": result.reason, "distance_m": result.distance_m,
                  "sim_time_s": result.sim_time_s}
    report["speed_m_s"] = report["distance_m"] / report["sim_time_s"] if report["sim_time_s"] > 0 else 0.0
    report["step_lengths_m"] = lengths
    what = "walked" if not report["failed"] else f"failed ({report['reason']})"
    _emit(report, args.json,
          f"{what}: {report['steps']} steps, {report['distance_m']:.2f} m in "
          f"{report['sim_time_s']:.2f} s ({report['speed_m_s']:.2f} m/s), mean step "
          f"{(sum(lengths) / len(lengths)) if lengths else 0:.3f} m")
    return 0


def _controller(args, task, gamma_default):
    """(gamma, theta) from --params (a JSON object of parameters, or a path file) and --at-gamma."""
    theta = task.theta0()
    gamma = gamma_default
    if args.params:
        data = _read_json(args.params)
        if isinstance(data, dict) and "points" in data:
            from stepstone.methods.path import Path as SolutionPath

            path = SolutionPath.from_json(data)
            if path.task != task.name:
                raise UsageError(f"{args.params} is a {path.task} path, not {task.name}")
            at = args.at_gamma if args.at_gamma is not None else path.points[-1].gamma
            theta = path.theta_at(at)
            gamma = at if gamma is None else gamma
        elif isinstance(data, dict):
            if args.at_gamma is not None and gamma_default is not None:
                raise UsageError("--at-gamma needs a path file")
            theta = task.theta_from(data)
            gamma = args.at_gamma if gamma is None and args.at_gamma is not None else gamma
        else:
            raise UsageError(f"{args.params} must hold a JSON object of parameter values or a path")
    elif args.at_gamma is not None and gamma_default is not None:
        raise UsageError("--at-gamma needs --params PATH.json")
    gamma = task.gamma0 if gamma is None else gamma
    return task.check_gamma(gamma), theta


def cmd_evaluate(args) -> int:
    from stepstone import evaluation

    task = get_task(args.task, args.character)
    gamma, theta = _controller(args, task, task.check_gamma(args.gamma))
    result = evaluation.BatchedEvaluator(character=args.character).evaluate(
        task, [evaluation.Candidate(gamma, tuple(theta))])[0]
    report = {"task": task.name, "gamma": gamma, **result.public(),
              "theta": task.named(theta)}
    text = (f"{task.name} at gamma {gamma:g}: " +
            (f"failed ({result.reason})" if result.failed else
             f"f = {result.f:.5f}  (" + ", ".join(f"{k} {v:.4f}" for k, v in result.terms.items()) + ")"))
    _emit(report, args.json, text)
    return 0


def cmd_inspect(args) -> int:
    from stepstone import evaluation

    task = get_task(args.task, args.character)
    gamma, theta = _controller(args, task, None)
    report = evaluation.inspect(task, gamma, theta, extra_footfalls=args.walk_on)
    report["theta"] = task.named(theta)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    c = report["checks"]
    print(f"{task.name} ({task.character}) at gamma {gamma:g}: "
          + ("task done" if report["done"] else f"NOT done: {report['reason']}"))
    if report["done"]:
        stopped = c.get("walk_on_stopped")
        print(f"  walks on: {report['walked_on']} of {report['of']} footfalls past the scored window"
              + (f" (then: {stopped})" if stopped else ""))
    for key in ("footfalls_in_region", "region_covered_m", "speed_m_s", "obstacle_load_ns", "prop_travel_m",
                "prop_other_share", "nonfoot_impulse_ns"):
        if key in c:
            print(f"  {key:22s} {c[key]:.3f}" if isinstance(c[key], float) else f"  {key:22s} {c[key]}")
    print(f"  deepest penetration    {1000 * (report['max_penetration_m'] or 0):.1f} mm")
    print("  joint torque, motor + stop (20 ms filter), against the limit:")
    for j in sorted(report["joints"], key=lambda j: -j["peak_nm"] / j["limit_nm"]):
        print(f"    {j['joint']:14s} {j['peak_nm']:7.1f} of {j['limit_nm']:5.0f} N·m   stop {j['stop_nm']:6.1f}")
    if report["contact_impulse_ns"]:
        print("  non-foot contact with the scene (impulse):")
        for body, v in sorted(report["contact_impulse_ns"].items(), key=lambda kv: -kv[1]):
            print(f"    {body:14s} {v:7.2f} N·s")
    else:
        print("  no body but the feet touched the scene")
    print("  footfalls (index from the first scored; * scored):")
    for f in report["footfalls"]:
        print(f"    {f['index']:3d}{'*' if f['scored'] else ' '} {f['foot']:5s} x {f['x_m']:6.3f}  z {f['z_m']:6.3f}"
              f"  step {f['step_m']:6.3f}  t {f['t_s']:6.2f}  slip {f['slip_m']:.3f}")
    return 0


def cmd_continue(args) -> int:
    from tqdm import tqdm

    from stepstone import continuation
    from stepstone.evaluation import BatchedEvaluator
    from stepstone.runspec import RunSpec

    spec = RunSpec.build(task=args.task, method=args.method, character=args.character, budget=args.budget,
                         seed=args.seed, options={
                             "delta_gamma": args.delta_gamma, "gamma_target": args.gamma_target, "c0": args.c0,
                             "window_scale": args.window_scale, "batch_size": args.batch_size}).check()
    out = Path(args.out)
    if not out.parent.exists():
        raise UsageError(f"no such directory: {out.parent}")
    task = spec.task_for()
    evaluator = BatchedEvaluator(character=spec.character)
    method = spec.method_for(evaluator)
    target = method.problem.gamma_target
    with tqdm(total=spec.budget, unit="eval", disable=args.quiet, dynamic_ncols=True,
              desc=f"{task.name} {method.name}") as bar:
        def on_step(m):
            bar.update(m.evaluations - bar.n)
            if m.gamma is not None:
                bar.set_postfix_str(f"gamma {m.gamma:.4g}/{target:g} {task.gamma_unit}")

        path = method.run(on_step=on_step)
    final = continuation.final_report(path, spec, evaluator) if not args.no_robustness and path.points else None
    doc = continuation.path_document(path, spec, final=final)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    summary = {"task": task.name, "method": method.name, "gamma_reached": doc["gamma_reached"],
               "evaluations": doc["evaluations"], "stop_reason": doc["stop_reason"], "out": str(out),
               "final": doc.get("final")}
    _emit(summary, args.json,
          f"{task.name} {method.name}: reached {doc['gamma_reached']:g} {task.gamma_unit} "
          f"in {doc['evaluations']} evaluations ({doc['stop_reason']}); path written to {out}")
    return 0


def cmd_bench(args) -> int:
    from stepstone import bench

    tasks = [get_task(t).name for t in args.task] if args.task else None
    result = bench.run(tasks=tasks, batch=args.batch, repeats=args.repeats, characters=args.character)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2) + "\n")
        out.with_suffix(".md").write_text(
            "# Evaluator benchmark\n\nMade by `" + " ".join(["stepstone", *sys.argv[1:]]) +
            "` (`make bench`).\n\n" + bench.table(result) +
            f"\nBatch of {result['batch']} candidates; µs per simulated step per simulation; "
            "the floor replays the same simulations open loop with their recorded controls.\n"
            f"Machine: {result['machine']}\n")
    _emit(result, args.json, bench.table(result))
    return 0


_CHARACTER_HELP = "the walker: planar (default) or 3d"


def _character(value: str) -> str:
    from stepstone.characters import character_names

    key = value.lower()
    if key not in character_names():
        raise argparse.ArgumentTypeError(f"unknown character {value!r}; known: {', '.join(character_names())}")
    return key


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (exit status 2), as all our errors are."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_commands_from_plugins(sub) -> None:
    """Sub-commands other packages add: each entry point of the group `stepstone.commands` is a
    function `add_commands(subparsers)` that adds its sub-parsers, each with `set_defaults(fn=...)`."""
    from importlib.metadata import entry_points

    found = {ep.value: ep for ep in entry_points(group="stepstone.commands")}  # once, however often installed
    for ep in sorted(found.values(), key=lambda ep: ep.name):
        ep.load()(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stepstone", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("tasks", help="the task catalogue")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_tasks)

    p = sub.add_parser("walk", help="simulate the nominal controller and report what happened")
    p.add_argument("--task", help="a task (any case); flat ground when omitted")
    p.add_argument("--gamma", type=_gamma, help="the task's continuation parameter (default gamma0)")
    p.add_argument("--steps", type=_positive_int, default=60, help="footfalls on flat ground")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_walk)

    p = sub.add_parser("evaluate", help="one evaluation of a task's objective")
    p.add_argument("--task", required=True)
    p.add_argument("--gamma", type=_gamma, required=True)
    p.add_argument("--params", help="JSON object of parameter values, or a path file")
    p.add_argument("--at-gamma", type=_gamma, help="with a path file: the controller interpolated there")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_evaluate)

    p = sub.add_parser("inspect", help="one controller examined: completion checks, joint torques, contacts")
    p.add_argument("--task", required=True)
    p.add_argument("--params", help="JSON object of parameter values, or a path file (default theta0)")
    p.add_argument("--at-gamma", type=_gamma, help="the gamma to inspect at (a path: default its last point's; "
                   "else gamma0); with a path file, the controller interpolated there")
    p.add_argument("--walk-on", type=_nonnegative_int, default=WALK_ON_FOOTFALLS,
                   help="footfalls past the scored window")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_inspect)

    p = sub.add_parser("continue", help="run one continuation method and write its path as JSON")
    p.add_argument("--task", required=True)
    p.add_argument("--method", required=True, help="GRAD, HYBRID, STOC1, STOC2, STOC3 or CMA (any case)")
    p.add_argument("--budget", type=_positive_int, default=1000, help="evaluations")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="where to write the path JSON")
    p.add_argument("--delta-gamma", type=_gamma)
    p.add_argument("--gamma-target", type=_gamma)
    p.add_argument("--c0", type=_gamma)
    p.add_argument("--window-scale", type=_gamma, default=1.0)
    p.add_argument("--batch-size", type=_positive_int, default=16)
    p.add_argument("--no-robustness", action="store_true", help="skip the robustness check of the result")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_continue)

    _add_commands_from_plugins(sub)  # the service's serve, runner and reproduce

    p = sub.add_parser("bench", help="evaluator benchmark")
    p.add_argument("--task", action="append", help="limit to a task (repeatable)")
    p.add_argument("--batch", type=_positive_int, default=32)
    p.add_argument("--repeats", type=_positive_int, default=3)
    p.add_argument("--character", type=_character, action="append",
                   help="limit to a character (repeatable; default: every character)")
    p.add_argument("--out", help="write JSON here and a Markdown table beside it")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.fn(args)
    except (InvalidInput, UsageError) as err:
        print(f"stepstone: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stepstone: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`stepstone tasks | head`)
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # run as stepstone.cli, whose UsageError the plugins' commands raise
    from stepstone.cli import main as _main

    sys.exit(_main())
