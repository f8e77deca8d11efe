"""Budget of the paper's reproduction: CPU seconds of one run of each planner label on each paper
scenario, extrapolated to the whole experiment (25 runs, the studies of `gcs-planner
experiment --planners all`), and which planner dominates.

    python bench/experiment_budget.py              # 2 runs per (label, scenario)
    python bench/experiment_budget.py --runs 1 --budget-s 60

Pass: the extrapolated wall time on os.cpu_count() cores is within --budget-s (default 60,
`make paper`'s target; the kernels are compiled or loaded first and not counted).
Exit code 0 on pass, 1 on fail. Runs in this process, single-threaded (set
OPENBLAS_NUM_THREADS=1 before starting it for a faithful figure).
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time
from collections import defaultdict

from gcs_planner.experiment.design import MAIN_LABELS, STUDIES, Design, load_scenarios
from gcs_planner.experiment.runner import payload_of, run_task
from gcs_planner.planners.separate_jade import warm_up


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2, help="sample runs per label and scenario")
    parser.add_argument("--budget-s", type=float, default=60.0)
    parser.add_argument("--full-runs", type=int, default=25)
    args = parser.parse_args(argv)
    scenarios = load_scenarios(sorted(glob.glob("scenarios/paper-*.json")))
    full = Design(scenarios, MAIN_LABELS, STUDIES, runs=args.full_runs, generations=None)
    sample = Design(scenarios, MAIN_LABELS, STUDIES, runs=args.runs, generations=None)
    warm_up()
    cost: dict[tuple[str, str], list[float]] = defaultdict(list)
    for task in sample.tasks():
        t0 = time.process_time()
        run_task(payload_of(task))
        cost[(task.spec.label, task.scenario.name)].append(time.process_time() - t0)
    per_label: dict[str, float] = defaultdict(float)
    total = 0.0
    for task in full.tasks():
        samples = cost[(task.spec.label, task.scenario.name)]
        seconds = sum(samples) / len(samples)
        per_label[task.spec.label] += seconds
        total += seconds
    cores = os.cpu_count() or 1
    wall_s = total / cores
    print(f"{len(full.tasks())} runs, {total:.0f} CPU s, about {wall_s:.0f} s on {cores} "
          f"cores (budget {args.budget_s:g} s); load {os.getloadavg()[0]:.2f}")
    for label, seconds in sorted(per_label.items(), key=lambda kv: -kv[1]):
        print(f"  {label:14s} {seconds:7.1f} s  {100 * seconds / total:5.1f} %")
    return 0 if wall_s <= args.budget_s else 1


if __name__ == "__main__":
    sys.exit(main())
