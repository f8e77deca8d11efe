"""Speed of one 100-generation separate-jade run per paper scenario, against the plain loop
transcription of Table I (bench/baseline_table1.py) measured in the same run.

    python bench/plan_speed.py [--runs 9] [--baseline-runs 2]

Prints wall-clock medians, our CPU median (time.process_time, less disturbed by other load on
a shared machine), the ratio baseline / ours per scenario, and the load average before and
after.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from gcs_planner.threads import prefer_single_threaded_blas

prefer_single_threaded_blas()  # as the CLI and the service's workers plan (before numpy loads)

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from baseline_table1 import run as baseline_run  # noqa: E402

from gcs_planner import load_scenario, plan  # noqa: E402

SCENARIOS = ["paper-7", "paper-15", "paper-30", "paper-60", "paper-120"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=9, help="seeds of ours per scenario")
    parser.add_argument("--baseline-runs", type=int, default=2, help="seeds of the baseline")
    parser.add_argument("--scenarios", nargs="*", default=SCENARIOS)
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; numpy {np.__version__}; one process, wall-clock seconds; "
          f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"{'scenario':<10} {'N_w':>3} {'ours median':>12} {'min':>7} {'CPU median':>11} "
          f"{'baseline median':>16} {'ratio':>7}")
    root = Path(__file__).resolve().parent.parent
    for name in args.scenarios:
        scenario = load_scenario(root / "scenarios" / f"{name}.json")
        plan(scenario.with_planner(generations=5))  # warm up imports and caches
        ours, cpu = [], []
        for seed in range(1, args.runs + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            plan(scenario.with_planner(seed=seed))
            ours.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        base = [baseline_run(scenario, np.random.default_rng(seed))[1]
                for seed in range(1, args.baseline_runs + 1)]
        m_ours, m_base = statistics.median(ours), statistics.median(base)
        print(f"{name:<10} {scenario.planner.waypoints:>3} {m_ours:>11.3f}s {min(ours):>6.3f}s "
              f"{statistics.median(cpu):>10.3f}s {m_base:>15.3f}s {m_base / m_ours:>6.1f}x",
              flush=True)
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
