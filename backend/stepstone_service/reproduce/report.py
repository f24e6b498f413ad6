"""REPRODUCTION.md from the stored summaries (and the path files beside them), beside the
paper's results; it runs nothing. Each task's facts (title, unit, γ0, target, parameters)
come from the task registry, the methods and their order from the method registry, the
paper's numbers from `paper.PAPER`: a newly registered task needs no edit here."""

from __future__ import annotations

import json
import os
import statistics
from pathlib import Path

from stepstone import perturb
from stepstone.completion import WALK_ON_FOOTFALLS
from stepstone.methods import PAPER_METHODS
from stepstone.tasks import TASK_NAMES, get_task
from stepstone_service.reproduce import adaptation, regions
from stepstone_service.reproduce import robustness as robust
from stepstone_service.reproduce.common import character_folder, fmt, ordered_methods, ordered_tasks, task_runs
from stepstone_service.reproduce.figures import figures, plotly_js
from stepstone_service.reproduce.paper import TARGET_METHODS, landmarks, paper_result
from stepstone_service.reproduce.run import default_budget
from stepstone_service.reproduce.videos import current, load_manifest

_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


def _count(n: int) -> str:
    return _WORDS[n] if n < len(_WORDS) else str(n)


def _rel(path: Path, out: Path) -> Path:
    return path.relative_to(out.parent) if path.is_relative_to(out.parent) else path


def _link(path: Path, out: Path) -> str:
    """`path` as a link from the report `out`."""
    return Path(os.path.relpath(path, out.parent)).as_posix()


def _clip_line(clip: dict | None, *, root: Path, out: Path) -> list[str]:
    """What the task's video shows, next to its link: the controller (method, seed, path
    point, γ), that it does the task, and whether the target was reached."""
    if clip is None:
        return []
    if not clip.get("video"):
        return [f"Video: none — {clip.get('reason', 'nothing rendered')}.", ""]
    if not current(clip, root):
        return ["Video: stale — the stored paths changed since it was rendered; "
                "`stepstone reproduce --videos-only` renders it again.", ""]
    t = get_task(clip["task"], clip["character"])
    name = Path(clip["video"]).name
    cut = (f"the first {clip['seconds']:.0f} s of its {clip['run_seconds']:.1f} s run"
           if clip["run_seconds"] > clip["seconds"] + 0.05 else f"its whole {clip['seconds']:.1f} s run")
    where = (f"γ {fmt(clip['gamma'])} {t.gamma_unit}, the target" if clip["reached_target"] else
             f"γ {fmt(clip['gamma'])} {t.gamma_unit} — **short of the target, {t.gamma_target:g} {t.gamma_unit}**: "
             "no stored run got closer with the task done")
    line = (f"Video: [{name}]({_link(root / clip['video'], out)}) ({cut}, {clip['bytes'] / 1024:.0f} KB): the "
            f"best stored controller, {clip['method']} seed {clip['seed']} (`{clip['path']}`, point {clip['point']}), "
            f"at {where}. Re-simulated, it does the task.")
    if clip["rejected"]:
        r = clip["rejected"][0]
        line += (f" {_count(len(clip['rejected'])).capitalize()} higher-ranked stored "
                 f"point{'s' if len(clip['rejected']) > 1 else ''} did not when re-simulated "
                 f"(`{r['path']}` at γ {fmt(r['gamma'])}: {r['reason']}).")
    return [line, ""]


def videos_section(manifest: dict | None, *, root: Path, out: Path) -> list[str]:
    """The montage (its still, linking the clip) and a table of every task's clip."""
    if not manifest:
        return []
    lines = []
    m = manifest.get("montage")
    clips = manifest.get("clips", {})
    parts = [clips.get(k) for k in (m or {}).get("clips", [])]
    if m and (root / m["video"]).exists() and all(c and current(c, root) for c in parts):
        def said(c):
            t = get_task(c["task"], c["character"])
            return f"{t.name} at γ {fmt(c['gamma'])} of {t.gamma_target:g} {t.gamma_unit}"
        short = [said(c) for c in parts if not c["reached_target"]]
        full = [c["task"] for c in parts if c["reached_target"]]
        still = m.get("still")
        lines += ["## Videos", ""]
        if still and (root / still["image"]).exists():
            lines += [f"[![The montage]({_link(root / still['image'], out)})]({_link(root / m['video'], out)})", ""]
        lines += [f"[The montage]({_link(root / m['video'], out)}) ({m['character']}; "
                  f"{', '.join(m['tasks'])}, the first {m['seconds_each']:g} s of each, {m['bytes'] / 1024:.0f} KB): "
                  "each task's best stored controller, the clips below."
                  + (f" Short of the target: {'; '.join(short)}." if short else "")
                  + (f" At the target: {', '.join(full)}." if full else ""), ""]
    elif m:
        lines += ["## Videos", "", "The montage is stale (the stored paths changed since it was rendered); "
                  "`stepstone reproduce --videos-only` renders it again.", ""]
    if not clips:
        return lines
    if not lines:
        lines += ["## Videos", ""]
    lines += ["Each task's best stored controller: of every point of every stored path, the highest γ whose "
              "controller, re-simulated, does the task (ties: the lower f); captions say the γ shown of the target "
              "and the verdict of the re-simulation.", "",
              "| character | task | video | controller | γ shown | target | target reached |",
              "|---|---|---|---|---|---|---|"]
    characters = sorted({c["character"] for c in clips.values()}, key=lambda ch: (ch != "planar", ch))
    order = [f"{ch}/{name}" for ch in characters
             for name in ordered_tasks(c["task"] for c in clips.values() if c["character"] == ch)]
    for key in order:
        c = clips[key]
        t = get_task(c["task"], c["character"])
        if not c.get("video"):
            cells = ["–", c.get("reason", "–"), "–"]
        elif not current(c, root):
            cells = ["stale", "–", "–"]
        else:
            cells = [f"[{Path(c['video']).name}]({_link(root / c['video'], out)})",
                     f"{c['method']} seed {c['seed']}", f"{fmt(c['gamma'])} {t.gamma_unit}"]
        reached = "yes" if c.get("reached_target") else "**no**"
        lines.append(f"| {c['character']} | {c['task']} | " + " | ".join(cells)
                     + f" | {t.gamma_target:g} {t.gamma_unit} | {reached if c.get('video') else '–'} |")
    lines.append("")
    return lines


