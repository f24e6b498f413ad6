"""The `stepstone` command line.

Every error a user can cause (an unknown task, a NaN, a value out of bounds, a
missing file) is one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from stepstone import __version__
from stepstone.completion import WALK_ON_FOOTFALLS
from stepstone.tasks import InvalidInput, document_character, get_task, tasks_for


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


def _writable(path: str, flag: str = "--out") -> Path:
    """An output file, checked before any work starts: not a folder, in a folder that exists,
    and writable (tried: opened for appending, and removed again if it was not there)."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{flag} {path} is a directory; name a file in it")
    if not out.parent.is_dir():
        raise UsageError(f"{flag} {path}: no such directory: {out.parent}")
    existed = out.exists()
    try:
        with open(out, "a"):
            pass
    except OSError as err:
        raise UsageError(f"{flag} {path} cannot be written: {err.strerror or err}") from None
    if not existed:
        out.unlink()
    return out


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


def _is_path(data) -> bool:
    return isinstance(data, dict) and "points" in data


def _task_and_params(args):
    """The task for --task on the right character, and --params read: a path file carries its
    character (its `character` field), which an explicit --character must match."""
    data = _read_json(args.params) if args.params else None
    character = args.character
    if _is_path(data):
        stored = document_character(data)
        if stored is not None:
            try:
                stored = _character(str(stored))
            except argparse.ArgumentTypeError as err:
                raise UsageError(f"{args.params}: {err}") from None
            if character is not None and character != stored:
                raise UsageError(f"{args.params} is a path of the {stored} character, not {character}: "
                                 f"leave out --character, or pass --character {stored}")
            character = stored
    return get_task(args.task, character or "planar"), data


def _path(args, task, data):
    """The path file --params holds, read for use (`continuation.read_path`), for this task and
    with points."""
    from stepstone import continuation

    path = continuation.read_path(data)
    if path.task != task.name:
        raise UsageError(f"{args.params} is a {path.task} path, not {task.name}")
    if not path.points:
        raise UsageError(f"{args.params} is a path without points")
    return path


def _controller(args, task, data, gamma_default):
    """(gamma, theta) from --params (a JSON object of parameters, or a path file) and --at-gamma."""
    theta = task.theta0()
    gamma = gamma_default
    if args.params:
        if _is_path(data):
            path = _path(args, task, data)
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
    elif args.at_gamma is not None:
        if gamma_default is not None:
            raise UsageError("--at-gamma needs --params PATH.json")
        gamma = args.at_gamma  # theta0 there (inspect, export, robustness: "else gamma0")
    gamma = task.gamma0 if gamma is None else gamma
    return task.check_gamma(gamma), theta


def cmd_evaluate(args) -> int:
    from stepstone import evaluation

    task, data = _task_and_params(args)
    gamma, theta = _controller(args, task, data, task.check_gamma(args.gamma))
    result = evaluation.BatchedEvaluator(character=task.character).evaluate(
        task, [evaluation.Candidate(gamma, tuple(theta))])[0]
    report = {"task": task.name, "character": task.character, "gamma": gamma, **result.public(),
              "theta": task.named(theta)}
    text = (f"{task.name} at gamma {gamma:g}: " +
            (f"failed ({result.reason})" if result.failed else
             f"f = {result.f:.5f}  (" + ", ".join(f"{k} {v:.4f}" for k, v in result.terms.items()) + ")"))
    _emit(report, args.json, text)
    return 0


def cmd_inspect(args) -> int:
    from stepstone import evaluation

    task, data = _task_and_params(args)
    gamma, theta = _controller(args, task, data, None)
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
    turn = report.get("planted_foot_turn_deg")
    if turn:
        print(f"  planted foot's turn    {turn['median']:.1f}° per stance (median), at most {turn['max']:.1f}°"
              f" ({turn['stances']} stances)")
    legs = report.get("legs_apart_m")
    if legs:
        print(f"  legs' least distance   {1000 * legs['least']:.0f} mm"
              + (f" (one inside the other in {legs['overlapping_frames']} of {legs['frames']} frames)"
                 if legs["overlapping_frames"] else ""))
    if c.get("legs_impulse_ns"):
        print(f"  legs on each other     {c['legs_impulse_ns']:.2f} N·s")
    print("  joint torque, motor + stop (20 ms filter), against the limit:")
    for j in sorted(report["joints"], key=lambda j: -j["peak_nm"] / j["limit_nm"]):
        print(f"    {j['joint']:14s} {j['peak_nm']:7.1f} of {j['limit_nm']:5.0f} N·m   stop {j['stop_nm']:6.1f}")
    if report["contact_impulse_ns"]:
        print("  non-foot contact with the scene" + (" or the other leg (a foot on the other foot included)"
                                                   if c.get("legs_impulse_ns") else "")
              + " (impulse):")
        for body, v in sorted(report["contact_impulse_ns"].items(), key=lambda kv: -kv[1]):
            print(f"    {body:14s} {v:7.2f} N·s")
    else:
        print("  no body but the feet touched the scene")
    print("  footfalls (index from the first scored; * scored):")
    for f in report["footfalls"]:
        print(f"    {f['index']:3d}{'*' if f['scored'] else ' '} {f['foot']:5s} x {f['x_m']:6.3f}  z {f['z_m']:6.3f}"
              f"  step {f['step_m']:6.3f}  t {f['t_s']:6.2f}  slip {f['slip_m']:.3f}")
    return 0


