"""How much a paper scenario's success rate depends on its threat draw: separate-jade on the
committed draw and on other draws of the same kind (SPEC §8: that many missiles uniform in
[1, 9]^2, a radar at each), seeds 1..runs on each.

    python bench/draw_sensitivity.py [--missiles 120] [--draws 20] [--runs 25] [--jobs 2]
        [--max-turn-deg DEG]

Draw seeds: the committed one (2016 + missiles) first, then 1..draws. SR counts runs whose kept
path met every preference at some generation (G_t set), SR_f runs whose returned path does
(as bench/plan_quality.py). The threat draw of the paper itself is not published.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor

Job = tuple[int, int | None, int, float | None]


def one_run(job: Job) -> tuple[int | None, bool, bool]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from gcs_planner import Scenario, plan
    from gcs_planner.paper_scenarios import paper_scenario

    missiles, draw_seed, seed, max_turn_deg = job
    doc = paper_scenario(missiles, draw_seed=draw_seed)
    if max_turn_deg is not None:
        doc["limits"] = {"max_turn_deg": max_turn_deg}
    result = plan(Scenario.from_dict(doc).with_planner(seed=seed))
    return draw_seed, result.convergence["all"] is not None, result.success


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--missiles", type=int, default=120, choices=[7, 15, 30, 60, 120])
    parser.add_argument("--draws", type=int, default=20, help="other draws, seeds 1..draws")
    parser.add_argument("--runs", type=int, default=25, help="planner seeds per draw")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--max-turn-deg", type=float, default=None,
                        help="set limits.max_turn_deg (default: the scenarios' 60)")
    args = parser.parse_args()
    draws: list[int | None] = [None, *range(1, args.draws + 1)]
    jobs = [(args.missiles, d, s, args.max_turn_deg) for d in draws
            for s in range(1, args.runs + 1)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one_run, jobs, chunksize=5))
    turn = "60" if args.max_turn_deg is None else f"{args.max_turn_deg:g}"
    print(f"paper-{args.missiles}, separate-jade, max turn {turn} deg, "
          f"seeds 1-{args.runs} per draw")
    print(f"{'draw seed':>14} {'SR':>6} {'SR_f':>6}")
    rates: list[tuple[float, float]] = []
    for d in draws:
        mine = [r for r in rows if r[0] == d]
        sr = 100.0 * sum(r[1] for r in mine) / len(mine)
        sr_f = 100.0 * sum(r[2] for r in mine) / len(mine)
        label = f"{2016 + args.missiles} (committed)" if d is None else str(d)
        print(f"{label:>14} {sr:5.0f}% {sr_f:5.0f}%")
        if d is not None:
            rates.append((sr, sr_f))
    if rates:
        srs, srfs = [r[0] for r in rates], [r[1] for r in rates]
        print(f"{'other draws':>14} mean SR {statistics.mean(srs):.1f}% (median "
              f"{statistics.median(srs):.0f}%, range {min(srs):.0f}-{max(srs):.0f}), mean SR_f "
              f"{statistics.mean(srfs):.1f}% (range {min(srfs):.0f}-{max(srfs):.0f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