def _task_section(task: str, runs: dict, *, folder: Path, out: Path, js: Path, level: str = "##",
                  planar: dict | None = None, clip: dict | None = None, root: Path | None = None) -> list[str]:
    """One task's table (first seed), its figure and, with several seeds, the spread.
    `planar`: the planar character's rows for the same task, shown beside a 3D table;
    `clip`: the task's video (the manifest's entry), linked under the figure."""
    first_seed = sorted(runs)[0]
    rows = runs[first_seed]
    character = next(iter(rows.values())).get("character", "planar")
    t = get_task(task, character)
    marks = landmarks(task, character)
    png, html = figures(task, rows, folder / "figures", js)
    rel = _rel(folder / "figures", out)
    beside = planar is not None
    lines = [f"{level} {task}: {t.title} (γ in {t.gamma_unit}, γ0 {t.gamma0:g}, target {t.gamma_target:g}, "
             f"{len(t.parameters)} parameters)", "",
             f"![{task}]({rel}/{png}) — [interactive]({rel}/{html})", "",
             *_clip_line(clip, root=root or folder, out=out),
             "| method | paper | " + ("γ reached (planar) | " if beside else "") + "γ reached (ours) | stop | "
             "evaluations | " + " | ".join(f"evals to {g:g}" for g in marks)
             + " | task done | walks on (final; at compare γ) | f at compare γ / HYBRID | robustness | "
             "interpolation done | worst joint (N·m, stop) | worst penetration (mm) | wall s |",
             "|---|---|" + ("---|" if beside else "") + "---|---|---|" + "---|" * len(marks)
             + "---|---|---|---|---|---|---|---|"]
    for method in ordered_methods(rows):
        r = rows[method]
        interp = r["interpolation"]
        other = ""
        if beside:
            p = (planar or {}).get(method)
            other = f"{fmt(p['gamma_reached']) if p else '–'} | "
        lines.append(
            f"| {method} | {paper_result(task, method)} | {other}{fmt(r['gamma_reached'])} | "
            f"{r['stop_reason']} | {r['evaluations']} | "
            + " | ".join(fmt(r["landmarks"].get(str(g))) for g in marks)
            + f" | {_done_cell(r)} | {_walk_cell(r.get('walks_on'))}; {_walk_cell(r.get('walks_on_compare'))}"
            f" | {_ratio_cell(r, folder / 'paths')} | {fmt(r['robustness'])} | "
            f"{fmt(interp['share'])} ({interp.get('samples', 0)}) | {_body_cells(r.get('walks_on'))} | "
            f"{r['wall_s']:.0f} |")
    lines += _terms_table(task, rows, folder / "paths")
    if len(runs) > 1:
        lines += ["", f"Seeds {', '.join(str(s) for s in sorted(runs))}: γ reached, mean ± sd (min – max)", "",
                  "| method | mean | sd | min | max |", "|---|---|---|---|---|"]
        methods = sorted({m for seed_rows in runs.values() for m in seed_rows})
        for m in methods:
            gs = [runs[s][m]["gamma_reached"] for s in runs if m in runs[s]]
            sd = statistics.stdev(gs) if len(gs) > 1 else 0.0
            lines.append(f"| {m} | {statistics.mean(gs):.3g} | {sd:.2g} | {min(gs):.3g} | {max(gs):.3g} |")
    lines.append("")
    return lines


def _done_cell(row: dict) -> str:
    w = row.get("walks_on")
    if not w:
        return "–"
    return "yes" if w["done"] else f"no: {w['reason']}"


def _walk_cell(w: dict) -> str:
    if not w:
        return "–"
    return f"{w['walked_on']}/{w['of']}" if w["done"] else "fails"


def _body_cells(w: dict) -> str:
    m = (w or {}).get("measures") or {}
    if "worst_joint" not in m:
        return "– | –"
    return (f"{m['worst_joint']} {m['worst_joint_nm']:.0f} ({m['worst_stop_any_nm']:.0f}) | "
            f"{1000 * m['max_penetration_m']:.1f}")


def _ratio_cell(row: dict, paths: Path) -> str:
    """The quality ratio, or why there is none: the method's interpolated controller fails at
    the comparison γ ("fails at γc"), or it never got there (–)."""
    if row["ratio_to_hybrid"] is not None:
        return fmt(row["ratio_to_hybrid"])
    f = paths / row["file"]
    final = (json.loads(f.read_text()).get("final") or {}) if f.exists() else {}
    return "fails at γc" if final.get("fails_at_compare") else "–"