class _Progress:
    """An evaluator that runs a list in chunks to move a progress bar (results do not depend on
    how a list is batched)."""

    def __init__(self, evaluator, bar, chunk: int = 8):
        self.evaluator, self.bar, self.chunk = evaluator, bar, chunk

    def evaluate(self, task, candidates):
        out = []
        for start in range(0, len(candidates), self.chunk):
            out += self.evaluator.evaluate(task, candidates[start: start + self.chunk])
            self.bar.update(len(out) - self.bar.n)
        return out


def _survival_table(report: dict) -> list[str]:
    from stepstone.perturb import KINDS, describe

    def cell(c):
        return f"{c['survived']:3d}/{c['runs']:<3d} {100 * c['share']:4.0f} %" if c["runs"] else f"{'-':>12s}"

    lines = [f"  {'kind':10s} {'small':>14s}   {'large':>14s}   {'both':>14s}"]
    for k in KINDS:
        c = report["by_kind"][k]
        lines.append(f"  {k:10s} {cell(c['small'])}   {cell(c['large'])}   {cell(c['both'])}")
    m = report["by_magnitude"]
    lines.append(f"  {'every kind':10s} {cell(m['small'])}   {cell(m['large'])}   {cell(report)}")
    if report["reasons"]:
        lines.append("  failures: " + ", ".join(f"{why} {n}" for why, n in report["reasons"].items()))
    lines.append(f"  small / large: {describe()}")
    return lines


def cmd_robustness(args) -> int:
    from tqdm import tqdm

    from stepstone import continuation
    from stepstone.evaluation import BatchedEvaluator

    task, data = _task_and_params(args)
    if args.family:
        if not _is_path(data):
            raise UsageError("--family needs --params PATH.json, a path file")
        if args.at_gamma is not None:
            raise UsageError("--family checks the controllers between the path's points: leave out --at-gamma")
        path = _path(args, task, data)
        runs = 10 if args.runs is None else args.runs
        total = runs * sum(a.gamma != b.gamma for a, b in zip(path.points, path.points[1:], strict=False))
    else:
        gamma, theta = _controller(args, task, data, None)
        runs = 40 if args.runs is None else args.runs
        if runs < continuation.REPORT_MIN_RUNS:
            raise UsageError(f"--runs must be at least {continuation.REPORT_MIN_RUNS} (every kind and magnitude "
                             f"several times), got {runs}")
        total = runs
    with tqdm(total=total, unit="run", disable=args.quiet or args.json, dynamic_ncols=True, leave=False,
              desc=f"{task.name} robustness") as bar:
        evaluator = _Progress(BatchedEvaluator(character=task.character), bar)
        if args.family:
            report = continuation.family_robustness(path, task, evaluator, runs_per_point=runs, seed=args.seed)
        else:
            report = continuation.robustness_report(task, evaluator, gamma, theta, runs=runs, seed=args.seed)
    report = {"task": task.name, "character": task.character, **report}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    if args.family:
        if not report["midpoints"]:
            print(f"{task.name} ({task.character}): the path has no midpoints (fewer than two gammas)")
            return 0
        print(f"{task.name} ({task.character}) family robustness: {report['midpoints']} midpoints x {runs} "
              f"perturbed runs, survived {report['survived']} of {report['runs']} ({100 * report['share']:.0f} %)")
    else:
        print(f"{task.name} ({task.character}) at gamma {report['gamma']:g}: survived {report['survived']} of "
              f"{report['runs']} perturbed runs ({100 * report['share']:.0f} %)")
    for line in _survival_table(report):
        print(line)
    if args.family:
        print("  per midpoint: " + "  ".join(f"{p['gamma']:g}: {p['survived']}/{p['runs']}" for p in report["points"]))
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not WIDTHxHEIGHT: {text!r}") from None
    return w, h


def _label(data) -> str:
    """What a video's caption says of where a controller came from: a path's method (and seed)."""
    if not _is_path(data):
        return ""
    spec = data.get("spec") or {}
    method = data.get("method") or spec.get("method") or ""
    seed = spec.get("seed")
    return f"{method} seed {seed}" if method and seed is not None else str(method)


def _clips(args):
    """One render.Clip per --params (a path file or a JSON object of parameters); several
    must be of one task and character, and are rendered at one gamma."""
    from stepstone import render

    if args.region:
        return [_region_clip(args)]
    if args.value is not None:
        raise UsageError("--value goes with --region: the point (--at-gamma, --value) of a region file")
    clips = []
    for params in args.params or [None]:
        one = argparse.Namespace(**{**vars(args), "params": params})
        task, data = _task_and_params(one)
        gamma, theta = _controller(one, task, data, args.gamma)
        clips.append(render.Clip(task.name, float(gamma), tuple(float(t) for t in theta), task.character,
                                 _label(data)))
    if len({(c.task, c.character) for c in clips}) > 1:
        raise UsageError("--params files side by side must be of one task and one character")
    if len({c.gamma for c in clips}) > 1:
        raise UsageError("--params files side by side need one gamma: pass --at-gamma")
    return clips


