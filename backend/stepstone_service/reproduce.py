"""`stepstone reproduce`: every method on every task, through the service's own
storage and runner, then REPRODUCTION.md beside the paper's results.

The runs are experiments in a SQLite database under the output folder, run by
an in-process `Runner` (the same code `stepstone serve` runs). The paths are
exported as JSON; the report and the figures are generated from those files
only, so every number in the report can be checked against them.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import time
from pathlib import Path

from stepstone.methods import PAPER_METHODS
from stepstone.tasks import get_task
from stepstone_service import paths as path_docs
from stepstone_service.runner import Runner
from stepstone_service.storage import Storage

# What the paper reports (SPEC §5), per task and method.
PAPER = {
    "STEPUP": {"GRAD": "fails above 0.11 m", "HYBRID": "0.65 m; slower than STOC2/3, best quality",
               "STOC1": "0.27 m, crawls", "STOC2": "0.65 m", "STOC3": "0.65 m, like STOC2"},
    "STEPOVER": {"GRAD": "≤ 0.07 m", "HYBRID": "0.55 m", "STOC1": "stalls at 0.14 m", "STOC2": "0.55 m",
                 "STOC3": "0.55 m"},
    "PUSH": {"GRAD": "succeeds", "HYBRID": "succeeds, best quality", "STOC1": "stuck early",
             "STOC2": "succeeds, quality ≈ HYBRID", "STOC3": "fastest, worst quality"},
    "HILL": {"GRAD": "fails after 22°", "HYBRID": "≥ 30°", "STOC1": "stalls at 26°", "STOC2": "≥ 30°",
             "STOC3": "≥ 30°"},
    "ICE": {"GRAD": "(not reported)", "HYBRID": "µ 0.08, best, 10× slower", "STOC1": "(not reported)",
            "STOC2": "µ 0.08", "STOC3": "µ 0.08, worst quality"},
}
LANDMARKS = {"STEPUP": (0.11, 0.27, 0.48, 0.65), "STEPOVER": (0.07, 0.14, 0.35, 0.55), "PUSH": (9.0, 18.0, 28.0),
             "HILL": (12.0, 22.0, 26.0, 30.0), "ICE": (0.15, 0.12, 0.08)}
# STEPOVER "about twice as slow" as STEPUP (the paper): 1.5 times the budget
DEFAULT_BUDGET = {"STEPUP": 8000, "STEPOVER": 12000, "PUSH": 2500, "HILL": 2500, "ICE": 2000}
STEPUP_SEEDS = 3


# The 3D character's evaluations cost ~3x the planar's (longer steps of a bigger model)
DEFAULT_BUDGET_3D = {"STEPUP": 1000, "STEPOVER": 1000, "PUSH": 600, "HILL": 600, "ICE": 600}
SUBFOLDER = {"planar": "", "3d": "3d"}  # each character's runs, under the reproduction folder


def character_folder(root: Path, character: str) -> Path:
    return root / SUBFOLDER.get(character, character)


def plan(tasks, methods, budget, seed, seeds_stepup, character: str = "planar") -> list[dict]:
    defaults = DEFAULT_BUDGET if character == "planar" else DEFAULT_BUDGET_3D
    runs = []
    for name in tasks:
        seeds = [seed + k for k in range(seeds_stepup)] if name == "STEPUP" else [seed]
        for s in seeds:
            runs.append({"task": name, "methods": list(methods), "budget": budget or defaults[name], "seed": s,
                         "character": character})
    return runs


def run_experiments(storage: Storage, runs: list[dict], evaluator, *, jobs: int, progress=None) -> list[int]:
    ids = [storage.create_experiment(task=r["task"], methods=r["methods"], budget=r["budget"], seed=r["seed"],
                                     character=r.get("character", "planar"),
                                     options={"robustness_runs": 16}).id for r in runs]
    runner = Runner(storage, evaluator, max_jobs=jobs, lease_s=120, poll_s=0.2).start()
    try:
        while True:
            all_jobs = [storage.get_job(j) for e in ids for j in storage.get_experiment(e).job_ids]
            if progress is not None:
                progress(all_jobs)
            if all(j.state in ("finished", "failed", "cancelled") for j in all_jobs):
                break
            time.sleep(1.0)
    finally:
        runner.stop()
    return ids


def export(storage: Storage, experiment_ids: list[int], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for e in experiment_ids:
        exp = storage.get_experiment(e)
        for j in exp.job_ids:
            job = storage.get_job(j)
            doc = path_docs.job_path_json(job, storage.points(j))
            doc["experiment"] = {"task": exp.task, "seed": exp.seed, "methods": exp.methods}
            f = folder / f"{job.task.lower()}-{job.method.lower()}-seed{job.seed}.json"
            f.write_text(json.dumps(doc, indent=1) + "\n")
            files.append(f)
    return files


def landmark_evaluations(doc: dict, landmark: float) -> int | None:
    task = get_task(doc["task"], doc.get("character", "planar"))
    for p in doc["points"]:
        if task.advance(p["gamma"]) >= task.advance(landmark) - 1e-9:
            return p["evaluations"]
    return None


def summarise(files: list[Path], evaluator) -> dict:
    """Per task, per seed, per method: what the stored paths say."""
    out: dict = {}
    for f in files:
        doc = json.loads(f.read_text())
        task = doc["task"]
        final = doc.get("final") or {}
        row = {
            "file": f.name, "character": doc.get("character", "planar"), "seed": doc["seed"],
            "method": doc["method"], "gamma_reached": doc["gamma_reached"],
            "evaluations": doc["evaluations"], "simulations": doc["simulations"], "stop_reason": doc["stop_reason"],
            "wall_s": doc["points"][-1]["wall_s"] if doc["points"] else 0.0,
            "f_compare": final.get("f_compare"), "compare_gamma": final.get("compare_gamma"),
            "robustness": (final.get("robustness") or {}).get("share"),
            "landmarks": {str(g): landmark_evaluations(doc, g) for g in LANDMARKS[task]},
            "interpolation": final.get("interpolation") or {"share": None, "samples": 0},
            "walks_on": final.get("walks_on") or {}, "walks_on_compare": final.get("walks_on_compare") or {},
            "points": [(p["evaluations"], p["gamma"], p["kind"]) for p in doc["points"]],
        }
        out.setdefault(task, {}).setdefault(doc["seed"], {})[doc["method"]] = row
    for runs in out.values():
        for methods in runs.values():
            ref = (methods.get("HYBRID") or {}).get("f_compare")
            for row in methods.values():
                f = row["f_compare"]
                row["ratio_to_hybrid"] = (f / ref) if (f is not None and ref) else None
    return out


def _fmt(x, digits=3):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def plotly_js(figures_folder: Path) -> Path:
    """One copy of plotly.min.js (from the plotly package) that every character's HTML figures load."""
    js = figures_folder / "plotly.min.js"
    if not js.exists():
        from plotly.offline import get_plotlyjs

        figures_folder.mkdir(parents=True, exist_ok=True)
        js.write_text(get_plotlyjs())
    return js