def _terms_table(task: str, rows: dict, paths: Path) -> list[str]:
    """Where each method's f comes from near the comparison γ: the terms of its last path
    point at or before it (read from the path files), so a quality ratio can be read
    as style against distance from θ0."""
    found = {}
    for method in ordered_methods(rows):
        r = rows[method]
        f = paths / r["file"]
        if r["compare_gamma"] is None or not f.exists():
            continue
        doc = json.loads(f.read_text())
        t = get_task(task, doc.get("character", "planar"))
        before = [p for p in doc["points"] if t.advance(p["gamma"]) <= t.advance(r["compare_gamma"]) + 1e-12]
        if before and t.advance(doc["gamma_reached"]) >= t.advance(r["compare_gamma"]) - 1e-12:
            found[method] = before[-1]
    if len(found) < 2:
        return []
    names = sorted({k for p in found.values() for k in p["terms"]}, key=lambda k: (k == "delta_theta", k))
    out = ["", f"Terms of f at each method's last path point at or before the comparison γ "
           f"({fmt(next(iter(rows.values()))['compare_gamma'])}):", "",
           "| method | γ | " + " | ".join(names) + " | f |", "|---|---|" + "---|" * len(names) + "---|"]
    for method, p in found.items():
        out.append(f"| {method} | {fmt(p['gamma'])} | " + " | ".join(fmt(p["terms"].get(k)) for k in names)
                   + f" | {fmt(p['f'])} |")
    return out


def _task_done(row: dict) -> bool:
    """The run's final controller, re-simulated, does the task."""
    return bool(row.get("walks_on")) and row["walks_on"]["done"]


def _reached(task, row: dict) -> bool:
    """The run reached the target and its final controller, re-simulated, does the task."""
    return task.advance(row["gamma_reached"]) >= task.advance(task.gamma_target) - 1e-9 and _task_done(row)


def model_lines(characters, bench_dir: Path | None) -> list[str]:
    """Per character whose tasks run a lighter model than its own (`Task.physics`): which, and
    what a planted foot does on it against the character's own model, from the model-options
    bench's nominal walk (`<bench_dir>/model-options-<character>.json`) where it was measured."""
    from stepstone import bench
    from stepstone.tasks.base import Physics

    out = []
    for character in characters:
        models = {get_task(t, character).physics for t in TASK_NAMES} - {Physics()}
        if not models:
            continue
        line = f"* {character}: {bench.lighter_tasks_text(character)} (`tasks.base`, issue #15's cheaper models)"
        f = bench_dir / f"model-options-{character}.json" if bench_dir is not None else None
        if f is not None and f.exists():
            variants = json.loads(f.read_text())["variants"]
            walk = {json.dumps(v["options"], sort_keys=True): v["walk"] for v in variants}
            own = walk.get(json.dumps({}))
            feet = []
            for p in sorted(models, key=str):
                w = walk.get(json.dumps(bench.physics_options(p), sort_keys=True))
                if w and w.get("foot_turn_max_deg") is not None:
                    feet.append(f"on {p} a planted foot turns a median {w['foot_turn_median_deg']:.0f}° per stance in "
                                f"the nominal walk (at most {w['foot_turn_max_deg']:.0f}°)")
            if feet and own and own.get("foot_turn_max_deg") is not None:
                line += (f"; {'; '.join(feet)}; on the character's own model {own['foot_turn_median_deg']:.0f}° "
                         f"(at most {own['foot_turn_max_deg']:.0f}°): `inspect` shows it per controller, "
                         "`docs/measurements.md` (*Planted feet*) what each model does to it")
        out.append(line + ".")
    return out


def targets_section(summaries: dict[str, dict], bench_dir: Path | None = None) -> list[str]:
    """Per character and task: did HYBRID, STOC2 and STOC3 reach the target with the task
    done (on every seed), and how far they got; the deepest penetration of the task's final runs;
    the models the tasks ran on where lighter than the character's own (`model_lines`)."""
    lines = ["## The targets, under the completion rules", "",
             "Every path point was accepted only if its motion completed the task "
             "(`workers/stepstone/completion.py`); *γ reached* is therefore a γ at which the task is done. "
             "A cell reads `γ reached ✓` when the run reached the paper's target and its final controller, "
             "re-simulated, does the task; seeds are separated by `/`.", "",
             "| character | task | target | " + " | ".join(TARGET_METHODS) + " | target met | "
             "worst penetration of the final runs (mm) |",
             "|---|---|---|" + "---|" * len(TARGET_METHODS) + "---|---|"]
    short = []
    for character, doc in summaries.items():
        for name in ordered_tasks(doc["tasks"]):
            runs = doc["tasks"][name]
            task = get_task(name, character)
            cells, met = [], True
            for m in TARGET_METHODS:
                rows = [runs[s][m] for s in sorted(runs) if m in runs[s]]
                if not rows:
                    cells.append("–")
                    continue
                cells.append(" / ".join(f"{fmt(r['gamma_reached'])}{' ✓' if _reached(task, r) else ''}"
                                        for r in rows))
                met &= all(_reached(task, r) for r in rows)
            pens = [r["walks_on"]["measures"].get("max_penetration_m", 0.0) for seed_rows in runs.values()
                    for r in seed_rows.values() if r.get("walks_on")]
            pen = f"{1000 * max(pens):.1f}" if pens else "–"
            lines.append(f"| {character} | {name} | {task.gamma_target:g} {task.gamma_unit} | " + " | ".join(cells)
                         + f" | {'yes' if met else '**no**'} | {pen} |")
            if not met:
                short.append(_shortfall_line(character, task, runs))
    models = model_lines(list(summaries), bench_dir)
    if models:
        lines += ["", "The model each character's tasks ran on, where lighter than its own:", "", *models]
    if short:
        lines += ["", "Where a target was not met, how far each run got and why it stopped (*stalled*: a step "
                  "drew its whole allowance of candidates without an improvement; *budget spent*: the task's "
                  "evaluation budget, in brackets, ran out; what else was tried is in `docs/measurements.md`):",
                  "", *short]
    lines.append("")
    return lines