def _region_clip(args):
    """The clip of a region file's theta(--at-gamma, --value), in the scene at that point."""
    from stepstone import region, render

    if args.params:
        raise UsageError("--region and --params are two sources of a controller: pass one")
    if args.at_gamma is None or args.value is None:
        raise UsageError("--region needs the point: --at-gamma GAMMA --value VALUE")
    doc = _read_json(args.region)
    if not isinstance(doc, dict) or doc.get("schema") != region.SCHEMA:
        raise UsageError(f"{args.region} is not a region file (stepstone region --out)")
    character = (doc.get("spec") or {}).get("character", "planar")
    task = get_task(args.task, character)
    if task.name != doc.get("task"):
        raise UsageError(f"{args.region} is a {doc.get('task')} region, not {task.name}")
    try:
        point = region.theta_document(doc, args.at_gamma, args.value)
    except InvalidInput as err:
        raise UsageError(str(err)) from None
    axis = task.axis(point["axis"])
    theta = tuple(point["theta"][n] for n in task.parameter_names)
    return render.Clip(task.name, float(args.at_gamma), theta, task.character,
                       f"{axis.name} {args.value:.3g}{' ' + axis.unit if axis.unit else ''}",
                       axis.field_items(args.value))


def cmd_render(args) -> int:
    from tqdm import tqdm

    from stepstone import render

    out = render.check_out(args.out)
    _writable(str(out))
    render.check_available()
    clips = _clips(args)
    bar = None if args.quiet else tqdm(total=0, unit="frame", desc="rendering", leave=False)

    def on_frame(k: int, n: int) -> None:
        if bar is not None:
            bar.total = n
            bar.update(1)

    try:
        info = render.render_video(clips, out, camera=args.camera, size=args.size, max_seconds=args.seconds,
                                   on_frame=on_frame)
    finally:
        if bar is not None:
            bar.close()
    import dataclasses

    text = (f"wrote {info.path}: {info.frames} frames, {info.seconds:.1f} s at {render.FPS} fps, "
            f"{info.width}x{info.height}, {info.bytes / 1024:.0f} KiB; "
            + "; ".join(f"{c['task']} at gamma {c['gamma']:g}{' ' + c['label'] if c['label'] else ''}: "
                        + ("task done" if c["done"] else f"not done ({c['reason']})") for c in info.clips))
    _emit(dataclasses.asdict(info), args.json, text)
    return 0


def cmd_export(args) -> int:
    from stepstone import export

    task, data = _task_and_params(args)
    gamma, theta = _controller(args, task, data, None)
    source = {"params": str(Path(args.params).resolve())} if args.params else None
    if source is not None and _is_path(data):
        source.update({k: data[k] for k in ("method", "job") if data.get(k) is not None})
    info = export.export_controller(task, gamma, theta, args.out, source=source)
    _emit(info, args.json, f"wrote {args.out}: scene, controller and a standalone runner for {task.name} "
                           f"({task.character}) at gamma {gamma:g}; try: cd {args.out} && python run_controller.py "
                           "--check")
    return 0


def cmd_region(args) -> int:
    from tqdm import tqdm

    from stepstone import region
    from stepstone.evaluation import BatchedEvaluator

    if args.submit:
        return _submit_region(args)
    if not args.out:
        raise UsageError("--out is needed (where to write the region), unless --submit queues it on a server")
    out = _writable(args.out)  # before any simulation
    spec = region.RegionSpec.build(**_region_fields(args)).check()
    evaluator = BatchedEvaluator(character=spec.character)
    checkpoint = None
    if args.checkpoint:
        ck = Path(args.checkpoint)
        if ck.exists():
            checkpoint = _read_json(args.checkpoint)
        else:
            _writable(args.checkpoint, "--checkpoint")
    run = region.Region(spec, evaluator, checkpoint=checkpoint)
    with tqdm(total=run.budget(), initial=run.evaluations(), unit="eval", disable=args.quiet,
              dynamic_ncols=True, desc=f"{spec.task} {spec.method} {spec.strategy}") as bar:
        def on_step(r):
            bar.total = r.budget()
            bar.update(r.evaluations() - bar.n)
            bar.set_postfix_str(f"{sum(s.path is not None for s in r.subruns)}/{len(r.subruns)} paths"
                                + (f", refined {len(r.rounds)}/{r.spec.refine}" if r.spec.refine else ""))
            if args.checkpoint:
                tmp = Path(args.checkpoint + ".tmp")
                tmp.write_text(json.dumps(r.checkpoint()))
                tmp.replace(args.checkpoint)  # never a half-written checkpoint

        run.run(on_step=on_step)
    check = None if args.no_check else region.dense_check(run.family(), spec, evaluator)
    doc = run.document(check=check)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    summary = {"task": spec.task, "axis": spec.axis, "strategy": spec.strategy, "evaluations": doc["evaluations"],
               "lines": len(doc["lines"]), "reached": doc["reached"], "out": str(out),
               "check": None if check is None else {k: v for k, v in check.items() if k != "cells"}}
    text = (f"{spec.task} over {doc['axes'][0]['name']} x {spec.axis} ({spec.strategy}, {spec.method}): "
            f"{len(doc['lines'])} lines, {doc['evaluations']} evaluations; region written to {out}")
    if check is not None:
        spot = check["spot"]
        text += (f"\ninterpolated controllers do the task at {check['done']} of {check['centres']} cell centres "
                 f"({check['reached']} reached) and at {spot['done']} of {spot['points']} random points")
    _emit(summary, args.json, text)
    return 0


def _region_fields(args) -> dict:
    return dict(task=args.task, character=args.character, method=args.method, axis=args.axis,
                axis_range=tuple(args.range), gamma_target=args.gamma_target, strategy=args.strategy,
                rib_spacing=args.rib_spacing, spine_budget=args.spine_budget, rib_budget=args.rib_budget,
                refine=args.refine, extend_ribs=args.extend_ribs, gamma_margin=args.gamma_margin,
                batch_size=args.batch_size, seed=args.seed, robust=_robust(args))