def figures(task: str, rows: dict, folder: Path, js: Path | None = None) -> tuple[str, str]:
    """The paper-style figure for one run: PNG (matplotlib) and interactive HTML (plotly,
    loading `js`, by default a plotly.min.js beside it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    character = next(iter(rows.values())).get("character", "planar")
    t = get_task(task, character)
    folder.mkdir(parents=True, exist_ok=True)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [3, 1]})
    pfig = make_subplots(rows=1, cols=2, column_widths=[0.75, 0.25],
                         subplot_titles=(f"{task}: γ against evaluations", "final f / HYBRID's"))
    compare = None
    for method, row in sorted(rows.items()):
        ev = [p[0] for p in row["points"]]
        g = [p[1] for p in row["points"]]
        line, = ax.plot(ev, g, label=method, lw=1.6)
        pfig.add_trace(go.Scatter(x=ev, y=g, mode="lines", name=method), row=1, col=1)
        for e, gg, kind in row["points"]:
            if kind == "stochastic fallback":
                ax.plot(e, gg, "o", mfc="none", mec="red", ms=8)
        if method == "GRAD" and row["stop_reason"] == "failed" and ev:
            ax.plot(ev[-1], g[-1], "x", color="red", ms=10, mew=2)
        compare = row["compare_gamma"] if row["compare_gamma"] is not None else compare
    if compare is not None:
        ax.axhline(compare, ls="--", color="grey", lw=1)
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"γ ({t.gamma_unit})")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{task}: γ against cumulative evaluations")
    names = [m for m in sorted(rows) if rows[m]["ratio_to_hybrid"] is not None]
    ratios = [rows[m]["ratio_to_hybrid"] for m in names]
    bx.barh(names, ratios, color="tab:blue")
    for k, m in enumerate(names):
        bx.text(ratios[k], k, f" {rows[m]['evaluations']}", va="center", fontsize=8)
    bx.set_title(f"f at γ = {_fmt(compare)} / HYBRID's")
    pfig.add_trace(go.Bar(x=ratios, y=names, orientation="h", text=[rows[m]["evaluations"] for m in names],
                          showlegend=False), row=1, col=2)
    fig.tight_layout()
    png = folder / f"{task.lower()}.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    html = folder / f"{task.lower()}.html"
    js = plotly_js(folder) if js is None else js
    pfig.write_html(html, include_plotlyjs=os.path.relpath(js, folder))
    return png.name, html.name


def _rel(path: Path, out: Path) -> Path:
    return path.relative_to(out.parent) if path.is_relative_to(out.parent) else path


def _task_section(task: str, runs: dict, *, folder: Path, out: Path, js: Path, level: str = "##",
                  planar: dict | None = None) -> list[str]:
    """One task's table (first seed), its figure and, with several seeds, the spread.
    `planar`: the planar character's rows for the same task, shown beside a 3D table."""
    first_seed = sorted(runs)[0]
    rows = runs[first_seed]
    character = next(iter(rows.values())).get("character", "planar")
    t = get_task(task, character)
    png, html = figures(task, rows, folder / "figures", js)
    rel = _rel(folder / "figures", out)
    beside = planar is not None
    lines = [f"{level} {task}: {t.title} (γ in {t.gamma_unit}, γ0 {t.gamma0:g}, target {t.gamma_target:g}, "
             f"{len(t.parameters)} parameters)", "",
             f"![{task}]({rel}/{png}) — [interactive]({rel}/{html})", "",
             "| method | paper | " + ("γ reached (planar) | " if beside else "") + "γ reached (ours) | stop | "
             "evaluations | " + " | ".join(f"evals to {g:g}" for g in LANDMARKS[task])
             + " | task done | walks on (final; at compare γ) | f at compare γ / HYBRID | robustness | "
             "interpolation done | worst joint (N·m, stop) | worst penetration (mm) | wall s |",
             "|---|---|" + ("---|" if beside else "") + "---|---|---|" + "---|" * len(LANDMARKS[task])
             + "---|---|---|---|---|---|---|---|"]
    for method in [m for m in (*PAPER_METHODS, "CMA") if m in rows]:
        r = rows[method]
        interp = r["interpolation"]
        other = ""
        if beside:
            p = (planar or {}).get(method)
            other = f"{_fmt(p['gamma_reached']) if p else '–'} | "
        lines.append(
            f"| {method} | {PAPER[task].get(method, '(beyond the paper)')} | {other}{_fmt(r['gamma_reached'])} | "
            f"{r['stop_reason']} | {r['evaluations']} | "
            + " | ".join(_fmt(r["landmarks"][str(g)]) for g in LANDMARKS[task])
            + f" | {_done_cell(r)} | {_walk_cell(r.get('walks_on'))}; {_walk_cell(r.get('walks_on_compare'))}"
            f" | {_ratio_cell(r, folder / 'paths')} | {_fmt(r['robustness'])} | "
            f"{_fmt(interp['share'])} ({interp.get('samples', 0)}) | {_body_cells(r.get('walks_on'))} | "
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
        return _fmt(row["ratio_to_hybrid"])
    f = paths / row["file"]
    final = (json.loads(f.read_text()).get("final") or {}) if f.exists() else {}
    return "fails at γc" if final.get("fails_at_compare") else "–"


def _terms_table(task: str, rows: dict, paths: Path) -> list[str]:
    """Where each method's f comes from near the comparison γ: the terms of its last path
    point at or before it (read from the path files), so a quality ratio can be read
    as style against distance from θ0."""
    found = {}
    for method in [m for m in (*PAPER_METHODS, "CMA") if m in rows]:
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
           f"({_fmt(next(iter(rows.values()))['compare_gamma'])}):", "",
           "| method | γ | " + " | ".join(names) + " | f |", "|---|---|" + "---|" * len(names) + "---|"]
    for method, p in found.items():
        out.append(f"| {method} | {_fmt(p['gamma'])} | " + " | ".join(_fmt(p["terms"].get(k)) for k in names)
                   + f" | {_fmt(p['f'])} |")
    return out