def _shortfall_line(character: str, task, runs: dict) -> str:
    """One task short of its target: the closest run with the task done (as a share of the way from
    γ0), then each target method's γ and stop reason per seed."""
    rows = [(s, m, runs[s][m]) for s in sorted(runs) for m in TARGET_METHODS if m in runs[s]]
    done = [(s, m, r) for s, m, r in rows if _task_done(r)]
    way = task.advance(task.gamma_target)
    if done:
        s, m, r = max(done, key=lambda x: task.advance(x[2]["gamma_reached"]))
        seed = f" seed {s}" if len(runs) > 1 else ""
        best = (f"closest with the task done: {m}{seed} at {fmt(r['gamma_reached'])} {task.gamma_unit} "
                f"({100 * task.advance(r['gamma_reached']) / way:.0f} % of the way from {task.gamma0:g})")
    else:
        best = "no final controller of these methods does the task"
    per = "; ".join(f"{m}{f' seed {s}' if len(runs) > 1 else ''} {fmt(r['gamma_reached'])} ({_stop_text(r)})"
                    for s, m, r in rows)
    return f"* {character} {task.name}: {best}. {per}."


def _stop_text(row: dict) -> str:
    """Why a run stopped, with its evaluations where it spent its budget."""
    return f"{row['stop_reason']}, {row['evaluations']}" if row["stop_reason"] == "budget spent" else row["stop_reason"]


def _pct(share) -> str:
    return "–" if share is None else f"{100 * share:.0f}"


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.mean(values) if values else None


def _kind_shares(e: dict) -> dict:
    """An entry's survival shares: per kind and magnitude, overall, and the family's."""
    r = e.get("robustness") or {}
    out = {(k, m): ((r.get("by_kind") or {}).get(k) or {}).get(m, {}).get("share")
           for k in perturb.KINDS for m in perturb.MAGNITUDES}
    out["all"] = r.get("share")
    out["family"] = (e.get("family") or {}).get("share")
    return out


def _robustness_row(task: str, method: str, seed: str, gamma, shares: dict, old, family_runs, reasons) -> str:
    kinds = " | ".join(f"{_pct(shares[k, 'small'])} / {_pct(shares[k, 'large'])}" for k in perturb.KINDS)
    family = _pct(shares["family"]) + (f" ({family_runs})" if family_runs else "")
    return (f"| {task} | {method} | {seed} | {fmt(gamma)} | {kinds} | {_pct(shares['all'])} | {_pct(old)} | "
            f"{family} | {reasons} |")


def robustness_section(summaries: dict[str, dict], doc: dict | None, *, root: Path,
                       out: Path | None = None) -> list[str]:
    """Per character, every stored path's final controller under the perturbation family, per kind and
    magnitude, beside the old 16-run robustness and the family robustness of its interpolated
    controllers (robustness.json, `stepstone reproduce --robustness-only`); one row per task and
    method (the first seed), and the seeds' mean where there are several."""
    lines = ["## Robustness per kind", ""]
    where = _rel(root / robust.FILE, out) if out is not None else robust.FILE
    if not doc:
        return lines + ["Not measured yet: `stepstone reproduce --robustness-only` runs every stored path's final "
                        "controller and its interpolated controllers under the declared perturbation family "
                        f"(`workers/stepstone/perturb.py`), writes `{where}` and rebuilds "
                        "this report (minutes).", ""]
    st = doc["settings"]
    cells = len(perturb.CELLS)
    goal = (f"≥ {100 * robust.GOAL:.0f} % on every {robust.GOAL_CHARACTER} task for "
            f"{' and '.join(robust.GOAL_METHODS)}")
    lines += [f"Each stored path's final controller (its last point, at the γ it reached) under {st['runs']} "
              f"perturbed runs of the declared family (`workers/stepstone/perturb.py`), {st['runs'] // cells} per "
              f"kind and magnitude, seed {st['seed']} for every path, so the controllers of a task meet the same "
              f"scenarios. The kinds, small / large (each change's size drawn in the band, its sign at random): "
              f"{doc['family_text']}. A cell is the percentage of its runs whose task was done (the completion "
              f"rules), small / large; *all* over the {st['runs']}; *16-run* the robustness column of the task "
              "tables, for comparison; *family* the interpolated controllers at every midpoint between "
              f"consecutive path points, {st['runs_per_midpoint']} runs each (runs in brackets); *failures* the "
              "final controller's commonest reasons. A *mean* row averages a task's seeds. This is the baseline "
              f"the robust continuation of issue #14 must beat: its goal is {goal}.", "",
              f"Measured by `{doc['command']}`, {doc['wall_s'] / 60:.1f} minutes on this machine "
              f"(stepstone {doc['versions']['stepstone']}, MuJoCo {doc['versions']['mujoco']}), stored in "
              f"`{where}`."
              + (" **The family in `perturb.py` has changed since: these are the old family's numbers;** "
                 "`stepstone reproduce --robustness-only` measures them again." if doc["family"] !=
                 perturb.public() else ""), ""]
    entries = doc.get("entries", {})
    stale = False
    for character, summary in summaries.items():
        lines += [f"### Robustness per kind: {character}", "",
                  "| task | method | seed | γ | " + " | ".join(perturb.KINDS) + " | all | 16-run | family | "
                  "failures |", "|---|---|---|---|" + "---|" * len(perturb.KINDS) + "---|---|---|---|"]
        below = []
        for task in ordered_tasks(summary["tasks"]):
            runs = summary["tasks"][task]
            for method in ordered_methods({m for rows in runs.values() for m in rows}):
                rows = [runs[s][method] for s in sorted(runs) if method in runs[s]]
                measured = []
                for i, row in enumerate(rows):
                    e = entries.get(robust.key(character, row["file"]))
                    if e is None or not robust.current(e, root):
                        stale |= e is not None
                        if i == 0:
                            lines.append(f"| {task} | {method} | {row['seed']} | {fmt(row['gamma_reached'])} | "
                                         + ("stale" if e is not None else "not measured")
                                         + " |" + " |" * (len(perturb.KINDS) + 3))
                        continue
                    measured.append((row, e, _kind_shares(e)))
                    if i == 0:
                        reasons = ", ".join(f"{why} {n}" for why, n in
                                            list(((e.get("robustness") or {}).get("reasons") or {}).items())[:2])
                        lines.append(_robustness_row(task, method, str(row["seed"]), row["gamma_reached"],
                                                     measured[-1][2], row.get("robustness"),
                                                     (e.get("family") or {}).get("runs"), reasons or "–"))
                if len(rows) > 1 and len(measured) > 1:
                    keys = measured[0][2].keys()
                    mean = {k: _mean(m[2][k] for m in measured) for k in keys}
                    seeds = [str(m[0]["seed"]) for m in measured]
                    lines.append(_robustness_row(task, method, f"mean of {', '.join(seeds)}",
                                                 _mean(m[0]["gamma_reached"] for m in measured), mean,
                                                 _mean(m[0].get("robustness") for m in measured), None, ""))
                if character == robust.GOAL_CHARACTER and method in robust.GOAL_METHODS and measured:
                    share = _mean(m[2]["all"] for m in measured)
                    if share is not None and share < robust.GOAL:
                        below.append(f"{task} {method} {_pct(share)} %")
        lines.append("")
        if character == robust.GOAL_CHARACTER and below:
            lines += [f"Below the goal now ({' and '.join(robust.GOAL_METHODS)}, *all*, the seeds' mean where "
                      f"there are several): {'; '.join(below)}.", ""]
    if stale:
        lines += ["*stale*: the path file changed since it was measured; `stepstone reproduce --robustness-only` "
                  "measures it again.", ""]
    return lines