def _submit_region(args) -> int:
    """`stepstone region --submit`: queue the region on a server instead of running it here."""
    from stepstone import region

    if args.checkpoint or args.no_check:
        raise UsageError("--checkpoint and --no-check are for a region run here, not with --submit")
    spec = region.RegionSpec.build(**_region_fields(args))
    out = _writable(args.out) if args.out and args.watch else None  # before anything is queued
    with _client(args) as client:
        made = client.submit(spec)
        line = (f"region job {made['id']} queued on {client.server}: {made['task']} {made['method']} over "
                f"{made['region']['axis']}, at most {made['budget']} evaluations")
        code = _queued(client, made, line, False, args)
        if out is not None:
            out.write_text(json.dumps(client.region_document(made["id"]), indent=1) + "\n")
        return code


def _queued(client, made: dict, line: str, experiment: bool, args) -> int:
    """What a submit prints: the queued job (JSON, its id, or `line`); with --watch, followed to its end."""
    if not args.watch:
        print(json.dumps(made, indent=2) if args.json else made["id"] if args.quiet else line)
        return 0
    if not (args.quiet or args.json):
        print(line, file=sys.stderr)
    return _watched(client, made["id"], experiment, args)


def cmd_region_controller(args) -> int:
    from stepstone import region

    doc = _read_json(args.region)
    out = region.theta_document(doc, args.gamma, args.value)
    _emit(out, args.json, "\n".join(f"{k} = {v:.6g}" for k, v in out["theta"].items()))
    return 0


def cmd_course(args) -> int:
    from stepstone import continuation, course

    if args.list:
        rows = [course.named(n).public() for n in course.COURSES]
        _emit(rows, args.json, "\n".join(f"{r['name']:15} {r['task']:7} {r['footfalls']:3} footfalls  {r['title']}"
                                         for r in rows))
        return 0
    if not args.path:
        raise UsageError("--path PATH.json is required (or --list)")
    data = _read_json(args.path)
    if not _is_path(data):
        raise UsageError(f"{args.path} is not a path file (no points)")
    path = continuation.read_path(data)
    character = document_character(data) or "planar"
    if args.course_file:
        chosen = course.parse(_read_json(args.course_file), character)
    else:
        chosen = course.named(args.course or _DEFAULT_COURSE.get(path.task, ""), character)
    out = _writable(args.video, "--video") if args.video else None
    result = continuation.walk_course(path, chosen, character=character, record=out is not None)
    report = {"path": args.path, "character": character, **result.public()}
    if out is not None:
        from stepstone import render

        report["video"] = render.render_course(result, out).__dict__
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        verdict = "done" if result.done else f"NOT done: {result.reason}"
        print(f"{chosen.name} ({chosen.task}, {character}): {result.footfalls} of {chosen.footfalls} footfalls, "
              f"{result.distance_m:.1f} m in {result.sim_time_s:.1f} s: {verdict}")
        for i, o in enumerate(result.obstacles, 1):
            gamma = "plain ground" if o["gamma"] is None else f"γ {o['gamma']:g}"
            print(f"  {i}. {gamma}: {'passed' if o['passed'] else o['reason']}")
        if out is not None:
            print(f"video: {out} ({report['video']['seconds']:.1f} s)")
    return 0 if result.done else 1


_DEFAULT_COURSE = {"STEPUP": "staircase", "HILL": "changing-slope", "ICE": "ice-patches"}


def cmd_continue(args) -> int:
    from tqdm import tqdm

    from stepstone import continuation
    from stepstone.evaluation import BatchedEvaluator
    from stepstone.runspec import RunSpec

    out = _writable(args.out)  # before any simulation: a bad --out must not cost the budget
    spec = RunSpec.build(task=args.task, method=args.method, character=args.character, budget=args.budget,
                         seed=args.seed, options={
                             "delta_gamma": args.delta_gamma, "gamma_target": args.gamma_target, "c0": args.c0,
                             "window_scale": args.window_scale, "batch_size": args.batch_size,
                             "robustness_report_runs": args.robustness_report_runs,
                             "robust": _robust(args)}).check()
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
    if args.out:
        out = Path(args.out)
        try:
            if not out.is_dir():
                out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UsageError(f"--out {args.out}: cannot make its directory ({err.strerror or err})") from None
        _writable(args.out)
        _writable(str(out.with_suffix(".md")))
    if args.model_options:  # the model's options, each against the base (issue #15)
        character = (args.character or ["3d"])[0]
        result = bench.model_options(character=character, tasks=tasks, batch=args.batch, repeats=args.repeats)
        if args.out:
            out.write_text(json.dumps(result, indent=2) + "\n")
            out.with_suffix(".md").write_text(
                f"# The {character} model's options\n\nMade by `" + " ".join(["stepstone", *sys.argv[1:]]) + "`.\n\n"
                + bench.options_table(result) +
                "\nBase: the character's own model (its time step and feet), also for a task that runs a lighter "
                f"one (`Task.physics`: {bench.lighter_tasks_text(character)}). Speed-up: µs per simulated "
                "millisecond of the base over the variant's, "
                "a batch of "
                f"{result['batch']} typical candidates (θ within STOC's window of θ0, γ within half a step of γ0), "
                "one thread, best of "
                f"{result['repeats']}, the variants interleaved. Verdicts changed: candidates whose verdict (done, or "
                "failed and why) differs from the base's; a variant under which the task is no longer a continuation "
                "problem (θ0 fails at γ0, or already does γT) says so. Nominal walk: the nominal controller on flat "
                "ground, 60 footfalls (the 3D character's heading: its largest yaw from the start; sideways: the "
                "pelvis's largest lateral offset; a planted foot's turn: how far a foot turned about the vertical "
                "while it stood on the floor, per stance of at least 4 recorded frames, both feet). The controller's "
                "clocks follow the model's time step, so a "
                f"time-step variant is the same controller in simulated time.\nMachine: {result['machine']}\n")
        _emit(result, args.json, bench.options_table(result))
        return 0
    result = bench.run(tasks=tasks, batch=args.batch, repeats=args.repeats, characters=args.character)
    if args.out:
        out.write_text(json.dumps(result, indent=2) + "\n")
        out.with_suffix(".md").write_text(
            "# Evaluator benchmark\n\nMade by `" + " ".join(["stepstone", *sys.argv[1:]]) +
            "` (`make bench`).\n\n" + bench.table(result) +
            f"\nBatch of {result['batch']} candidates; µs per simulated step per simulation; "
            "the floor replays the same simulations open loop with their recorded controls. Model: the task's "
            "where it is lighter than its character's (`Task.physics`), and the same candidates' evaluations per "
            "second per core on the character's own model, in the same run.\n"
            f"Machine: {result['machine']}\n")
    _emit(result, args.json, bench.table(result))
    return 0


