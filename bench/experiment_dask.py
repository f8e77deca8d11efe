"""The comparison's runs on a Dask cluster against the local pool (`gcs-planner experiment
--scheduler`, SPEC §9): the same tasks on local worker processes and on a
distributed.LocalCluster of as many single-threaded worker processes, on loopback; the wall
time of each, the CPU seconds beside it and the load average, and the check that both wrote
the same runs.jsonl rows (all but the runs' own timings).

    python bench/experiment_dask.py                    # 3 runs of the paper's design, 2 workers
    python bench/experiment_dask.py --runs 5 --repeat 3 --workers 2

Pass: the cluster's median wall time is within --target (default 1.2) times the local pool's,
and the rows are identical. The cluster is started before its runs are timed (a user's
cluster is up before `gcs-planner experiment --scheduler` connects to it); its start is
printed apart. Local and cluster runs alternate, so that a change of the machine's load hits
both. Exit code 0 on pass, 1 on fail.
"""

from __future__ import annotations

import argparse
import glob
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs_planner.experiment.design import MAIN_LABELS, STUDIES, Design, load_scenarios
from gcs_planner.experiment.runner import RUNS_FILE, read_records, run_tasks

ROOT = Path(__file__).resolve().parent.parent


def _children_cpu() -> float:
    """CPU seconds of this process's children: the reaped ones (the local pool's, after its
    run) and the living ones (the cluster's workers; psutil comes with distributed)."""
    import psutil

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    living = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            times = child.cpu_times()
        except psutil.Error:
            continue
        living += times.user + times.system
    return usage.ru_utime + usage.ru_stime + living


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def _rows(folder: Path) -> dict[str, dict[str, Any]]:
    return {r["key"]: {k: v for k, v in r.items() if k not in ("elapsed_s", "cpu_s")}
            for r in read_records(folder / RUNS_FILE)}


def _timed(label: str, run: Any) -> tuple[float, float, float]:
    """(wall s, CPU s of this process and its reaped children, the runs' own CPU s)."""
    load = _load()
    cpu0, children0, t0 = time.process_time(), _children_cpu(), time.perf_counter()
    out = run()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0 + _children_cpu() - children0
    planned = sum(float(r["cpu_s"]) for r in read_records(out / RUNS_FILE))
    print(f"  {label:8s} wall {wall:6.2f} s  CPU {cpu:6.2f} s (runs {planned:6.2f} s)  "
          f"load {load} -> {_load()}", flush=True)
    return wall, cpu, planned


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per planner and scenario")
    parser.add_argument("--generations", type=int, help="generations per run (default: each "
                        "scenario's)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes = "
                        "cluster workers (one thread each)")
    parser.add_argument("--repeat", type=int, default=2, help="local/cluster pairs timed")
    parser.add_argument("--target", type=float, default=1.2)
    args = parser.parse_args(argv)

    from distributed import LocalCluster

    from gcs_planner.planners.separate_jade import warm_up

    scenarios = load_scenarios(sorted(glob.glob(str(ROOT / "scenarios" / "paper-*.json"))))
    tasks = Design(scenarios, MAIN_LABELS, STUDIES, runs=args.runs,
                   generations=args.generations).tasks()
    warm_up()  # this process's kernels, before any timing (the local runner's first step)
    print(f"{len(tasks)} runs (the paper's design, {args.runs} runs each); {args.workers} "
          f"workers; {os.cpu_count()} CPUs; load {_load()}", flush=True)
    t0 = time.perf_counter()
    cluster: Any = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                host="127.0.0.1", dashboard_address=None)
    print(f"  LocalCluster of {args.workers} workers started in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    local: list[tuple[float, float, float]] = []
    dask: list[tuple[float, float, float]] = []
    same = True
    with cluster, tempfile.TemporaryDirectory(prefix="gcs-experiment-dask-") as tmp:
        for k in range(args.repeat):
            here, there = Path(tmp) / f"local-{k}", Path(tmp) / f"dask-{k}"

            def run_local(out: Path = here) -> Path:
                run_tasks(tasks, out, workers=args.workers, progress=False)
                return out

            def run_dask(out: Path = there) -> Path:
                run_tasks(tasks, out, progress=False, scheduler=cluster.scheduler_address)
                return out

            pair = [("local", run_local, local), ("cluster", run_dask, dask)]
            for label, run, into in pair if k % 2 == 0 else pair[::-1]:
                into.append(_timed(label, run))
            same = same and _rows(here) == _rows(there) and len(_rows(here)) == len(tasks)
    wall_local = statistics.median(w for w, _, _ in local)
    wall_dask = statistics.median(w for w, _, _ in dask)
    ratio = wall_dask / wall_local
    print(f"median wall: local {wall_local:.2f} s, cluster {wall_dask:.2f} s: {ratio:.2f}x "
          f"(target {args.target:g}x); CPU local {statistics.median(c for _, c, _ in local):.1f}"
          f" s, cluster {statistics.median(c for _, c, _ in dask):.1f} s; rows identical: "
          f"{same}; load {_load()}")
    return 0 if same and ratio <= args.target else 1


if __name__ == "__main__":
    sys.exit(main())