def _survival(r: dict | None) -> str:
    """A robustness report as 'all (small / large)' percentages."""
    if not r:
        return "–"
    mags = r.get("by_magnitude") or {}
    return (f"{_pct(r.get('share'))} ({_pct((mags.get('small') or {}).get('share'))} / "
            f"{_pct((mags.get('large') or {}).get('share'))})")


def _kinds(r: dict | None) -> str:
    if not r:
        return " | ".join("–" for _ in perturb.KINDS)
    by = r.get("by_kind") or {}
    return " | ".join(_pct(((by.get(k) or {}).get("both") or {}).get("share")) for k in perturb.KINDS)


def _courses_cell(courses: dict | None) -> str:
    if not courses:
        return "–"
    out = []
    for name, c in courses.items():
        if not c.get("walked"):
            out.append(f"{name}: not covered")
        elif c["done"]:
            out.append(f"{name}: **done** ({c['footfalls']} footfalls)")
        else:
            out.append(f"{name}: {c['passed']} of {c['obstacles']} obstacles, then {c['reason']}")
    return "; ".join(out)


_START_FAILED = "none: θ0 fails the robust check at γ0"


def adaptation_section(doc: dict | None, *, root: Path, out: Path | None = None) -> list[str]:
    """Issue #14's robust adaptation (robust.json, `stepstone reproduce --robust-only`): per task and
    method the robust run beside the non-robust one — γ reached, evaluations, simulations, wall time,
    the final controller's survival per kind — and the courses each path walks."""
    lines = ["## Robust adaptation", ""]
    where = _rel(root / adaptation.FILE, out) if out is not None else adaptation.FILE
    if not doc:
        return lines + ["Not measured yet: `stepstone reproduce --robust-only` runs HYBRID and STOC2 with robust "
                        f"evaluation on every planar task, walks the courses and writes `{where}` (hours).", ""]
    settings = doc["settings"]
    o = settings[adaptation.STRICT]
    others = [(n, v) for n, v in settings.items() if n != adaptation.STRICT]
    lines += [f"HYBRID and STOC2 with robust evaluation on (`options.robust`: every candidate on K = {o['scenarios']} "
              f"scenarios of the perturbation family, {o['magnitude']} magnitudes, the same {o['scenarios']} for "
              "every candidate of a continuation step and redrawn per step, and once unperturbed; a candidate "
              "fails when it fails the unperturbed scene or more than a share of its scenarios fail — "
              f"*{adaptation.STRICT}*: more than {o['max_fail_share']:g}"
              + "".join(f"; *{n}*: more than {v['max_fail_share']:g}, one of {v['scenarios']}" for n, v in others)
              + f" —, else f is the survivors' mean plus {o['fail_penalty']:g} × the failed share; STOC re-scores "
              f"its incumbent on each step's scenarios), seed {doc['seed']} (another where the task says so), the "
              "reproduction's budgets, beside the non-robust runs of the same method and seed. *Survival*: the final "
              "controller under the "
              f"{doc['report_runs']} perturbed runs of the robustness report (the same scenarios as *Robustness "
              "per kind*), all (small / large), then per kind over both magnitudes. *Evaluations* count points, "
              "*simulations* every scenario run. *Courses*: the path used online (`stepstone course`), every "
              "built-in course of its task that its γ covers. Wall times: to the last path point, as the "
              "reproduction's, two runs at once on this machine's two cores.", "",
              f"Measured by `{doc['command']}`, {doc['wall_s'] / 60:.1f} minutes (runs and courses; runs stored "
              f"earlier kept), stored in `{where}`.", "",
              "| task | method | run | γ reached | stop | evaluations | simulations | wall min | survival | "
              + " | ".join(perturb.KINDS) + " | courses |",
              "|---|---|---|---|---|---|---|---|---|" + "---|" * len(perturb.KINDS) + "---|"]
    met, missed, met3, missed3 = [], [], [], []
    for e in doc["entries"].values():
        character = e.get("character", adaptation.CHARACTER)
        task = get_task(e["task"], character)
        seed = e.get("seed", doc["seed"])
        name = e["task"] if character == adaptation.CHARACTER else f"{e['task']} ({character})"
        name += "" if seed == doc["seed"] else f", seed {seed}"
        rows = [(f"robust, {n}", e["robust"][n]["run"], e["robust"][n]["courses"])
                for n in settings if n in e["robust"]]
        for label, run, courses in (*rows, ("non-robust", e["baseline"], e["baseline_courses"])):
            if run is None:
                continue
            wall = run.get("wall_s")
            reached = _START_FAILED if run.get("failed_at_start") else f"{fmt(run['gamma_reached'])} {task.gamma_unit}"
            lines.append(f"| {name} | {e['method']} | {label} | {reached} | "
                         f"{run['stop_reason'] or '–'} | {run['evaluations']} | {run['simulations']} | "
                         f"{fmt(wall / 60 if wall else None)} | {_survival(run['robustness'])} | "
                         f"{_kinds(run['robustness'])} | {_courses_cell(courses)} |")
        base_share = ((e["baseline"] or {}).get("robustness") or {}).get("share")
        for n in settings:
            if n not in e["robust"]:
                continue
            r = e["robust"][n]["run"]
            share = (r.get("robustness") or {}).get("share")
            if character == adaptation.CHARACTER:  # the planar goal: the share, at the paper's target
                ok = share is not None and share >= robust.GOAL and r["gamma_reached"] is not None and \
                    task.advance(r["gamma_reached"]) >= task.advance(task.gamma_target) - 1e-9
                (met if ok else missed).append(f"{name} {e['method']} {n} ({_pct(share)} %, γ "
                                               f"{fmt(r['gamma_reached'])} of {task.gamma_target:g})")
            elif r.get("failed_at_start"):
                missed3.append(f"{name} {e['method']} {n} ({_START_FAILED})")
            else:  # another character's: twice the non-robust run's share (or every run)
                ok = share is not None and base_share is not None and share >= min(1.0, 2 * base_share) - 1e-9
                (met3 if ok else missed3).append(f"{name} {e['method']} {n} ({_pct(share)} % against "
                                                 f"{_pct(base_share)} %, γ {fmt(r['gamma_reached'])} "
                                                 f"against {fmt((e['baseline'] or {}).get('gamma_reached'))})")
    lines.append("")
    absent = [f"{t} {m}" for t in adaptation.TASKS for m in adaptation.METHODS
              if adaptation.key(t, m) not in doc["entries"]]
    if absent:
        runs = [(e, r["run"]) for e in doc["entries"].values() for r in e["robust"].values()
                if r["run"].get("wall_s") and e.get("character", adaptation.CHARACTER) == adaptation.CHARACTER]
        costliest = max(runs, key=lambda er: er[1]["simulations"] or 0, default=None)
        cost = "" if costliest is None else (
            f" (the costliest stored, {costliest[0]['task']} {costliest[0]['method']}: {costliest[1]['simulations']} "
            f"simulations, {costliest[1]['wall_s'] / 60:.0f} min)")
        lines += [f"Not run (no stored robust path): {', '.join(absent)}. A robust run simulates each candidate "
                  f"K + 1 = {int(o['scenarios']) + 1} times{cost}; the budgets of those not run: "
                  + ", ".join(f"{t} {default_budget(t, adaptation.CHARACTER)}"
                              for t in dict.fromkeys(a.split()[0] for a in absent)) + " evaluations.", ""]
    lines += [_goal_line(f"The goal (≥ {100 * robust.GOAL:.0f} % survival at the paper's γT, task done)", met, missed),
              ""]
    if met3 or missed3:
        lines += [_goal_line("The goal for the 3D character (twice the non-robust run's survival, or every run, at "
                             "the same budget)", met3, missed3), ""]
    for name, v in (doc.get("course_videos") or {}).items():
        verdict = "done" if v["done"] else f"not done: {v['reason']}"
        lines += [f"Course video: [{Path(v['video']).name}]({_link(root / v['video'], out) if out else v['video']}) "
                  f"({v['seconds']:.1f} s, {v['bytes'] / 1024:.0f} KB): `{name}` walked by the robust {v['task']} "
                  f"{v['method']} path{_character_note(v.get('character'))}{_seed_note(v.get('seed'), doc['seed'])} "
                  f"({v.get('setting', adaptation.STRICT)}, `{v['path']}`), {verdict}.", ""]
    return lines


