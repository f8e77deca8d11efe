"""Planning over a DEM against the same scenario on a grid terrain of the same size.

The grid twin carries the DEM's resampled heights as a ``grid`` terrain (same nodes, same
spacing), so both plan over identical ground; the DEM's only extra work per job is finding its
resampled grid in the cache (open, fstat, look-up). Each job is timed as a service worker runs
it: the scenario document validated (the DEM's with its directory), then planned. Runs
alternate DEM / grid so machine load falls on both alike.

    python bench/dem_plan.py [--seeds 25] [--scenario scenarios/dem-valley.json]

Prints: the DEM's first read and resampling, a cached look-up, and per planner the median job
time of each terrain with their ratio (and the median of each seed's DEM / grid ratio, which
machine load disturbs less), how many seeds succeeded / were collision-free / flyable, and why
the others are not flyable.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs_planner import dem, plan  # noqa: E402
from gcs_planner.scenario import Scenario, load_scenario  # noqa: E402


def twin_documents(path: Path) -> tuple[dict[str, Any], dict[str, Any], dem.TerrainFiles]:
    """(the DEM scenario's document, its grid twin's, where the DEM's path is looked up)."""
    files = dem.TerrainFiles(path.resolve().parent)
    scenario = load_scenario(path)
    grid = scenario.terrain.grid()  # type: ignore[union-attr]
    doc = scenario.model_dump(mode="json")
    twin = dict(doc, terrain={"kind": "grid", "origin": list(grid.origin),
                              "spacing": list(grid.spacing),
                              "heights": grid.heights.tolist()}, name=doc["name"] + "-grid")
    return doc, twin, files


def job(doc: dict[str, Any], files: dem.TerrainFiles | None, **planner: Any) -> tuple[float,
                                                                                       Any]:
    t0 = time.perf_counter()
    scenario = Scenario.from_dict(doc, terrain_files=files).with_planner(**planner)
    result = plan(scenario)
    return time.perf_counter() - t0, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=25)
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "dem-valley.json")
    parser.add_argument("--algorithms", nargs="*", default=["separate-jade-plus",
                                                            "separate-jade"])
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"{os.cpu_count()} cores, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{args.scenario.name}, {args.seeds} seeds; wall-clock seconds")

    dem.clear_cache()
    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    first_s = time.perf_counter() - t0
    grid = scenario.terrain.grid()  # type: ignore[union-attr]
    t0 = time.perf_counter()
    for _ in range(20):
        load_scenario(args.scenario)
    cached_s = (time.perf_counter() - t0) / 20
    rows, cols = grid.shape
    print(f"DEM {grid.crs}, {grid.pixel_m:.1f} m pixels -> {cols} x {rows} nodes, d = "
          f"{grid.spacing[0]:.4g} units; first read + resample {first_s:.3f} s, cached load "
          f"{cached_s * 1e3:.2f} ms; resampling error bound {grid.error_bound_m:.1f} m")

    doc, twin, files = twin_documents(args.scenario)
    for algorithm in args.algorithms:
        job(doc, files, algorithm=algorithm, seed=1)  # warm up (imports, numba)
        job(twin, None, algorithm=algorithm, seed=1)
        times: dict[str, list[float]] = {"dem": [], "grid": []}
        counts: dict[str, list[int]] = {"dem": [0, 0, 0], "grid": [0, 0, 0]}
        same_paths = 0
        failing: list[str] = []
        for seed in range(1, args.seeds + 1):
            paths = {}
            for name, document, where in (("dem", doc, files), ("grid", twin, None)):
                elapsed, result = job(document, where, algorithm=algorithm, seed=seed)
                times[name].append(elapsed)
                verified = bool((result.verification or {}).get("collision_free"))
                flyable = bool(result.flyable) if result.flyable is not None else (
                    result.success and verified)
                for k, ok in enumerate((result.success, verified, flyable)):
                    counts[name][k] += int(ok)
                if name == "dem" and not flyable:
                    why = (result.unflyable_reasons or ["the planner reports no success"])[0]
                    failing.append(f"  seed {seed}: {why}")
                paths[name] = result.path
            same_paths += int(paths["dem"] == paths["grid"])
        m_dem, m_grid = statistics.median(times["dem"]), statistics.median(times["grid"])
        # each seed's DEM job against the grid job run just after it: load moves both alike
        paired = statistics.median(d / g for d, g in zip(times["dem"], times["grid"],
                                                          strict=True))
        print(f"{algorithm:<20} DEM median {m_dem:.3f} s, grid median {m_grid:.3f} s, ratio "
              f"{m_dem / m_grid:.3f} (median of the seeds' ratios {paired:.3f}); success / "
              "collision-free / flyable: DEM "
              f"{'/'.join(map(str, counts['dem']))}, grid {'/'.join(map(str, counts['grid']))}"
              f" of {args.seeds}; identical paths {same_paths}/{args.seeds}", flush=True)
        if failing:
            print("\n".join(["  not flyable over the DEM:", *failing]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