# --- a server's client: submit, watch, download (stepstone.client)

def _client(args):
    from stepstone.client import Client

    return Client(args.server, args.token)


def _job_line(job: dict) -> str:
    reached = job.get("gamma_reached")
    return (f"job {job['id']} {job['state']}: {job['task']} {job['method']} ({job['character']}), "
            f"{job['evaluations']} of {job['budget']} evaluations"
            + (f", gamma {reached:g} {job.get('gamma_unit', '')}".rstrip() if reached is not None else "")
            + (f" ({job['stop_reason']})" if job.get("stop_reason") else "")
            + (f": {job['failure_reason']}" if job.get("failure_reason") else ""))


def cmd_submit(args) -> int:
    from stepstone.runspec import ExperimentSpec, RunSpec

    options = {k: v for k, v in {
        "delta_gamma": args.delta_gamma, "gamma_target": args.gamma_target, "c0": args.c0,
        "window_scale": args.window_scale, "batch_size": args.batch_size,
        "robustness_runs": args.robustness_runs, "compare_gamma": args.compare_gamma,
        "robustness_report_runs": args.robustness_report_runs, "robust": _robust(args)}.items() if v is not None}
    fields = {"task": args.task, "character": args.character, "budget": args.budget, "seed": args.seed,
              "options": options}
    experiment = len(args.method) > 1 or args.experiment
    spec = (ExperimentSpec.build(methods=args.method, **fields) if experiment
            else RunSpec.build(method=args.method[0], **fields))
    what = "experiment" if experiment else "job"
    with _client(args) as client:
        made = client.submit(spec)
        line = (f"{what} {made['id']} queued on {client.server}: {made['task']} "
                f"{', '.join(made['methods']) if experiment else made['method']}, budget {made['budget']}")
        return _queued(client, made, line, experiment, args)


def _watched(client, ident: int, experiment: bool, args) -> int:
    """Follow a job or an experiment to its end; 0 when every job finished, 1 otherwise."""
    try:
        if experiment:
            done = client.watch_experiment(ident, progress=not args.quiet, timeout_s=args.timeout)
            jobs = done["jobs"]
        else:
            done = client.watch(ident, progress=not args.quiet, timeout_s=args.timeout)
            jobs = [done]
    except TimeoutError as err:
        raise UsageError(str(err)) from None
    if args.json:
        print(json.dumps(done, indent=2))
    elif args.quiet:
        print(ident)
    else:
        for job in jobs:
            print(_job_line(job))
    return 0 if all(j["state"] == "finished" for j in jobs) else 1


def cmd_watch(args) -> int:
    with _client(args) as client:
        return _watched(client, args.id, args.experiment, args)


def cmd_download(args) -> int:
    out = _writable(args.out) if args.out and args.out != "-" else None
    if args.value is not None and args.gamma is None:
        raise UsageError("--value goes with --gamma: the controller at (gamma, value) of a region job")
    with _client(args) as client:
        if args.value is not None:
            doc = client.region_controller(args.id, args.gamma, args.value)
            what = f"the controller of region job {args.id} at gamma {args.gamma:g}, {doc['axis']} {args.value:g}"
        elif args.region:
            doc = client.region_document(args.id)
            what = f"the region of job {args.id} ({len(doc['lines'])} lines, {doc['evaluations']} evaluations)"
        elif args.gamma is None:
            doc = client.path(args.id)
            what = f"the path of job {args.id} ({len(doc['points'])} points, gamma reached {doc['gamma_reached']})"
        else:
            doc = client.controller(args.id, args.gamma)
            what = f"the controller of job {args.id} at gamma {args.gamma:g}"
    text = json.dumps(doc, indent=1) + "\n"
    if out is None:
        sys.stdout.write(text)
    else:
        out.write_text(text)
        print(f"wrote {what} to {out}", file=sys.stderr)
    return 0


_CHARACTER_HELP = "the walker: planar or 3d"