def _goal_line(goal: str, met: list[str], missed: list[str]) -> str:
    return f"{goal}: met by {'; '.join(met) if met else 'none'}" + (
        f"; not met by {'; '.join(missed)}." if missed else "; every run meets it.")


def _seed_note(seed: int | None, default: int) -> str:
    return "" if seed in (None, default) else f" of seed {seed}"


def _character_note(character: str | None) -> str:
    return "" if character in (None, adaptation.CHARACTER) else f" of the {character} character"


def _region_cell(share: float, done: int, n: int, reached: int | None = None) -> str:
    """done of n (share), and the share of the reached ones where the lines do not reach them all."""
    of_reached = f"; {100 * done / reached:.0f} % of {reached} reached" if reached and reached < n else ""
    return f"{done} of {n} ({100 * share:.0f} %{of_reached})"


def regions_section(doc: dict | None, *, root: Path, out: Path | None = None) -> list[str]:
    """Issue #16's multidimensional continuation (regions.json, `stepstone reproduce --regions-only`):
    per region, ribs beside separate lines — evaluations, how far the lines got, and the share of the
    box's cell centres where theta(gamma, value) does the task."""
    lines = ["## Multidimensional continuation", ""]
    where = _rel(root / regions.FILE, out) if out is not None else regions.FILE
    if not doc:
        return lines + ["Not measured yet: `stepstone reproduce --regions-only` covers the STEPUP, HILL and ICE "
                        f"regions by ribs and by separate lines and writes `{where}` (tens of minutes).", ""]
    c = doc["common"]
    lines += [f"One skill over a box of two task axes (`stepstone region`), {c['method']}, seed {c['seed']}, "
              f"spine and lines {c['spine_budget']} evaluations each, ribs {c['rib_budget']}. *ribs*: a spine "
              "along γ at the axis's nominal value, then at spine points about one cell apart a rib along the "
              "axis each way, warm-started from the spine point's controller. *refined*: the same ribs, then "
              "rounds that simulate θ(γ, value) at the centres of the current cells and add a rib pair (from "
              "the spine point nearest the middle) inside every γ cell where a centre fails; the added ribs cut "
              "those cells, so the check's centres there are new points between the lines. *margin M*: "
              "refined ribs whose every candidate must also do the task M farther along γ (same θ, same axis "
              "value; 2 simulations a candidate), so each stored controller covers a stretch of γ; θ(γ, value) "
              "between two ribs is then the controller of the rib before the point, nearer γ0, not the blend (the "
              "one right before it, or, where that one does not reach the point's axis value, one farther back "
              "within the margin), so it is defined where that rib reaches the point. *short ribs extended*: "
              "every refinement round also continues each rib that spent its budget short of the box's edge, "
              "from its last controller, with another rib budget. *lines*: separate "
              "1-D paths along γ from θ0, one per axis step (the cost of separate 1-D jobs for the same "
              "coverage). *Cell centres*: the box cut every rib spacing in γ (and at a refined family's added "
              "ribs) and every axis step, each centre simulated once with the family's θ(γ, value) — blended "
              "linearly between the two lines around it, or a margin family's line before — and, for comparison, "
              "with the nearer line's own controller (*nearest line*); a centre the lines do not reach counts "
              "as not done. *Random points*: as many "
              "points as the box has unrefined cells, drawn uniformly over the box with the spec's seed, "
              "judged the same way: points nobody chose, which refinement never looked at. Every stored "
              f"controller of a family does the task where it is stored (tested). Goal: ≥ {100 * doc['goal']:.0f} % "
              f"of the cell centres. Data: `{where}`, the region documents in `regions/`.", "",
              "| region | strategy | lines | evaluations | lines reaching the box's edge | cell centres done "
              "| random points | nearest line | most common failures |",
              "|---|---|---|---|---|---|---|---|---|"]
    for _key, e in sorted(doc["entries"].items()):
        s = e["spec"]
        a0, a1 = e["axes"]
        box = " ".join(f"{s['task']} {a0['name']} {a0['from']:g}–{a0['to']:g} {a0['unit']} × {a1['name']} "
                       f"{a1['from']:g}–{a1['to']:g} {a1['unit']}".split())
        full = sum(all(r == "reached target" for r in ln["stop_reasons"]) for ln in e["reached"])
        ch, nl = e["check"], e["nearest_line"]
        fails = ", ".join(f"{k} {v}" for k, v in list(e["reasons"].items())[:3]) or "–"
        spot = ch.get("spot")
        spot_cell = _region_cell(spot["share_done"], spot["done"], spot["points"], spot["reached"]) if spot else "–"
        lines.append(f"| {box} | {regions.label(s)} | {e['lines']} | {e['evaluations']} "
                     f"| {full} of {len(e['reached'])} "
                     f"| {_region_cell(ch['share_done'], ch['done'], ch['centres'], ch['reached'])} | {spot_cell} "
                     f"| {_region_cell(nl['share_done'], nl['done'], nl['centres'])} | {fails} |")
    lines.append("")
    for name in sorted({k.rsplit("-", 1)[0] for k in doc["entries"]}):
        base = doc["entries"].get(f"{name}-ribs")
        for variant in ("refined", *regions.EXTRA_VARIANTS.get(name, {})):
            e = doc["entries"].get(f"{name}-{variant}")
            if not (base and e and "spot" in e["check"] and "spot" in base["check"]):
                continue
            b, c = base["check"], e["check"]
            lines.append(f"{name}: {variant} against plain ribs — cell centres {100 * b['share_done']:.0f} % → "
                         f"{100 * c['share_done']:.0f} %, random points {100 * b['spot']['share_done']:.0f} % → "
                         f"{100 * c['spot']['share_done']:.0f} %, at {e['evaluations'] / base['evaluations']:.1f}× "
                         f"the evaluations ({e['simulations'] / base['simulations']:.1f}× the simulations).")
            if e.get("blend"):
                bl = e["blend"]
                lines.append(f"{name}: {variant} with the blend between ribs instead of the line before — cell "
                             f"centres {100 * bl['share_done']:.0f} %, random points "
                             f"{100 * bl['spot']['share_done']:.0f} %.")
            if (variant == "refined" and b["spot"]["share_done"] < doc["goal"]
                    and c["spot"]["share_done"] <= b["spot"]["share_done"] + 0.02):
                lines.append(f"{name}: {variant} ribs do not make θ(γ, value) work more often at points nobody chose "
                             "(the random points): the centre share rises partly because a cell whose centre "
                             "passed is kept as it is and judged again at that same point.")
    lines.append("")
    for key, e in sorted(doc["entries"].items()):
        for r in e.get("refinement", []):
            added = (f"added ribs at {e['axes'][0]['name']} " + ", ".join(f"{g:.3g}" for g in r["added"])
                     if r["added"] else "added no ribs")
            if r.get("extended"):
                added += (f", continued the ribs at {e['axes'][0]['name']} "
                          + ", ".join(f"{g:.3g}" for g in r["extended"]) + " that had spent their budget")
            lines.append(f"{key}: round {r['round']} probed {r['probed']} centres, {r['failed']} failed, {added}.")
        if e.get("refinement"):
            lines.append("")
    for key, e in sorted(doc["entries"].items()):
        a0, a1 = e["axes"]
        short = []
        for ln in e["reached"]:
            ends = ["nowhere (its first controller failed)" if r is None else f"{r:.3g}"
                    for r, why in zip(ln["reached"], ln["stop_reasons"], strict=True) if why != "reached target"]
            if ends:
                at = a1["name"] if e["lines_along"] == "gamma" else a0["name"]
                short.append(f"at {at} {ln['at']:.3g} to {', '.join(ends)}")
        if short:
            lines += [f"{key}: lines that stopped short of the box: {'; '.join(short)}.", ""]
    lines += ["Steady walking up a slope needs an average friction ratio of tan(slope) at the feet (the "
              "contact forces carry the weight; an average of forces in the friction cone stays in it): "
              "tan 25° = 0.47, so the HILL box's corner of steep slopes and friction below about 0.47 cannot be "
              "climbed at a steady pace for the 8 rising footfalls the task asks, whatever the controller.", ""]
    for key, e in sorted(doc["entries"].items()):
        a0, a1 = e["axes"]
        lines += [f"{key}: cell centres done (`#`) and not (`.`), one row per {a0['name']} (rising downwards), "
                  f"{a1['name']} rising to the right:", "", "```", *e["map"], "```", ""]
    return lines


