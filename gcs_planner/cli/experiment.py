"""``gcs-planner experiment``: the paper's comparison (§IV) — run every (planner, scenario, run)
in parallel, resumably, and write the report (docs/experiments.md)."""

from __future__ import annotations

import argparse
import glob
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from gcs_planner.errors import ScenarioError

#: ``--quick``: enough to see every table and figure, in well under a minute.
QUICK_RUNS = 3
QUICK_GENERATIONS = 20


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "experiment",
        help="reproduce the paper's comparison of planners (Tables IV-IX, Figs. 8-10)",
        description="Run planners A-E and New_6/12/18 (and Table IX's D_30, E_30, Fig. 10's "
        "N_p study) on the scenarios, each run with its own derived seed, in parallel; "
        "finished runs in OUT/runs.jsonl are skipped; then write OUT/README.md with the "
        "paper's figures beside ours, CSV tables and PNG figures.",
    )
    parser.add_argument("--scenarios", nargs="+", required=True, metavar="SCENARIO.json",
                        help="scenario files (globs are expanded)")
    parser.add_argument("--planners", default="all",
                        help="'all' (A, B, C, D, E, New_6, New_12, New_18) or a comma list of "
                        "labels (also D_30, E_30, 'New_6 N_p=8', ...)")
    parser.add_argument("--studies", default="all",
                        help="'all' (main, table9, fig10 when the planners are all eight) or a "
                        "comma list")
    parser.add_argument("--runs", type=int, help=f"runs per planner and scenario (default 25; "
                        f"{QUICK_RUNS} with --quick)")
    parser.add_argument("--generations", type=int,
                        help=f"generations per run (default: each scenario's; "
                        f"{QUICK_GENERATIONS} with --quick)")
    parser.add_argument("--out", required=True, help="output folder (runs.jsonl, README.md, "
                        "CSV, PNG)")
    parser.add_argument("--workers", type=int, help="worker processes (default: os.cpu_count())")
    parser.add_argument("--scheduler", metavar="HOST:PORT",
                        help="run on the Dask distributed cluster of this scheduler (also "
                        "dask://HOST:PORT) instead of local worker processes: as many runs at "
                        "once as its workers have threads; needs the cluster extra")
    parser.add_argument("--seed", type=int, default=0, help="base seed the runs' seeds derive "
                        "from (default 0)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a first look: {QUICK_RUNS} runs of {QUICK_GENERATIONS} "
                        "generations unless --runs/--generations say otherwise")
    parser.add_argument("--report-only", action="store_true",
                        help="do not run anything; write the report from the finished runs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def _expand(patterns: list[str]) -> list[str]:
    paths: list[str] = []
    for pattern in patterns:
        matched = sorted(glob.glob(pattern)) if glob.has_magic(pattern) else [pattern]
        if not matched:
            raise ScenarioError("scenarios", f"no file matches {pattern!r}")
        paths.extend(matched)
    return paths


def code_version() -> str:
    """The git commit of the code that ran (``+dirty`` when gcs_planner/ had local changes), or
    ``unknown`` outside a work tree."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "gcs_planner"], cwd=root,
                               text=True, capture_output=True, check=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def run(args: argparse.Namespace) -> int:
    from gcs_planner.experiment.design import (
        SPEC_REVISION,
        Design,
        load_scenarios,
        parse_planners,
        parse_studies,
    )
    from gcs_planner.experiment.report import record_invocation, write_report
    from gcs_planner.experiment.runner import run_tasks

    runs = args.runs if args.runs is not None else (QUICK_RUNS if args.quick else 25)
    generations = args.generations if args.generations is not None else (
        QUICK_GENERATIONS if args.quick else None)
    if runs < 1:
        raise ScenarioError("runs", "must be at least 1")
    if generations is not None and generations < 1:
        raise ScenarioError("generations", "must be at least 1")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError("workers", "must be at least 1")
    labels = parse_planners(args.planners)
    design = Design(
        scenarios=load_scenarios(_expand(args.scenarios)),
        labels=labels,
        studies=parse_studies(args.studies, labels),
        runs=runs,
        generations=generations,
        base_seed=args.seed,
    )
    tasks = design.tasks()
    t0 = time.perf_counter()
    if not args.report_only:
        summary = run_tasks(tasks, args.out, workers=args.workers,
                            progress=not args.no_progress, scheduler=args.scheduler)
        where = "" if summary.where == "local" else f" of the Dask cluster at {summary.where}"
        print(f"gcs-planner experiment: {summary.executed} runs executed, {summary.skipped} "
              f"already finished, {summary.wall_s:.1f} s on {summary.workers} workers{where}",
              file=sys.stderr)
    report = write_report(design, args.out)
    wall = time.perf_counter() - t0
    if not args.report_only:
        record_invocation(report.parent, {
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - wall)),
            "total": len(tasks), "executed": summary.executed, "skipped": summary.skipped,
            "wall_s": round(wall, 1), "workers": summary.workers, "where": summary.where,
            "code": code_version(),
            "spec": SPEC_REVISION,
            "load": " ".join(f"{v:.2f}" for v in os.getloadavg()),
            "machine": f"{os.cpu_count()} CPUs, {platform.machine()}, "
                       f"Python {platform.python_version()}",
        })
        write_report(design, args.out, figures=False)  # the text, with this wall time
    print(f"gcs-planner experiment: report {report}", file=sys.stderr)
    return 0
