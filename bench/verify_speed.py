"""Cost of the dense verification (gcs_planner.verification) of one path, against the paper's
global evaluation of the same path (eqs. 2-14 at N_d dividing points, evaluation.evaluate_paths)
measured in the same run, and against a brute-force sampler (20,001 points per segment).

    python bench/verify_speed.py [--paths 40] [--repeat 7]

Paths: the planned separate-jade-plus path of each scenario and random jitters of it (0.005
units, the kind the planner checks while it ranks candidates; ``clear`` counts those the dense
check calls collision-free). Each figure is the median over paths of the
fastest of ``--repeat`` calls (robust to the load of a shared machine); ratios are against the
evaluation of the same path. The brute-force column also checks that no path the dense check
calls collision-free breaks a clearance at any brute-force sample.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gcs_planner import load_scenario, plan
from gcs_planner.evaluation import Problem, evaluate_paths
from gcs_planner.verification import verify_path, verify_paths

SCENARIOS = ["example", "paper-120", "flank-120", "crowded-start"]


def fastest(f: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def brute(problem: Problem, path: np.ndarray) -> tuple[float, float]:
    """Least terrain margin and least zone margin at 20,001 samples per segment."""
    t = np.linspace(0, 1, 20001)[:, None]
    fine = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(path)])
    terrain = float((fine[:, 2] - problem.ground(fine) - problem.required_clearance(fine)).min())
    m = problem.n_missiles
    if m == 0:
        return terrain, float("inf")
    w = problem.threat_vertical_weight[:m]
    gap = fine[:, None, :] - problem.threat_centre[None, :m]
    dist = np.sqrt(gap[..., 0] ** 2 + gap[..., 1] ** 2 + w * gap[..., 2] ** 2)
    return terrain, float((dist - problem.threat_radius[:m]).min() - problem.zone_margin)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--paths", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--scenarios", nargs="*", default=SCENARIOS)
    args = parser.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} cores, load average {load:.1f}; medians over paths of the fastest "
          f"of {args.repeat} calls, milliseconds")
    print(f"{'scenario':<14} {'samples':>7} {'evaluate':>9} {'verify_paths':>12} {'ratio':>6} "
          f"{'verify_path':>11} {'ratio':>6} {'brute':>8} {'ratio':>6} {'clear':>5} {'unsafe':>6}")
    root = Path(__file__).resolve().parent.parent
    rng = np.random.default_rng(0)
    for name in args.scenarios:
        scenario = load_scenario(root / "scenarios" / f"{name}.json")
        result = plan(scenario.with_planner(time_budget_s=60.0))
        problem = Problem.from_scenario(scenario)
        if result.fixed_points:
            path0 = np.array(result.path)
            fixed = np.array(result.fixed_points)
            idx = tuple(int(np.argmin(np.linalg.norm(path0 - f, axis=1))) for f in fixed)
            problem = problem.with_fixed_points(fixed, idx)
        base = np.array(result.path)
        paths = [base]
        for _ in range(args.paths - 1):
            p = base.copy()
            p[1:-1] += rng.normal(0.0, 0.005, p[1:-1].shape)
            paths.append(p)
        ev, vp, v1, bf = [], [], [], []
        unsafe = clear = 0
        samples = 0
        for p in paths:
            ev.append(fastest(lambda p=p, q=problem: evaluate_paths(q, p[None]), args.repeat))
            vp.append(fastest(lambda p=p, q=problem: verify_paths(q, p[None]), args.repeat))
            v1.append(fastest(lambda p=p, q=problem: verify_path(q, p), args.repeat))
            t0 = time.perf_counter()
            terrain, zone = brute(problem, p)
            bf.append(time.perf_counter() - t0)
            v = verify_path(problem, p)
            samples = v.terrain_samples
            clear += v.collision_free
            if v.collision_free and (terrain < -1e-9 or zone < 0 or not v.inside_bounds):
                unsafe += 1
        e, a, b, c = (statistics.median(x) * 1e3 for x in (ev, vp, v1, bf))
        print(f"{name:<14} {samples:>7} {e:>9.3f} {a:>12.3f} {a / e:>6.1f} {b:>11.3f} "
              f"{b / e:>6.1f} {c:>8.1f} {c / e:>6.0f} {clear:>5} {unsafe:>6}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
