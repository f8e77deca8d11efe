"""Our planners side by side with OMPL and scipy on the same scenarios, in one run.

    pip install ompl            # OMPL 2.x Python bindings (PyPI); needed for the OMPL rows
    python bench/peers.py [--runs 5] [--scenarios paper-120,flank-120] [--budget 5]
                          [--planners separate-jade-plus,separate-jade,rrtconnect,rrtstar,de]
                          [--json OUT] [--markdown OUT]

Every planner's path, whatever produced it, is scored by the same global evaluation
(``evaluate_paths``, eqs. 2-14, the scenario's N_d) and the same dense check
(``gcs_planner.verification``, with the scenario's ``limits.clearance``): success (SPEC §2.12
and, for every planner alike, collision-free between the dividing points: flyable, SPEC §3),
collision-free, wall time, PLR.

- **OMPL RRTConnect / RRT\\*** plan in the 3-D box of the scenario's bounds with a state validity
  checker for the kill zones (balls and cylinders), the terrain and the bounds; motions are
  checked every 0.2 % of the space's extent (about 0.03 units). Start and goal lie on the ground,
  where no state is valid: they are lifted by 1e-3 for OMPL and put back on the returned path.
  RRTConnect stops at its first path; RRT\\* uses the whole budget (path length objective), then
  OMPL's path simplifier runs (``--no-simplify`` skips it). The validity checker is Python
  (numpy over the zones), as any user of the bindings would write it. OMPL takes one seed per
  process (the first run's), so its runs are not reproducible one by one.
- **scipy DE**: ``scipy.optimize.differential_evolution`` on whole paths, the scenario's N_w
  waypoints in the rotated frame's slabs (SPEC §2.7), one penalised scalar objective
  (violations, then PKill, then length), vectorised over the population, stopped at the budget.
- **separate-jade** and **separate-jade-plus** through ``gcs_planner.plan``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner import load_scenario, plan
from gcs_planner.encoding import RotatedFrame
from gcs_planner.evaluation import G1, Preferences, Problem, evaluate_paths, meets
from gcs_planner.scenario import Scenario
from gcs_planner.verification import verify_path

FloatArray = NDArray[np.float64]
ROOT = Path(__file__).resolve().parent.parent
LIFT = 1e-3
_SEEDED: list[int] = []


def score(problem: Problem, prefs: Preferences, path: FloatArray | None,
          seconds: float) -> dict[str, Any]:
    """The same verdict for every planner's path."""
    if path is None:
        return {"found": False, "success": False, "collision_free": False, "time_s": seconds,
                "plr": None, "metrics": None}
    metrics = evaluate_paths(problem, path[None])[0]
    v = verify_path(problem, path)
    _, _, ok = meets(metrics, prefs)
    return {"found": True, "success": bool(ok) and v.collision_free,
            "collision_free": v.collision_free, "time_s": seconds,
            "plr": float(metrics[0]), "metrics": [float(x) for x in metrics],
            "turn_violations": int(metrics[G1])}


def run_ours(scenario: Scenario, problem: Problem, algorithm: str,
             seed: int) -> tuple[FloatArray, float, Problem]:
    """Our planner's path, its time (the whole plan() call) and the problem to score it on:
    the fixed points it passes through exempt from the terrain check, like the goal."""
    t0 = time.perf_counter()
    result = plan(scenario.with_planner(algorithm=algorithm, seed=seed))
    seconds = time.perf_counter() - t0
    path = np.array(result.path)
    fixed = tuple(i for i, p in enumerate(result.path) if p in result.fixed_points)
    if not fixed:
        return path, seconds, problem
    return path, seconds, problem.with_fixed_points(path[list(fixed)], fixed)


def run_ompl(problem: Problem, algorithm: str, seed: int, budget: float,
             simplify: bool) -> tuple[FloatArray | None, float]:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    if not _SEEDED:  # OMPL takes one seed per process, before its first random number
        ou.RNG.setSeed(seed)
        _SEEDED.append(seed)
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(problem.bounds[i, 0]))
        bounds.setHigh(i, float(problem.bounds[i, 1]))
    space.setBounds(bounds)
    m = problem.n_missiles
    centre = problem.threat_centre[:m]
    # limits.clearance (SPEC §1): zones widened by their clearance, the terrain clearance with
    # its ramp from the start and the goal
    radius2 = (problem.threat_radius[:m] + problem.zone_margin) ** 2
    weight = problem.threat_vertical_weight[:m]
    lo, hi = problem.bounds[:, 0], problem.bounds[:, 1]
    terrain = problem.terrain

    def valid(state: Any) -> bool:
        x, y, z = state[0], state[1], state[2]
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]):
            return False
        above = z - terrain.height_at(x, y)
        if above <= 0 or (problem.terrain_clearance > 0 and above < float(
                problem.required_clearance(np.array([x, y, z])))):
            return False
        if m == 0:
            return True
        dx, dy, dz = centre[:, 0] - x, centre[:, 1] - y, centre[:, 2] - z
        return bool(np.all(dx * dx + dy * dy + weight * dz * dz > radius2))

    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(0.002)
    start, goal = space.allocState(), space.allocState()
    for i in range(3):
        start[i] = float(problem.start[i])
        goal[i] = float(problem.goal[i])
    start[2] += LIFT
    goal[2] += LIFT
    ss.setStartAndGoalStates(start, goal)
    planner = og.RRTstar(si) if algorithm == "rrtstar" else og.RRTConnect(si)
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    ss.solve(budget)
    found = ss.haveExactSolutionPath()
    if found and simplify and algorithm == "rrtstar":
        ss.simplifySolution(1.0)
    seconds = time.perf_counter() - t0
    if not found:
        return None, seconds
    path = ss.getSolutionPath()
    pts = np.array([[path.getState(i)[j] for j in range(3)]
                    for i in range(path.getStateCount())])
    pts[0], pts[-1] = problem.start, problem.goal
    return pts, seconds