def load_summaries(root: Path) -> dict[str, dict]:
    """Every character's stored summary under the reproduction folder, by character."""
    out = {}
    for character in SUBFOLDER:
        f = character_folder(root, character) / "summary.json"
        if f.exists():
            doc = json.loads(f.read_text())
            doc["tasks"] = {task: {int(seed): rows for seed, rows in runs.items()}
                            for task, runs in doc["tasks"].items()}
            out[character] = doc
    return out


TARGET_METHODS = ("HYBRID", "STOC2", "STOC3")  # the paper's: these reach every target


def _reached(task, row: dict) -> bool:
    """The run reached the target and its final controller, re-simulated, does the task."""
    return (task.advance(row["gamma_reached"]) >= task.advance(task.gamma_target) - 1e-9
            and bool(row.get("walks_on")) and row["walks_on"]["done"])


def targets_section(summaries: dict[str, dict]) -> list[str]:
    """Per character and task: did HYBRID, STOC2 and STOC3 reach the target with the task
    done (on every seed), and how far they got; the deepest penetration of the task's final runs."""
    lines = ["## The targets, under the completion rules", "",
             "Every path point was accepted only if its motion completed the task "
             "(`workers/stepstone/completion.py`); *γ reached* is therefore a γ at which the task is done. "
             "A cell reads `γ reached ✓` when the run reached the paper's target and its final controller, "
             "re-simulated, does the task; seeds are separated by `/`.", "",
             "| character | task | target | " + " | ".join(TARGET_METHODS) + " | target met | "
             "worst penetration of the final runs (mm) |",
             "|---|---|---|" + "---|" * len(TARGET_METHODS) + "---|---|"]
    for character, doc in summaries.items():
        for name, runs in doc["tasks"].items():
            task = get_task(name, character)
            cells, met = [], True
            for m in TARGET_METHODS:
                rows = [runs[s][m] for s in sorted(runs) if m in runs[s]]
                if not rows:
                    cells.append("–")
                    continue
                cells.append(" / ".join(f"{_fmt(r['gamma_reached'])}{' ✓' if _reached(task, r) else ''}"
                                        for r in rows))
                met &= all(_reached(task, r) for r in rows)
            pens = [r["walks_on"]["measures"].get("max_penetration_m", 0.0) for seed_rows in runs.values()
                    for r in seed_rows.values() if r.get("walks_on")]
            pen = f"{1000 * max(pens):.1f}" if pens else "–"
            lines.append(f"| {character} | {name} | {task.gamma_target:g} {task.gamma_unit} | " + " | ".join(cells)
                         + f" | {'yes' if met else '**no**'} | {pen} |")
    lines.append("")
    return lines