def report(summaries: dict[str, dict], *, root: Path, out: Path) -> str:
    """REPRODUCTION.md from each character's summary ({"tasks", "wall_s", "command"}), with
    the figures redrawn beside each character's paths."""
    js = plotly_js(root / "figures")
    lines = ["# Reproduction", "", "Generated from the stored runs; do not edit by hand. Every number below is "
             "read from the path files beside each summary."]
    for character, doc in summaries.items():
        folder = character_folder(root, character)
        made_by: dict[tuple, list[str]] = {}
        runs = task_runs(doc)
        for task in ordered_tasks(doc["tasks"]):
            made_by.setdefault((runs[task]["command"], runs[task]["wall_s"]), []).append(task)
        if len(made_by) <= 1:
            (command, wall), = made_by or {(doc.get("command", "stepstone reproduce"), doc["wall_s"]): []}
            lines += ["", f"* {character}: `{command}`, {wall / 60:.1f} minutes on this machine, paths in "
                      f"`{_rel(folder, out)}/paths/`."]
        else:
            lines += ["", f"* {character}, paths in `{_rel(folder, out)}/paths/`, by task:"]
            lines += [f"  * {', '.join(names)}: `{command}`, {wall / 60:.1f} minutes on this machine."
                      for (command, wall), names in made_by.items()]
    lines.append("")
    manifest = load_manifest(root)
    clips = (manifest or {}).get("clips", {})
    lines += targets_section(summaries, bench_dir=root.parent / "bench")
    lines += robustness_section(summaries, robust.load(root), root=root, out=out)
    lines += adaptation_section(adaptation.load(root), root=root, out=out)
    lines += regions_section(regions.load(root), root=root, out=out)
    lines += videos_section(manifest, root=root, out=out)
    planar = summaries.get("planar")
    if planar:
        for task in ordered_tasks(planar["tasks"]):
            lines += _task_section(task, planar["tasks"][task], folder=root, out=out, js=js,
                                   clip=clips.get(f"planar/{task}"), root=root)
    for character, doc in summaries.items():
        if character == "planar":
            continue
        lines += [f"## The {character} character", "",
                  f"The same {_count(len(PAPER_METHODS))} methods on the same {_count(len(TASK_NAMES))} tasks "
                  f"with the {character} character's parameter sets (SPEC §2, 3D column), its γ reached beside "
                  "the planar character's.", ""]
        for task in ordered_tasks(doc["tasks"]):
            planar_rows = (planar or {}).get("tasks", {}).get(task, {})
            first = planar_rows[sorted(planar_rows)[0]] if planar_rows else {}
            lines += _task_section(task, doc["tasks"][task], folder=character_folder(root, character), out=out,
                                   js=js, level="###", planar=first, clip=clips.get(f"{character}/{task}"), root=root)
    lines += ["## Reading the tables", "",
              "* *γ reached*: the last path point; *stop*: why the run ended (reached target, budget spent, "
              "stalled, failed — GRAD's red ×).",
              "* *evals to X*: evaluations when the path first reached γ = X; – if never.",
              "* *f at compare γ / HYBRID*: f (no c_γ term) of each method's interpolated controller at the "
              "comparison γ (the dashed line), divided by HYBRID's; – where a method did not reach it, or where "
              "HYBRID's own controller fails there (its cell then says *fails at γc*) and no ratio exists. "
              "The terms table under each task shows where f comes from along each path.",
              "* *robustness*: the share of 16 perturbed runs the final controller survives "
              "(γ ± Δγ/2, starting speed ± 10 %, obstacle ± 5 cm).",
              "* *task done*: the final controller, re-simulated, completes the task under the completion rules "
              "(`stepstone/completion.py`: onto the step, beyond the sill, up the incline, across the ice, the "
              "box moved by the hands; no stepping in place; no joint over its limit, stops included; no body "
              "but the feet pressing on the scene).",
              f"* *walks on*: of {WALK_ON_FOOTFALLS} footfalls past the scored window, how many the final "
              "controller (and the controller interpolated at the comparison γ) keeps walking in the new condition.",
              "* *interpolation done*: the share of interpolated controllers, at every midpoint between "
              "consecutive path points and at both ends, that complete the task (samples in brackets).",
              "* *worst joint*: the joint with the largest filtered torque (motor + stop, 20 ms) in the final "
              "controller's walk-on run, and in brackets the largest stop torque of any joint; *worst "
              "penetration*: the deepest contact penetration in that run.", ""]
    text = "\n".join(lines)
    out.write_text(text)
    return text