def run_de(problem: Problem, scenario: Scenario, seed: int,
           budget: float) -> tuple[FloatArray, float]:
    from scipy.optimize import differential_evolution

    n_w = scenario.planner.waypoints
    frame = RotatedFrame(problem.start, problem.goal, problem.bounds, n_w)
    lo, hi = frame.lower.ravel(), frame.upper.ravel()

    def paths_of(x: FloatArray) -> FloatArray:
        enc = x.T.reshape(-1, n_w - 2, 3)
        inner = frame.decode(enc)
        n = len(inner)
        return np.concatenate([np.broadcast_to(problem.start, (n, 1, 3)), inner,
                               np.broadcast_to(problem.goal, (n, 1, 3))], axis=1)

    def cost(x: FloatArray) -> FloatArray:
        m = evaluate_paths(problem, paths_of(x))
        out: FloatArray = 1e3 * m[:, G1:].sum(axis=1) + 10.0 * m[:, 1] + m[:, 0] \
            + 1e-3 * m[:, 2]
        return out

    t0 = time.perf_counter()
    result = differential_evolution(
        cost, list(zip(lo, hi, strict=True)), seed=seed, popsize=15, maxiter=100_000,
        tol=0.0, vectorized=True, updating="deferred", polish=False,
        callback=lambda *a, **k: time.perf_counter() - t0 > budget)
    seconds = time.perf_counter() - t0
    return paths_of(result.x[:, None])[0], seconds


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    plrs = [r["plr"] for r in rows if r["success"]]
    return {
        "runs": len(rows),
        "success": sum(r["success"] for r in rows),
        "collision_free": sum(r["collision_free"] for r in rows),
        "median_time_s": statistics.median(r["time_s"] for r in rows),
        "median_plr": statistics.median(plrs) if plrs else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scenarios", default="paper-7,paper-15,paper-30,paper-60,paper-120,"
                    "flank-30,flank-60,flank-120,crowded-start,crowded-goal")
    ap.add_argument("--planners", default="separate-jade-plus,separate-jade,rrtconnect,rrtstar,de")
    ap.add_argument("--budget", type=float, default=5.0, help="OMPL and DE budget (s)")
    ap.add_argument("--no-simplify", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--markdown", default=None)
    args = ap.parse_args()
    planners = args.planners.split(",")
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for name in args.scenarios.split(","):
        file = Path(name) if name.endswith(".json") else ROOT / "scenarios" / f"{name}.json"
        name = file.stem
        if not file.exists():
            print(f"{name}: no scenario file, skipped", file=sys.stderr)
            continue
        scenario = load_scenario(file)
        problem = Problem.from_scenario(scenario)
        prefs = Preferences.from_scenario(scenario)
        if not results:  # warm up: imports and caches of the first plan are not its time
            for planner in planners:
                if planner not in ("rrtconnect", "rrtstar", "de"):
                    plan(scenario.with_planner(algorithm=planner, generations=2))
        results[name] = {}
        for planner in planners:
            rows = []
            for seed in range(1, args.runs + 1):
                if planner in ("rrtconnect", "rrtstar"):
                    path, seconds = run_ompl(problem, planner, seed, args.budget,
                                             not args.no_simplify)
                    rows.append(score(problem, prefs, path, seconds))
                elif planner == "de":
                    path, seconds = run_de(problem, scenario, seed, args.budget)
                    rows.append(score(problem, prefs, path, seconds))
                else:
                    path, seconds, whole = run_ours(scenario, problem, planner, seed)
                    rows.append(score(whole, prefs, path, seconds))
            results[name][planner] = rows
            s = summarise(rows)
            plr = f"{s['median_plr']:.4f}" if s["median_plr"] is not None else "-"
            print(f"{name:<14} {planner:<20} success {s['success']:>2}/{s['runs']:<2} "
                  f"collision-free {s['collision_free']:>2}/{s['runs']:<2} "
                  f"time {s['median_time_s']:7.3f} s  PLR {plr}", flush=True)
    table = markdown(results, planners)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    if args.markdown:
        Path(args.markdown).write_text(table + "\n", encoding="utf-8")


def markdown(results: dict[str, dict[str, list[dict[str, Any]]]], planners: list[str]) -> str:
    lines = ["| scenario | planner | success | collision-free | median time (s) | median PLR "
             "(successes) |", "| --- | --- | --- | --- | --- | --- |"]
    for name, by in results.items():
        for planner in planners:
            s = summarise(by[planner])
            plr = f"{s['median_plr']:.4f}" if s["median_plr"] is not None else "-"
            lines.append(f"| {name} | {planner} | {s['success']}/{s['runs']} | "
                         f"{s['collision_free']}/{s['runs']} | {s['median_time_s']:.3f} | "
                         f"{plr} |")
    if "separate-jade-plus" in planners and "rrtstar" in planners:
        lines += ["", "| scenario | runs both succeed | max PLR plus / RRT* | plus succeeds "
                  "where RRT* fails |", "| --- | --- | --- | --- |"]
        for name, by in results.items():
            pairs = list(zip(by["separate-jade-plus"], by["rrtstar"], strict=True))
            both = [a["plr"] / b["plr"] for a, b in pairs if a["success"] and b["success"]]
            rescued = sum(a["success"] and not b["success"] for a, b in pairs)
            failed = sum(not b["success"] for _, b in pairs)
            ratio = f"{max(both):.4f}" if both else "-"
            lines.append(f"| {name} | {len(both)} | {ratio} | {rescued}/{failed} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
