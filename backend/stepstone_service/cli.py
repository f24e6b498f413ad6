"""The service's sub-commands of `stepstone`: `serve`, `runner` and `reproduce`.

Mounted into the one `stepstone` command through the entry-point group
`stepstone.commands` (pyproject.toml), so the algorithm-level CLI (`stepstone.cli`)
never imports the service. Errors are reported by `stepstone.cli.main`, as one line
and exit status 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

from stepstone.cli import _CHARACTER_HELP, UsageError, _character, _emit, _positive_int, _writable


def cmd_serve(args) -> int:
    import ipaddress

    import uvicorn

    from stepstone_service.api.app import create_app
    from stepstone_service.settings import Settings

    overrides = {"host": args.host, "port": args.port}
    if args.no_runner:
        overrides["embedded_runner"] = False
    settings = Settings(**{k: v for k, v in overrides.items() if v is not None})
    host = settings.host.strip("[]").lower()
    try:
        loopback = host in ("localhost", "localhost.") or ipaddress.ip_address(host).is_loopback
    except ValueError:  # any other name may resolve to anything
        loopback = False
    if not settings.api_token and not loopback:
        raise UsageError(f"refusing to serve on {settings.host} without STEPSTONE_API_TOKEN: anyone who can reach "
                         "it could submit and cancel jobs; set a token, or serve on 127.0.0.1")
    print(f"Stepstone: API and dashboard at http://{settings.host}:{settings.port}/  "
          f"(database {settings.database_url}, evaluator {settings.evaluator}, "
          f"runner {'embedded' if settings.embedded_runner else 'separate'})", file=sys.stderr)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning")
    return 0


def cmd_runner(args) -> int:
    import signal

    from stepstone_service.runner import Runner, make_evaluator
    from stepstone_service.settings import Settings
    from stepstone_service.storage import Storage

    settings = Settings()
    storage = Storage(settings.database_url)
    runner = Runner(storage, make_evaluator(settings), max_jobs=args.jobs or settings.runner_jobs,
                    lease_s=settings.lease_s, poll_s=settings.poll_s)
    signal.signal(signal.SIGTERM, lambda *_: runner.request_stop())
    print(f"Stepstone runner {runner.owner}: database {settings.database_url}, evaluator {settings.evaluator}",
          file=sys.stderr)
    runner.run_forever()
    return 0


def cmd_reproduce(args) -> int:
    from tqdm import tqdm

    from stepstone.methods import PAPER_METHODS, get_method
    from stepstone.tasks import TASK_NAMES, get_task
    from stepstone_service.reproduce import common, report, run

    tasks = [get_task(t, args.character).name for t in args.task] if args.task else list(TASK_NAMES)
    methods = [get_method(m).name for m in args.methods] if args.methods else list(PAPER_METHODS)
    if args.with_cma and "CMA" not in methods:
        methods.append("CMA")
    if "HYBRID" not in methods and not args.robust_only:
        raise UsageError("the comparison needs HYBRID among the methods")
    root = Path(args.out_dir)
    _writable(args.report, "--report")  # before any run: a bad --report must not cost the runs
    if root.exists() and not root.is_dir():
        raise UsageError(f"--out-dir {args.out_dir} is not a directory")
    only = [f for f, on in (("--report-only", args.report_only), ("--videos-only", args.videos_only),
                            ("--robustness-only", args.robustness_only), ("--robust-only", args.robust_only),
                            ("--regions-only", args.regions_only)) if on]
    if len(only) > 1:
        raise UsageError(f"{' and '.join(only)}: pick one (--videos-only and --robustness-only rebuild the report "
                         "too)")
    command = " ".join(["stepstone", *sys.argv[1:]]) if sys.argv[1:2] == ["reproduce"] else "stepstone reproduce"
    if args.report_only:  # the report again from the stored summaries and paths, no runs
        report.report(common.load_summaries(root), root=root, out=Path(args.report))
        _emit({"report": args.report}, args.json, f"wrote {args.report} from the runs stored in {root}")
        return 0
    if args.videos_only:  # each task's best stored controller and the montage, then the report; no runs
        doc = _videos(root, None, tasks if args.task else None, quiet=args.quiet)
        report.report(common.load_summaries(root), root=root, out=Path(args.report))
        _emit({"report": args.report, "videos": doc}, args.json,
              f"wrote {len([c for c in doc['clips'].values() if c.get('video')])} clips in {root}/videos, the "
              f"montage and {args.report} from the runs stored in {root}")
        return 0
    if args.robustness_only:  # every stored path under the perturbation family, then the report; no runs
        doc = _robustness(root, None, tasks if args.task else None, command=command, quiet=args.quiet)
        report.report(common.load_summaries(root), root=root, out=Path(args.report))
        _emit({"report": args.report, "robustness": str(root / "robustness.json"), "wall_s": doc["wall_s"]},
              args.json, f"measured {len(doc['entries'])} stored paths under the perturbation family into "
              f"{root}/robustness.json ({doc['wall_s'] / 60:.1f} min) and wrote {args.report}")
        return 0
    if args.robust_only:  # issue #14's robust runs (those not stored yet), their courses, then the report
        from stepstone_service.reproduce import adaptation

        robust_methods = [m for m in adaptation.METHODS if not args.methods or m in methods]
        if not robust_methods:
            raise UsageError(f"--robust-only runs {' and '.join(adaptation.METHODS)}; --methods names neither")
        settings = list(dict.fromkeys(args.robust_setting or [adaptation.STRICT]))
        unknown = [n for n in settings if n not in adaptation.SETTINGS]
        if unknown:
            raise UsageError(f"--robust-setting {unknown[0]!r}: the settings are {', '.join(adaptation.SETTINGS)}")
        doc = adaptation.measure(root, tasks=[t for t in adaptation.TASKS if t in tasks], methods=robust_methods,
                                 settings=settings, character=args.character, seeds=(args.seed,), jobs=args.jobs,
                                 command=command,
                                 log=(lambda _: None) if args.quiet else (lambda line: print(line, file=sys.stderr)))
        report.report(common.load_summaries(root), root=root, out=Path(args.report))
        _emit({"report": args.report, "robust": str(adaptation.file_path(root)), "wall_s": doc["wall_s"]},
              args.json, f"measured {len(doc['entries'])} robust runs into {adaptation.file_path(root)} "
              f"({doc['wall_s'] / 60:.1f} min) and wrote {args.report}")
        return 0
    if args.regions_only:  # issue #16's regions, ribs and lines (those not stored yet), then the report
        from stepstone_service.reproduce import regions

        names = [n for n, r in regions.REGIONS.items() if not args.task or r["task"] in tasks]
        if not names:
            raise UsageError(f"--regions-only covers {', '.join(r['task'] for r in regions.REGIONS.values())}; "
                             "--task names neither")
        doc = regions.measure(root, names=names, command=command,
                              log=(lambda _: None) if args.quiet else (lambda line: print(line, file=sys.stderr)))
        report.report(common.load_summaries(root), root=root, out=Path(args.report))
        _emit({"report": args.report, "regions": str(root / regions.FILE), "wall_s": doc["wall_s"]}, args.json,
              f"measured {len(doc['entries'])} regions into {root / regions.FILE} ({doc['wall_s'] / 60:.1f} min) "
              f"and wrote {args.report}")
        return 0
    if args.videos:
        from stepstone import render

        render.check_available()  # before any run: a machine that cannot render must not cost the runs
    runs = run.plan(tasks, methods, args.budget, args.seed, args.seeds, args.character)
    total = sum(r["budget"] * len(r["methods"]) for r in runs)
    with tqdm(total=total, unit="eval", disable=args.quiet, dynamic_ncols=True, desc="reproduce") as bar:
        def progress(jobs):
            bar.update(sum(j.evaluations if j.state in ("queued", "running") else j.budget for j in jobs) - bar.n)
            running = [f"{j.task} {j.method} {j.gamma_reached or 0:.3g}" for j in jobs if j.state == "running"]
            bar.set_postfix_str("; ".join(running))

        files, wall = run.run(root, runs, character=args.character, jobs=args.jobs, evaluator=args.evaluator,
                                    command=command, progress=progress)
    if args.videos:
        _videos(root, [args.character], tasks, quiet=args.quiet)
    if args.robustness:
        _robustness(root, [args.character], tasks, command=command, quiet=args.quiet)
    report.report(common.load_summaries(root), root=root, out=Path(args.report))
    out_dir = common.character_folder(root, args.character)
    _emit({"report": args.report, "paths": [str(f) for f in files], "wall_s": wall}, args.json,
          f"wrote {args.report} and {len(files)} paths in {out_dir}/paths ({wall / 60:.1f} min)")
    return 0


def _videos(root: Path, characters, tasks, *, quiet: bool) -> dict:
    from stepstone_service.reproduce import videos

    montage, still = videos.default_montage(root)
    return videos.render_videos(root, characters=characters, tasks=tasks, montage=montage, still=still,
                                log=(lambda _: None) if quiet else (lambda line: print(line, file=sys.stderr)))


def _robustness(root: Path, characters, tasks, *, command: str, quiet: bool) -> dict:
    from stepstone_service.reproduce import robustness

    return robustness.measure(root, characters=characters, tasks=tasks, command=command,
                              log=(lambda _: None) if quiet else (lambda line: print(line, file=sys.stderr)))


def add_commands(sub) -> None:
    """The `stepstone.commands` entry point: add serve, runner and reproduce to `stepstone`'s sub-parsers."""
    p = sub.add_parser("serve", help="serve the API and the dashboard, with an embedded runner")
    p.add_argument("--host", help="the address to listen on (default: STEPSTONE_HOST, else 127.0.0.1)")
    p.add_argument("--port", type=int, help="the port to listen on (default: STEPSTONE_PORT, else 8000)")
    p.add_argument("--no-runner", action="store_true", help="API only; run `stepstone runner` separately")
    p.set_defaults(fn=cmd_serve)

    p = sub.add_parser("runner", help="run jobs from the database (settings from the environment)")
    p.add_argument("--jobs", type=_positive_int, help="jobs at once (default STEPSTONE_RUNNER_JOBS)")
    p.set_defaults(fn=cmd_runner)

    p = sub.add_parser("reproduce", help="every method on every task; writes REPRODUCTION.md")
    p.add_argument("--task", action="append", help="limit to a task (repeatable)")
    p.add_argument("--methods", nargs="+", help="the methods to run (default: the paper's five)")
    p.add_argument("--with-cma", action="store_true", help="add CMA, beyond the paper")
    p.add_argument("--budget", type=_positive_int, help="evaluations per run (default: per task)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (with --robust-only: the robust runs' seed)")
    p.add_argument("--seeds", type=_positive_int, default=3, help="seeds on STEPUP")
    p.add_argument("--jobs", type=_positive_int, default=2, help="runs at once")
    p.add_argument("--evaluator", choices=("ray", "local"), default="ray",
                   help="Ray actors, or in-process batches")
    p.add_argument("--character", type=_character, default="planar", help=_CHARACTER_HELP)
    p.add_argument("--out-dir", default="docs/reproduction",
                   help="the reproduction folder (the 3d character's runs go in its 3d/ subfolder)")
    p.add_argument("--report", default="REPRODUCTION.md", help="the report to write (checked before the runs)")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild the report and figures from the stored runs without running anything")
    p.add_argument("--videos", action="store_true",
                   help="after the runs, render each task's best stored controller and the montage (minutes)")
    p.add_argument("--videos-only", action="store_true",
                   help="render each task's best stored controller (<out-dir>/videos/), the montage and its still "
                        "(montage.mp4, img/montage.png beside <out-dir>), then rebuild the report; runs nothing")
    p.add_argument("--robustness", action="store_true",
                   help="after the runs, measure their paths under the perturbation family (minutes)")
    p.add_argument("--robustness-only", action="store_true",
                   help="measure every stored path's final controller and its interpolated controllers under the "
                        "perturbation family (<out-dir>/robustness.json), then rebuild the report; runs nothing")
    p.add_argument("--robust-only", action="store_true",
                   help="issue #14's robust adaptation: HYBRID and STOC2 with robust evaluation on every task of "
                        "--character (runs not stored in <out-dir>/robust/paths, or <out-dir>/3d/robust/paths, yet; "
                        "long), the courses of every robust and non-robust path (<out-dir>/robust.json), then the "
                        "report")
    p.add_argument("--robust-setting", action="append", metavar="NAME",
                   help="with --robust-only: the robust evaluation to run, strict (no scenario of 8 may fail) or "
                        "tolerant (one may, at a penalty); repeatable (default: strict). Every stored run of either "
                        "setting is measured")
    p.add_argument("--regions-only", action="store_true",
                   help="issue #16's multidimensional continuation: the STEPUP, HILL and ICE regions, each by ribs and "
                        "by separate lines (those not stored in <out-dir>/regions yet; tens of minutes), "
                        "<out-dir>/regions.json, then the report")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(fn=cmd_reproduce)
