"""The Ray scaling benchmark: evaluations per second through `RayEvaluator` with
1 worker and with 2 workers, the same candidates, on this machine.

    python -m stepstone.bench_ray [--task STEPUP] [--n 64] [--repeats 5] [--out-dir docs/bench]

Every configuration is set up on one local Ray (started here unless Ray is
already initialised) and warmed with one untimed call (worker start-up, scene
compilation); then the configurations are timed in turn, `repeats` rounds, so
a change in background load hits them alike. The rate is candidates / best
wall time. The in-process `BatchedEvaluator` with 1 and 2 threads on the same
candidates gives Ray's overhead and what the machine's cores allow at all.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco
import ray

from stepstone.bench import _candidates
from stepstone.distributed import RayEvaluator
from stepstone.evaluation import BatchedEvaluator
from stepstone.tasks import get_task


def _wall(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _same(got, want) -> bool:
    return all(a.failed == b.failed and (a.f == b.f or (math.isnan(a.f) and math.isnan(b.f)))
               for a, b in zip(got, want, strict=True))


def ray_scaling(*, task: str = "STEPUP", n: int = 64, workers: tuple[int, ...] = (1, 2), repeats: int = 5,
                max_batch: int = 64, seed: int = 1) -> dict:
    """Evaluations per second through RayEvaluator for each worker count, and their ratio.

    All configurations are set up and warmed first, then timed in turn, round after round
    (1 worker, 2 workers, ..., in-process), so a change in background load hits them alike.
    """
    the_task = get_task(task)
    cands = _candidates(the_task, n, seed)
    started = False
    if not ray.is_initialized():
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(num_cpus=max(os.cpu_count() or 1, sum(workers)), include_dashboard=False,
                 log_to_driver=False, logging_level=logging.WARNING)
        started = True
    load_before = os.getloadavg()
    evaluators: list[RayEvaluator] = []
    try:
        configs = {}
        local1 = BatchedEvaluator(max_batch=max_batch, nthread=1)
        local2 = BatchedEvaluator(max_batch=max_batch, nthread=2)
        reference = local1.evaluate(the_task, cands)  # warm-up
        configs["in-process BatchedEvaluator, 1 thread"] = (0, 1, local1)
        configs["in-process BatchedEvaluator, 2 threads"] = (0, 2, local2)
        for w in workers:
            ev = RayEvaluator(num_workers=w, max_batch=max_batch)
            evaluators.append(ev)
            configs[f"RayEvaluator, {w} worker{'s' if w > 1 else ''}"] = (w, 1, ev)
        matches = {}
        for name, (_, _, ev) in configs.items():  # warm-up: worker start-up, scene compilation
            matches[name] = _same(ev.evaluate(the_task, cands), reference)
        walls: dict[str, list[float]] = {name: [] for name in configs}
        for _ in range(repeats):
            for name, (_, _, ev) in configs.items():
                walls[name].append(_wall(lambda ev=ev: ev.evaluate(the_task, cands)))
        rows = []
        for name, (w, nthread, ev) in configs.items():
            size = min(max_batch, math.ceil(n / w)) if w else max_batch
            row = {"config": name, "workers": w, "threads": nthread, "chunks": math.ceil(n / size),
                   "best_wall_s": min(walls[name]), "median_wall_s": statistics.median(walls[name]),
                   "walls_s": walls[name], "evals_per_s": n / min(walls[name]),
                   "matches_in_process": matches[name]}
            if w:
                row["per_worker_evaluations"] = [p["evaluations"] for p in ev.stats()["per_worker"]]
            rows.append(row)
        cluster_cpus = ray.cluster_resources().get("CPU", 0)
    finally:
        for ev in evaluators:
            ev.close()
        if started:
            ray.shutdown()
    ray_rows = {r["workers"]: r for r in rows if r["workers"]}
    local = {r["threads"]: r for r in rows if not r["workers"]}
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "mujoco": mujoco.__version__, "ray": ray.__version__, "cpus": os.cpu_count(),
                    "ray_cpus": cluster_cpus, "loadavg_before": load_before, "loadavg_after": os.getloadavg()},
        "task": the_task.name, "candidates": n, "max_batch": max_batch, "repeats": repeats, "seed": seed,
        "failed_candidates": int(sum(r.failed for r in reference)),
        "rows": rows,
    }
    if 1 in ray_rows:
        for w in workers:
            if w != 1:
                out[f"ratio_{w}_workers_over_1"] = ray_rows[w]["evals_per_s"] / ray_rows[1]["evals_per_s"]
        out["ray_1_worker_over_in_process"] = ray_rows[1]["evals_per_s"] / local[1]["evals_per_s"]
    out["in_process_ratio_2_threads_over_1"] = local[2]["evals_per_s"] / local[1]["evals_per_s"]
    return out


def table(result: dict) -> str:
    head = "| configuration | chunks | best wall s | median wall s | evals/s (best) |\n|---|---|---|---|---|\n"
    lines = [f"| {r['config']} | {r['chunks']} | {r['best_wall_s']:.3f} | {r['median_wall_s']:.3f} | "
             f"{r['evals_per_s']:.1f} |" for r in result["rows"]]
    ratios = [f"- {k.replace('_', ' ')}: **{v:.2f}**" for k, v in result.items() if k.startswith("ratio_")]
    ratios.append(f"- Ray with 1 worker / in-process 1 thread: {result['ray_1_worker_over_in_process']:.2f}")
    ratios.append(f"- in-process 2 threads / 1 thread (what the cores allow): "
                  f"{result['in_process_ratio_2_threads_over_1']:.2f}")
    return head + "\n".join(lines) + "\n\n" + "\n".join(ratios) + "\n"


def write(result: dict, out: Path) -> None:
    """ray.json and ray.md (the table, with how and where it was made) in `out`."""
    text = table(result)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ray.json").write_text(json.dumps(result, indent=2) + "\n")
    m = result["machine"]
    (out / "ray.md").write_text(
        "# Ray scaling: evaluations per second, 1 worker against 2\n\n"
        f"Made with `{result['command']}` (from `workers/stepstone/bench_ray.py`) on {m['platform']}, "
        f"{m['cpus']} CPUs, Python {m['python']}, MuJoCo {m['mujoco']}, Ray {m['ray']}.\n\n"
        f"{result['candidates']} {result['task']} candidates near theta0 (gamma within half a step of "
        f"gamma0; {result['failed_candidates']} fail), max_batch {result['max_batch']}; one warm-up call "
        f"per configuration, then {result['repeats']} rounds timing each configuration in turn; best "
        "wall time reported. Chunks are contiguous, ceil(n / workers) candidates each. Every pool "
        f"exists at once (Ray has {m['ray_cpus']:g} logical CPUs for them) but only one works at a time. "
        "Load average "
        f"(1/5/15 min) before: {_load(m['loadavg_before'])}, after: {_load(m['loadavg_after'])}.\n\n"
        + text
        + f"\nThe ratio is bounded by the {m['cpus']} cores this machine has, shared with the Ray driver "
          "and daemons, and by the chunks of the batch not costing the same (a failed walk ends early).\n")


def _load(values) -> str:
    return " / ".join(f"{v:.2f}" for v in values)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stepstone.bench_ray", description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="STEPUP")
    parser.add_argument("--n", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-batch", type=int, default=64)
    parser.add_argument("--out-dir", default="docs/bench", help="where ray.json and ray.md go ('' for neither)")
    args = parser.parse_args(argv)
    result = ray_scaling(task=args.task, n=args.n, repeats=args.repeats, max_batch=args.max_batch)
    command = "python -m stepstone.bench_ray " + " ".join(argv if argv is not None else sys.argv[1:])
    result["command"] = command.strip()
    text = table(result)
    print(text, end="")
    if args.out_dir:
        write(result, Path(args.out_dir))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