def _character(value: str) -> str:
    from stepstone.characters import character_names

    key = value.lower()
    if key not in character_names():
        raise argparse.ArgumentTypeError(f"unknown character {value!r}; known: {', '.join(character_names())}")
    return key


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help ("(default: 60)"), except where there is none to
    show: no default (the help says what happens then) or a flag's off."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help or ""
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (exit status 2), as all our errors are, and every
    help shows the defaults (sub-parsers, the plugins' included, are made by this class too)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_commands_from_plugins(sub) -> None:
    """Sub-commands other packages add: each entry point of the group `stepstone.commands` is a
    function `add_commands(subparsers)` that adds its sub-parsers, each with `set_defaults(fn=...)`."""
    from importlib.metadata import entry_points

    found = {ep.value: ep for ep in entry_points(group="stepstone.commands")}  # once, however often installed
    for ep in sorted(found.values(), key=lambda ep: ep.name):
        ep.load()(sub)


def _server_options(p) -> None:
    p.add_argument("--server", default=os.environ.get("STEPSTONE_SERVER") or "http://127.0.0.1:8000",
                   help="the Stepstone server (env STEPSTONE_SERVER)")
    p.add_argument("--token", help="the server's API token, when it has one (default: env STEPSTONE_API_TOKEN)")


def _robust(args) -> dict | None:
    """`--robust-*` as RunOptions.robust (None: off); RunSpec.build checks the values."""
    extra = {k: v for k, v in {"max_fail_share": args.robust_max_fail_share,
                               "magnitude": args.robust_magnitude}.items() if v is not None}
    if args.robust_scenarios is None:
        if extra:
            raise UsageError("--robust-max-fail-share and --robust-magnitude need --robust-scenarios K")
        return None
    return {"scenarios": args.robust_scenarios, **extra}


def _run_options(p, *, server: bool) -> None:
    """The options of a run, as `continue` and `submit` take them (unset: the task's own)."""
    p.add_argument("--delta-gamma", type=_gamma, help="the continuation step (default: the task's)")
    p.add_argument("--gamma-target", type=_gamma, help="where to stop (default: the task's target)")
    p.add_argument("--c0", type=_gamma, help="STOC's base reward per unit gamma (default: the task's)")
    p.add_argument("--window-scale", type=_gamma, default=None if server else 1.0,
                   help="multiplies every parameter's window" + (" (default: 1)" if server else ""))
    p.add_argument("--batch-size", type=_positive_int, default=None if server else 16,
                   help="STOC draws evaluated per batch" + (" (default: 16)" if server else ""))
    _robust_arguments(p)


def _robust_arguments(p) -> None:
    """--robust-*: robust evaluation (`_robust` reads them), for a run and for a region."""
    p.add_argument("--robust-scenarios", type=_positive_int, metavar="K",
                   help="robust evaluation: every candidate on K scenarios of the perturbation family, the "
                        "same K within a continuation step, and on the plain task (at most 32; default: off)")
    p.add_argument("--robust-max-fail-share", type=_gamma, metavar="S",
                   help="with --robust-scenarios: a candidate fails when more than this share of its "
                        "scenarios fail (default: 0.25)")
    p.add_argument("--robust-magnitude", choices=("small", "large", "mixed"),
                   help="with --robust-scenarios: the magnitude drawn from (default: small)")


def _controller_arguments(p, verb: str, *, character_help: str) -> None:
    """--task, --params, --at-gamma and --character: one controller, as evaluate, inspect,
    robustness and export take it (`_task_and_params` and `_controller` read them)."""
    p.add_argument("--task", required=True, help="a task (any case)")
    p.add_argument("--params", help="JSON object of parameter values, or a path file (default: theta0)")
    p.add_argument("--at-gamma", type=_gamma, help=f"the gamma to {verb} at (default: a path's last point, else "
                   "gamma0); with a path file, the controller interpolated there")
    p.add_argument("--character", type=_character, help=character_help)


def build_parser() -> argparse.ArgumentParser:
    from stepstone.methods import METHODS

    methods = ", ".join(METHODS)
    parser = _Parser(prog="stepstone", description=__doc__.splitlines()[0],
                     epilog="`stepstone COMMAND --help` shows a command's options.")
    parser.add_argument("--version", action="version", version=f"stepstone {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("tasks", help="the task catalogue")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_tasks)

    p = sub.add_parser("walk", help="simulate the nominal controller and report what happened")
    p.add_argument("--task", help="a task (any case); flat ground when omitted")
    p.add_argument("--gamma", type=_gamma, help="the task's continuation parameter (default: the task's gamma0)")
    p.add_argument("--steps", type=_positive_int, default=60, help="footfalls on flat ground")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_walk)

    character_from_path = _CHARACTER_HELP + " (default: a path file's character, else planar)"
    p = sub.add_parser("evaluate", help="one evaluation of a task's objective")
    p.add_argument("--task", required=True, help="a task (any case)")
    p.add_argument("--gamma", type=_gamma, required=True, help="the task's continuation parameter")
    p.add_argument("--params", help="JSON object of parameter values, or a path file (default: theta0)")
    p.add_argument("--at-gamma", type=_gamma, help="with a path file: the controller interpolated there "
                   "(default: the path's last point)")
    p.add_argument("--character", type=_character, help=character_from_path)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_evaluate)

    p = sub.add_parser("inspect", help="one controller examined: completion checks, joint torques, contacts")
    _controller_arguments(p, "inspect", character_help=character_from_path)
    p.add_argument("--walk-on", type=_nonnegative_int, default=WALK_ON_FOOTFALLS,
                   help="footfalls past the scored window (0 to 40)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_inspect)

    p = sub.add_parser("robustness", help="a controller's survival of the declared perturbation family, per kind",
                       description="Run a controller under scenarios of the declared perturbation family "
                       "(placement, speed, push, friction, mass; each small and large, stepstone.perturb) and "
                       "print the share survived per kind and magnitude. With --family, the controllers "
                       "interpolated at every midpoint between a path's points.")
    _controller_arguments(p, "test", character_help=character_from_path)
    p.add_argument("--family", action="store_true", help="the path's interpolated controllers at its midpoints")
    p.add_argument("--runs", type=_positive_int, help="perturbed runs, spread evenly over kinds and magnitudes "
                   "(default: 40, at least 32; with --family, per midpoint, default 10)")
    p.add_argument("--seed", type=int, default=0, help="the scenarios' seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_robustness)

    p = sub.add_parser("course", help="walk a course of several obstacles with a path's controllers, online",
                       description="Walk a course (a staircase, a hill of changing slope, ice patches) with the "
                       "controllers of a solution path: before each footfall the controller for what lies "
                       "ahead, interpolated from the path. Exit status 0 when the course is done, 1 when not.")
    p.add_argument("--path", help="a path file (stepstone continue's, or a job's download)")
    p.add_argument("--course", help="a course by name (default: the path's task's; see --list)")
    p.add_argument("--course-file", help="a course document of your own (JSON, schema stepstone.course/1)")
    p.add_argument("--video", help="also render the walk to this .mp4/.gif/.png")
    p.add_argument("--list", action="store_true", help="list the built-in courses")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_course)

    p = sub.add_parser("region", help="multidimensional continuation: controllers over a box of gamma x a further "
                                      "axis of the task, written as JSON (stepstone.region/1)")
    p.add_argument("--task", required=True, help="a task with a further axis (STEPUP, STEPOVER, HILL, PUSH)")
    p.add_argument("--axis", required=True, help="the task's further axis (`stepstone tasks --json` lists them)")
    p.add_argument("--range", type=_gamma, nargs=2, required=True, metavar=("LOW", "HIGH"),
                   help="the box along the axis, around its value0")
    p.add_argument("--gamma-target", type=_gamma, help="the box along gamma: gamma0 to this (default: the task's)")
    p.add_argument("--strategy", choices=("ribs", "lines"), default="ribs",
                   help="ribs: a spine along gamma, then ribs along the axis from its points; lines: separate "
                        "1-D paths along gamma, one per axis step (default: ribs)")
    p.add_argument("--rib-spacing", type=_gamma, help="gamma between ribs (default: 5 of the task's steps)")
    p.add_argument("--method", default="STOC2", help=f"one of {methods} (default STOC2)")
    p.add_argument("--spine-budget", type=_positive_int, default=2000,
                   help="evaluations of the spine (ribs) or of each line (lines)")
    p.add_argument("--rib-budget", type=_positive_int, default=300, help="evaluations of each rib")
    p.add_argument("--refine", type=int, default=0, metavar="ROUNDS",
                   help="ribs: rounds of refinement, each adding ribs inside the gamma cells whose centre the "
                        "interpolated controller fails (default 0)")
    p.add_argument("--extend-ribs", action="store_true",
                   help="with --refine: every round also continues each rib that spent its budget short of the "
                        "box's edge, from its last controller, with another --rib-budget")
    p.add_argument("--gamma-margin", type=float, default=0.0, metavar="M",
                   help="every candidate must also do the task M farther along gamma (same controller, same "
                        "axis value), so each stored controller covers its gamma to gamma + M; 0: off")
    _robust_arguments(p)
    p.add_argument("--batch-size", type=_positive_int, default=16, help="STOC draws per batch")
    p.add_argument("--seed", type=int, default=0, help="the random seed")
    p.add_argument("--out", help="where to write the region JSON (checked before the run; with --submit "
                                 "--watch, written when the job ends)")
    p.add_argument("--checkpoint", help="a checkpoint file, written after every step; if it exists, the run "
                                        "carries on from it")
    p.add_argument("--submit", action="store_true", help="queue the region as a job on a server (--server) "
                                                         "instead of running it here")
    p.add_argument("--watch", action="store_true", help="with --submit: follow the job to its end")
    p.add_argument("--timeout", type=_gamma, help="with --watch: give up after this many seconds")
    _server_options(p)
    p.add_argument("--no-check", action="store_true", help="skip the dense check at the cell centres")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(fn=cmd_region)

    p = sub.add_parser("region-controller", help="the controller at (gamma, axis value) of a region file")
    p.add_argument("--region", required=True, help="a region file (stepstone region --out)")
    p.add_argument("--gamma", type=_gamma, required=True, help="gamma (the region's first axis)")
    p.add_argument("--value", type=_gamma, required=True, help="the value on the region's further axis")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_region_controller)

    p = sub.add_parser("continue", help="run one continuation method here and write its path as JSON")
    p.add_argument("--task", required=True, help="a task (any case)")
    p.add_argument("--method", required=True, help=f"one of {methods} (any case)")
    p.add_argument("--budget", type=_positive_int, default=1000, help="evaluations")
    p.add_argument("--seed", type=int, default=0, help="the random seed")
    p.add_argument("--out", required=True, help="where to write the path JSON (checked before the run)")
    _run_options(p, server=False)
    p.add_argument("--no-robustness", action="store_true", help="skip the final report of the result")
    p.add_argument("--robustness-report-runs", type=int, default=0,
                   help="runs of the final controller's per-kind robustness report, as `stepstone robustness` "
                        "(0: none; else at least 32)")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(fn=cmd_continue)

    p = sub.add_parser("submit", help="queue a run (or, with several --method, an experiment) on a server")
    p.add_argument("--task", required=True, help="a task (any case)")
    p.add_argument("--method", action="append", required=True,
                   help=f"one of {methods} (any case); repeat it for an experiment")
    p.add_argument("--experiment", action="store_true", help="an experiment even with one --method")
    p.add_argument("--budget", type=_positive_int, default=1000, help="evaluations per method")
    p.add_argument("--seed", type=int, default=0, help="the random seed")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    _run_options(p, server=True)
    p.add_argument("--robustness-runs", type=_nonnegative_int,
                   help="perturbed runs scoring the final controller (default: 16)")
    p.add_argument("--robustness-report-runs", type=int,
                   help="runs of the final controller's per-kind robustness report, as `stepstone robustness` "
                        "(default: 0, none; else at least 32)")
    p.add_argument("--compare-gamma", type=_gamma, help="where final quality is compared (default: the task's)")
    p.add_argument("--watch", action="store_true", help="then follow it to its end, as `stepstone watch`")
    p.add_argument("--timeout", type=_gamma, help="with --watch: give up after this many seconds (default: never)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the id (and no progress bar)")
    p.add_argument("--json", action="store_true", help="print the server's JSON")
    _server_options(p)
    p.set_defaults(fn=cmd_submit)

    p = sub.add_parser("watch", help="follow a job (or an experiment) on a server to its end",
                       description="Follow a job (or an experiment) on a server to its end, with a progress bar. "
                       "Exit status 0 when every job finished, 1 when one failed or was cancelled.")
    p.add_argument("id", metavar="ID", type=_positive_int, help="the job's id (an experiment's with --experiment)")
    p.add_argument("--experiment", action="store_true", help="ID is an experiment's")
    p.add_argument("--timeout", type=_gamma, help="give up after this many seconds (default: never)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar; print only the id at the end")
    p.add_argument("--json", action="store_true", help="print the job (or experiment) as it ended, as JSON")
    _server_options(p)
    p.set_defaults(fn=cmd_watch)

    p = sub.add_parser("download", help="a job's solution path (or its controller at a gamma) from a server")
    p.add_argument("id", metavar="ID", type=_positive_int, help="the job's id")
    p.add_argument("--gamma", type=_gamma, help="the controller interpolated at this gamma instead of the path")
    p.add_argument("--region", action="store_true", help="a region job's region document (stepstone.region/1)")
    p.add_argument("--value", type=_gamma, help="with --gamma, of a region job: the controller at (gamma, value)")
    p.add_argument("--out", help="the file to write (checked first; default: stdout)")
    _server_options(p)
    p.set_defaults(fn=cmd_download)

    p = sub.add_parser("render", help="a video of one controller (or several side by side), rendered by MuJoCo")
    p.add_argument("--task", required=True, help="a task (any case)")
    p.add_argument("--params", action="append",
                   help="JSON object of parameter values, or a path file (default: theta0); repeat it for "
                        "controllers side by side (one task, one gamma)")
    p.add_argument("--at-gamma", type=_gamma, help="with a path file: the controller interpolated there "
                   "(default: the path's last point); with --region: the point's gamma")
    p.add_argument("--gamma", type=_gamma, help="the task's gamma to render at (default: --at-gamma's, or the "
                   "path's last point, or gamma0)")
    p.add_argument("--region", help="a region file (stepstone region --out): render theta(--at-gamma, --value) "
                   "in the scene at that point")
    p.add_argument("--value", type=_gamma, help="with --region: the value on the region's further axis")
    p.add_argument("--character", type=_character, help=character_from_path)
    # render.CAMERAS, not imported to build the parser (it imports MuJoCo); render_video checks it again
    p.add_argument("--camera", default="side", choices=("side", "front", "track"),
                   help="the view; it follows the walker")
    p.add_argument("--size", type=_size, default=(640, 360), metavar="WxH", help="each controller's picture")
    p.add_argument("--seconds", type=_gamma, help="cut the video after this many seconds (default: the whole run)")
    p.add_argument("--out", default="skill.mp4", help="the video: .mp4, .gif, or .png (the first frame)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_render)

    p = sub.add_parser("export", help="a controller as a MuJoCo scene, its parameters, and a standalone runner")
    _controller_arguments(p, "export", character_help=character_from_path)
    p.add_argument("--out", required=True, help="a new or empty directory to write into")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_export)

    _add_commands_from_plugins(sub)  # the service's serve, runner and reproduce

    p = sub.add_parser("bench", help="evaluator benchmark")
    p.add_argument("--task", action="append", help="limit to a task (repeatable; default: every task)")
    p.add_argument("--batch", type=_positive_int, default=32, help="candidates per batch")
    p.add_argument("--repeats", type=_positive_int, default=3, help="timed repeats")
    p.add_argument("--character", type=_character, action="append",
                   help="limit to a character (repeatable; default: every character)")
    p.add_argument("--out", help="write JSON here and a Markdown table beside it (default: print only)")
    p.add_argument("--model-options", action="store_true",
                   help="instead: each change to the model's solver, cone, integrator and time step against the "
                        "base, speed and verdicts (the first --character, default 3d)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(fn=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:  # a bare `stepstone`: what it can do
        parser.print_help(sys.stderr)
        return 2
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