def report(summaries: dict[str, dict], *, root: Path, out: Path) -> str:
    """REPRODUCTION.md from each character's summary ({"tasks", "wall_s", "command"})."""
    js = plotly_js(root / "figures")
    lines = ["# Reproduction", "", "Generated from the stored runs; do not edit by hand. Every number below is "
             "read from the path files beside each summary."]
    for character, doc in summaries.items():
        folder = character_folder(root, character)
        lines += ["", f"* {character}: `{doc.get('command', 'stepstone reproduce')}`, "
                  f"{doc['wall_s'] / 60:.1f} minutes on this machine, paths in `{_rel(folder, out)}/paths/`."]
    lines.append("")
    lines += targets_section(summaries)
    planar = summaries.get("planar")
    if planar:
        for task, runs in planar["tasks"].items():
            lines += _task_section(task, runs, folder=root, out=out, js=js)
    for character, doc in summaries.items():
        if character == "planar":
            continue
        lines += [f"## The {character} character", "",
                  f"The same five methods on the same five tasks with the {character} character's parameter "
                  "sets (SPEC §2, 3D column), its γ reached beside the planar character's.", ""]
        for task, runs in doc["tasks"].items():
            planar_rows = (planar or {}).get("tasks", {}).get(task, {})
            first = planar_rows[sorted(planar_rows)[0]] if planar_rows else {}
            lines += _task_section(task, runs, folder=character_folder(root, character), out=out, js=js, level="###",
                                   planar=first)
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
              "* *walks on*: of 20 footfalls past the scored window, how many the final controller (and the "
              "controller interpolated at the comparison γ) keeps walking in the new condition.",
              "* *interpolation done*: the share of interpolated controllers, at every midpoint between "
              "consecutive path points and at both ends, that complete the task (samples in brackets).",
              "* *worst joint*: the joint with the largest filtered torque (motor + stop, 20 ms) in the final "
              "controller's walk-on run, and in brackets the largest stop torque of any joint; *worst "
              "penetration*: the deepest contact penetration in that run.", ""]
    text = "\n".join(lines)
    out.write_text(text)
    return text
